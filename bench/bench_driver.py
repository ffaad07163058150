"""Benchmark: the pose job's driver and output path at 1k / 10k / 100k images, no physics.

    python -m bench.bench_driver [--sizes 1000,10000,100000] [--objects 3] [--iterations 10]

A stub stands in for the estimator: synthetic finished images (``--objects`` instances,
``--iterations`` trace rows each) go through the job's own commit path
(:func:`plausible.jobs.estimate.job._consume`: estimate and trace rows, batched Parquet files,
manifest lines), then the BOP CSV is written from the committed files, then a resume opens OUT
and reads its manifest to decide what to skip. Each size runs in a fresh process, so its peak
memory (``ru_maxrss``, less the process's after the imports) is its own. The goal: time and
memory growing linearly with the number of images (the driver holding only in-flight state).
The stub's poses come from seed :data:`STUB_SEED`; no estimate is measured, so neither of
:mod:`bench.seeds`' ranges applies (the output says so).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

STUB_SEED = 0  # the stub's poses (driver time and memory only: no estimate is measured)


def _stub_result(scene: int, models: list, n_iterations: int, rng: np.random.Generator):
    """A finished image as the estimator would hand it over: the flat summary the rows are built from
    (``models``: real ObjectModels, one per instance)."""
    from plausible.jobs.estimate.steps import ImageResult
    from plausible.pipeline.pose.estimator import IterationRecord
    from plausible.pipeline.types import ImageKey

    n_objects = len(models)
    states = np.concatenate([rng.normal(size=(n_objects, 3)) * 0.1, np.tile([1.0, 0, 0, 0], (n_objects, 1))], axis=1)
    history = [
        IterationRecord(t, np.zeros((0, n_objects, 7)), np.array([-10.0]), np.array([True]), -10.0, 1.0, 8.0,
                        0.01, 0.1, states, 64 * (t + 1))
        for t in range(n_iterations)
    ]  # fmt: skip
    T = np.tile(np.eye(4), (n_objects, 1, 1))
    return ImageResult(
        ImageKey(scene // 1000 + 1, scene % 1000), "ok", wall_s=2.0, work_s=1.6,
        timings={"physics_s": 1.0, "render_s": 0.5, "likelihood_s": 0.1, "driver_s": 0.01},
        record=SimpleNamespace(plane_estimated=False, plane_refined=None),
        obj_ids=[m.obj_id for m in models], half_extents=np.array([m.half_extents for m in models]), n_pixels=16,
        states_world=states, T_cam_obj=T, T_cam_model=T, states_world_model=states,
        present=np.ones(n_objects, bool), loglik=-10.0, margins=np.full(n_objects, 3.0), explained_share=0.9,
        settled=True, converged=True, iterations=n_iterations, evaluations=64 * n_iterations, history=history,
    )  # fmt: skip


def measure(n: int, n_objects: int, n_iterations: int, out: Path, models_from: str) -> dict:
    """One size, in this process: commit, CSV, resume; seconds and peak memory above the imports."""
    from plausible.datasets import output_store, results_io
    from plausible.datasets.dataset import Dataset
    from plausible.jobs.estimate import job as estimate_poses

    ds = Dataset(models_from)
    models = [ds.load_model(obj_id) for obj_id in sorted(ds.models_info)[:n_objects]]
    base_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

    config = estimate_poses.build_config("pipf", 0, 64, n_iterations)
    header = {"method": "pipf", "seed": 0, "config_digest": "bench", "dataset": "bench", "split": "test"}
    dataset = SimpleNamespace(name="bench", split="test")
    rng = np.random.default_rng(STUB_SEED)
    results = (_stub_result(i, models, n_iterations, rng) for i in range(n))  # never all held at once
    t0 = time.perf_counter()
    with output_store.OutputStore(out, header) as store:
        totals = estimate_poses.RunTotals(skipped=0)
        estimate_poses._consume(
            results, store, estimate_poses.LocalRecorder(dataset), totals, config, dataset, ("none", set()), False, n
        )
    t1 = time.perf_counter()
    commit_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base_kb) / 1024
    csv_rows = results_io.rebuild_bop_csv(out, out / "bop" / "pipf_bench-test.csv")
    t2 = time.perf_counter()
    with output_store.OutputStore(out, header) as store:
        skipped = len(store.committed())
    t3 = time.perf_counter()
    peak_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base_kb) / 1024
    files = len(list((out / "estimates").glob("*.parquet")))
    written_mb = sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 2**20
    assert skipped == n and csv_rows == n * n_objects and totals.counts["ok"] == n
    return {
        "images": n,
        "commit_s": t1 - t0,
        "commit_us_per_image": 1e6 * (t1 - t0) / n,
        "csv_s": t2 - t1,
        "resume_s": t3 - t2,
        "commit_peak_mb": commit_mb,  # while committing: the driver's state
        "peak_mb_above_imports": peak_mb,  # the CSV and the resume included
        "estimates_files": files,
        "written_mb": written_mb,
    }


def main(argv: list[str] | None = None) -> int:
    """Run every size in its own process and print the table (and JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--objects", type=int, default=3, help="instances per image")
    ap.add_argument("--iterations", type=int, default=10, help="trace rows per image")
    ap.add_argument("--models-from", default="data/sample", help="a dataset whose object models the stub uses")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)  # the child's size
    args = ap.parse_args(argv)
    if args.one is not None:
        with tempfile.TemporaryDirectory(prefix="plausible-bench-driver-") as d:
            print(json.dumps(measure(args.one, args.objects, args.iterations, Path(d) / "out", args.models_from)))
        return 0
    print(f"stub images from seed {STUB_SEED}: no estimate is measured, so no seed range applies (bench.seeds)")
    rows = []
    for n in (int(x) for x in args.sizes.split(",")):
        cmd = [sys.executable, "-m", "bench.bench_driver", "--one", str(n), "--objects", str(args.objects),
               "--iterations", str(args.iterations), "--models-from", args.models_from]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(
            f"{r['images']:>7} images: commit {r['commit_s']:7.1f} s ({r['commit_us_per_image']:5.0f} us/image), "
            f"CSV {r['csv_s']:5.1f} s, resume {r['resume_s']:5.2f} s, peak +{r['commit_peak_mb']:5.1f} MB committing, "
            f"+{r['peak_mb_above_imports']:5.1f} MB in all, "
            f"{r['estimates_files']} estimates files, {r['written_mb']:.0f} MB written",
            flush=True,
        )
    if args.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
