"""Benchmark: the Ray scheduler itself at scale, the real estimate job on 1k / 10k images.

    python -m bench.bench_scheduler [--sizes 1000,10000] [--method pf] [--particles 8] [--iterations 1]

A few generated cuboid images (``plausible generate cuboids``, tabletop) are repeated into a
dataset of as many images as the largest size: scenes of ``--per-scene`` images, each scene one
base image's depth file hard-linked under every image id, with its camera, ground truth and
targets copied. Each size then runs :func:`plausible.jobs.estimate.job.run` on the first N images
through the Ray driver (``--workers`` actors, recordings off), in a fresh process, so that its
figures are its own:

- wall time, and the driver's CPU time (``time.process_time`` of the driver process, Ray's
  threads in it included) per image, overall (start-up included) and steady (from the first
  10 % of the images done to the last);
- the driver's peak RSS (``ru_maxrss``) and its RSS when 10 % and 100 % of the images are done;
- the machine's load average at the start and the end (wall times on a shared machine follow it;
  the driver's CPU time much less).

The goal: per-image driver time and driver memory flat from 1k to 10k images (the driver holding
only the images in flight). The method and budget are cheap on purpose (the plain PF, 8
particles in the initial iteration and in 1 more, no refinement: 16 evaluations per image, one
shard per iteration on one actor), so that the driver's share of the work shows.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import seeds

SAMPLES = 100  # samples of the driver's CPU time and memory per run


# --------------------------------------------------------------------------- the dataset
def _read_json(path: Path):
    return json.loads(path.read_text())


def _link(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another file system: a copy
        shutil.copyfile(src, dst)


def _strided_image(sdir: Path, im: int, stride: int, dst: Path) -> dict:
    """Write base image ``im``'s depth at every ``stride``-th pixel to ``dst``; returns its camera
    entry with ``cam_K`` scaled to match (pixel ``(u, v)`` is the base's ``(stride u, stride v)``)."""
    from PIL import Image

    cam = dict(_read_json(sdir / "scene_camera.json")[str(im)])
    depth = np.asarray(Image.open(sdir / "depth" / f"{im:06d}.png"))[::stride, ::stride]
    Image.fromarray(depth).save(dst, format="PNG")
    K = np.asarray(cam["cam_K"], float).reshape(3, 3)
    K[:2] /= stride
    cam["cam_K"] = K.reshape(-1).tolist()
    return cam


def repeat_dataset(base: Path, out: Path, n_images: int, per_scene: int = 100, stride: int = 1) -> Path:
    """A BOP dataset of ``n_images`` images made of ``base``'s: scene ``s`` (1, 2, ...) repeats
    base image ``(s - 1) % len(base images)`` under image ids ``0 .. per_scene - 1``, its depth
    at every ``stride``-th pixel (fewer pixels: cheaper images).

    Only what the estimator reads is written: depth (one file per base image, hard-linked under
    every image id), ``scene_camera.json``, ``scene_gt.json``, ``test_targets_bop19.json`` and
    ``models/`` (copied)."""
    scenes = sorted((base / "test").iterdir())
    images = [(sdir, int(p.stem)) for sdir in scenes for p in sorted(sdir.glob("depth/*.png"))]
    targets = _read_json(base / "test_targets_bop19.json")
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(base / "models", out / "models")
    (out / "base_depth").mkdir()
    depth = out / "base_depth"
    cams = [_strided_image(sdir, im, stride, depth / f"{b:06d}.png") for b, (sdir, im) in enumerate(images)]
    all_targets = []
    for s in range(1, -(-n_images // per_scene) + 1):
        b = (s - 1) % len(images)
        sdir, im = images[b]
        n_here = min(per_scene, n_images - (s - 1) * per_scene)
        scene = out / "test" / f"{s:06d}"
        (scene / "depth").mkdir(parents=True)
        for k in range(n_here):
            _link(depth / f"{b:06d}.png", scene / "depth" / f"{k:06d}.png")
        gt = _read_json(sdir / "scene_gt.json")[str(im)]
        (scene / "scene_camera.json").write_text(json.dumps({str(k): cams[b] for k in range(n_here)}))
        (scene / "scene_gt.json").write_text(json.dumps({str(k): gt for k in range(n_here)}))
        mine = [t for t in targets if t["scene_id"] == int(sdir.name) and t["im_id"] == im]
        all_targets += [{**t, "scene_id": s, "im_id": k} for k in range(n_here) for t in mine]
    (out / "test_targets_bop19.json").write_text(json.dumps(all_targets))
    return out


def base_dataset(path: Path, seed: int) -> Path:
    """The few generated images that are repeated: one touching and one stacked tabletop scene."""
    if not (path / "dataset_info.json").exists():
        from plausible.jobs.generate.cuboids import GeneratorConfig, generate

        generate(path, GeneratorConfig(scenes_per_category=1, categories=("touching", "stacked"),
                                       profile="tabletop", seed=seed), progress=False)  # fmt: skip
    return path


# --------------------------------------------------------------------------- one size
class DriverProbe:
    """``on_iteration`` of the job: every ``every`` finished images, the driver's CPU seconds, RSS
    (MB) and wall clock."""

    def __init__(self, every: int):
        import psutil

        self._proc = psutil.Process()
        self.every, self.done = every, 0
        self.samples: list[tuple[int, float, float, float]] = []  # (images, cpu_s, rss_mb, wall_s)

    def __call__(self, job) -> None:
        if not job.estimator.done:
            return
        self.done += 1
        if self.done % self.every == 0:
            rss_mb = self._proc.memory_info().rss / 2**20
            self.samples.append((self.done, time.process_time(), rss_mb, time.perf_counter()))


def bench_config(method: str, particles: int, iterations: int):
    """The cheap budget: ``particles`` per iteration, the initial one too, ``iterations`` after
    it, no refinement after the filter (its hundreds of evaluations would hide the driver), no
    planar patches nor plane refinement in the preparation (the workers' share of an image)."""
    from plausible.jobs.estimate import job
    from plausible.pipeline.pose.config import EstimatorConfig, FilterConfig, PatternSearchConfig, ProposalConfig

    base = EstimatorConfig(
        refine_given_plane=False,
        filter=FilterConfig(initial_factor=1),
        proposals=ProposalConfig(segment_prob=0.0),
        refinement=PatternSearchConfig(rounds=0),
    )
    return job.build_config(method, 0, particles, iterations, base)


def measure(n: int, dataset: Path, out: Path, config, workers: int) -> dict:
    """One size, in this process: the job on the first ``n`` images of ``dataset``."""
    from plausible.jobs.common.session import start_ray
    from plausible.jobs.estimate import job

    start_ray(None, workers)  # Ray's start-up is not the scheduler's
    probe = DriverProbe(max(1, n // SAMPLES))
    rss0_mb = probe._proc.memory_info().rss / 2**20
    load0 = os.getloadavg()[0]
    cpu0, t0 = time.process_time(), time.perf_counter()
    summary = job.run(
        str(dataset), str(out), config, workers=workers, limit=n, progress=False, recordings="none", on_iteration=probe
    )
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - t0
    assert summary["counts"] == {"ok": n, "error": 0, "skipped": 0}, summary["counts"]
    first = next(s for s in probe.samples if s[0] >= n // 10)
    last = probe.samples[-1]
    steady = max(1, last[0] - first[0])  # images from the first 10 % done to the last
    return {
        "images": n,
        "wall_s": wall,
        "wall_ms_per_image": 1e3 * wall / n,
        "driver_cpu_s": cpu,
        "driver_cpu_ms_per_image": 1e3 * cpu / n,
        "steady_cpu_ms_per_image": 1e3 * (last[1] - first[1]) / steady,
        "steady_wall_ms_per_image": 1e3 * (last[3] - first[3]) / steady,
        "rss_start_mb": rss0_mb,
        "rss_at_10pct_mb": first[2],
        "rss_at_end_mb": last[2],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "images_per_s": summary["timings"]["images_per_s"],
        "worker_busy_share": summary["timings"]["worker_busy_share"],
        "evaluations_per_image": summary["timings"]["evaluations"] / n,
        "load_average": (load0, os.getloadavg()[0]),  # the machine's, at the start and the end
    }


# --------------------------------------------------------------------------- the table
def print_row(r: dict) -> None:
    """One size's line."""
    print(
        f"{r['images']:>6} images: wall {r['wall_s']:7.1f} s ({r['wall_ms_per_image']:5.1f} ms/image), "
        f"driver CPU {r['driver_cpu_ms_per_image']:5.2f} ms/image (steady {r['steady_cpu_ms_per_image']:5.2f}), "
        f"RSS {r['rss_start_mb']:.0f} -> {r['rss_at_10pct_mb']:.0f} (10 %) -> {r['rss_at_end_mb']:.0f} MB, "
        f"peak {r['peak_rss_mb']:.0f} MB, workers busy {r['worker_busy_share']:.0%}, "
        f"load average {r['load_average'][0]:.0f} -> {r['load_average'][1]:.0f}",
        flush=True,
    )


def print_ratios(rows: list[dict]) -> None:
    """The largest size's per-image figures over the smallest's (1.0: flat)."""
    a, b = rows[0], rows[-1]
    keys = ("wall_ms_per_image", "driver_cpu_ms_per_image", "steady_cpu_ms_per_image", "peak_rss_mb")
    ratios = ", ".join(f"{k} {b[k] / a[k]:.2f}" for k in keys)
    print(f"{b['images']} / {a['images']}: {ratios}", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Build the dataset, run every size in its own process, print the table (JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="1000,10000")
    ap.add_argument("--method", default="pf")
    ap.add_argument("--particles", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--per-scene", type=int, default=100, help="images per repeated scene")
    ap.add_argument("--stride", type=int, default=4, help="the depth images' pixel stride (4: 160 x 120)")
    ap.add_argument("--work", default=None, help="folder for the datasets and outputs (default: a temporary one)")
    ap.add_argument("--seed", type=int, default=seeds.DEFAULT, help="base images' generator seed (held out: 1000-1999)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--one", type=int, default=None, help=argparse.SUPPRESS)  # the child's size
    args = ap.parse_args(argv)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="plausible-bench-scheduler-"))
    if args.one is not None:
        out = work / f"out-{args.one}"
        shutil.rmtree(out, ignore_errors=True)
        config = bench_config(args.method, args.particles, args.iterations)
        r = measure(args.one, work / "dataset", out, config, args.workers)
        print(json.dumps(r))
        return 0
    sizes = [int(x) for x in args.sizes.split(",")]
    seeds.warn_unless_held_out(args.seed, "generator seed")
    print(f"base images: {seeds.seed_note(args.seed, 'generator seed')}")
    repeat_dataset(base_dataset(work / "base", args.seed), work / "dataset", max(sizes), args.per_scene, args.stride)
    rows = []
    for n in sizes:
        cmd = [sys.executable, "-m", "bench.bench_scheduler", "--one", str(n), "--work", str(work),
               "--method", args.method, "--particles", str(args.particles), "--iterations", str(args.iterations),
               "--workers", str(args.workers)]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            sys.stderr.write(proc.stderr)
            return proc.returncode
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        print_row(rows[-1])
    if len(rows) > 1:
        print_ratios(rows)
    if args.json:
        print(json.dumps(rows, indent=1))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
