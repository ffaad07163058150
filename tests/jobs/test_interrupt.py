"""Ctrl-C on a loaded ``plausible estimate`` run (Ray, 2 workers, several images in flight): the run
stops with its own message and exit status 130, what it leaves is whole commits only, and the
same command run again finishes with the rows of a run that was never interrupted. Below it, the
store: a commit interrupted at any step never commits an image twice, and the next open removes
what an interrupted job left."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.bench_scheduler import repeat_dataset
from plausible.datasets import output_store, results_io
from plausible.datasets.output_store import OutputStore
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.estimate import job as estimate_poses
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.schemas import estimates as S

EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for an interrupted command
STOP_BOUND_S = 30.0  # generous (no timed assertions): the test is about stopping at all, and cleanly
N_IMAGES = 8
TIMES = (S.TIME_S, S.LATENCY_S)
# A cheap budget (no support tree, no refinement or sweep after the filter), 4 images in flight on 2 actors,
# each image its own commit, recordings of 4 of the images (written by Ray tasks before their images commit).
FILTER = {"filter": {"initial_factor": 1}, "refinement": {"rounds": 0}, "sweep": {"sweeps": 0}, "tree": {"beam": 0}}
ARGS = ["--method", "pf", "--particles", "8", "--iterations", "2", "--seed", "3", "--no-progress"]
RAY_ARGS = ["--workers", "2", "--in-flight", "4", "--flush-images", "1", "--recordings", "sample:4"]


@pytest.fixture(scope="module")
def dataset(cuboid_dataset, tmp_path_factory) -> Path:
    """8 images: the 4 generated ones, each repeated twice at half resolution."""
    return repeat_dataset(cuboid_dataset, tmp_path_factory.mktemp("interrupt") / "data", N_IMAGES, 2, stride=2)


@pytest.fixture(scope="module")
def config_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("config") / "cheap.json"
    path.write_text(json.dumps(FILTER))
    return path


def _command(dataset: Path, out: Path, config_file: Path) -> list[str]:
    return [sys.executable, "-m", "plausible", "estimate", "--dataset", str(dataset), "--out", str(out),
            "--config", str(config_file), *ARGS, *RAY_ARGS]  # fmt: skip


def _env() -> dict:
    return {**os.environ, "PYOPENGL_PLATFORM": "egl", "RAY_USAGE_STATS_ENABLED": "0", "RAY_ADDRESS": ""}


def _rows(out: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMES} for r in results_io.load_all_estimates(out)]


def _commits(out: Path) -> int:
    m = output_store.read_manifest(out) if (out / output_store.MANIFEST).exists() else None
    return len(m.images()) if m else 0


@pytest.fixture(scope="module")
def undisturbed(dataset, config_file, tmp_path_factory) -> dict:
    """The serial reference run of the same images, never interrupted."""
    out = tmp_path_factory.mktemp("undisturbed")
    base = apply_config_file(EstimatorConfig(), config_file)
    config = estimate_poses.build_config("pf", 3, 8, 2, base)
    summary = estimate_poses.run(str(dataset), str(out), config, serial=True, progress=False, recordings="sample:4")
    assert summary["counts"] == {"ok": N_IMAGES, "error": 0, "skipped": 0}
    return {"rows": _rows(out), "recordings": sorted(p.name for p in (out / "recordings").glob("*.rrd"))}


def _interrupt_after_first_commit(
    cmd: list[str], out: Path, interruptible
) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``cmd`` in its own process group with SIGINT at its default (as in a terminal, whatever
    this process's is), Ctrl-C it (SIGINT to the group, as a terminal does) once an image is
    committed; its outcome and the seconds from the signal to its exit."""
    proc = subprocess.Popen(interruptible(cmd), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                            start_new_session=True)  # fmt: skip
    try:
        while _commits(out) == 0 and proc.poll() is None:
            time.sleep(0.1)
        assert proc.poll() is None, "the run ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        t_signal = time.monotonic()
        stdout, stderr = proc.communicate(timeout=STOP_BOUND_S)
        return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr), time.monotonic() - t_signal
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _check_whole_commits(out: Path, reference_rows: list[dict]) -> set:
    """The committed images have exactly the rows the reference run gives them (every instance's,
    none twice); after the next open nothing is left that no commit names, and no recording of
    an image not committed. Returns the committed images."""
    committed = output_store.read_manifest(out).images()
    assert _rows(out) == [r for r in reference_rows if (r[S.SCENE_ID], r[S.IM_ID]) in committed]
    header = {k: output_store.read_manifest(out).header[k] for k in output_store.HEADER_FIELDS}
    output_store.OutputStore(out, header).close()  # the next open removes any leftovers
    names = {p.name for p in output_store.committed_parts(out)}
    assert {p.name for p in (out / "estimates").glob("*.parquet")} == names
    assert not list(out.rglob("*.tmp"))
    recorded = {p.name for p in (out / "recordings").glob("*.rrd")} if (out / "recordings").is_dir() else set()
    assert recorded <= {f"{s:06d}_{i:06d}.rrd" for s, i in committed}
    return set(committed)


def test_ctrl_c_stops_a_loaded_run_leaving_whole_commits_and_a_rerun_completes_it(
    dataset, config_file, undisturbed, tmp_path, interruptible
):
    out = tmp_path / "out"
    cmd = _command(dataset, out, config_file)
    stopped, stop_s = _interrupt_after_first_commit(cmd, out, interruptible)
    assert stopped.returncode == EXIT_INTERRUPTED, f"stopped in {stop_s:.1f} s: {stopped.stderr[-3000:]}"
    assert "interrupted:" in stopped.stderr and "the same command goes on" in stopped.stderr
    committed = _check_whole_commits(out, undisturbed["rows"])
    assert 1 <= len(committed) < N_IMAGES  # stopped mid-way

    rerun = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    counts = json.loads((out / "run.json").read_text())["counts"]
    assert counts == {"ok": N_IMAGES - len(committed), "error": 0, "skipped": len(committed)}
    assert _rows(out) == undisturbed["rows"]
    assert sorted(p.name for p in (out / "recordings").glob("*.rrd")) == undisturbed["recordings"]


# --------------------------------------------------------------------------- the store
HEADER = {"method": "pf", "seed": 0, "config_digest": "abc", "dataset": "d", "split": "test"}


def _row(scene: int, im: int) -> dict:
    return {S.SCENE_ID: scene, S.IM_ID: im, S.STATUS: S.STATUS_OK, S.REASON: "", S.METHOD: "pf", S.TIME_S: 1.0,
            S.LATENCY_S: 1.0, S.SEED: 0, S.OBJ_ID: 1, S.INSTANCE: 0}  # fmt: skip


@pytest.mark.parametrize("step", ["estimates", "traces", "manifest"])
def test_a_commit_interrupted_at_any_step_then_committed_again_commits_each_image_once(step, tmp_path, monkeypatch):
    def interrupt(at):
        if at == step:
            raise KeyboardInterrupt

    store = OutputStore(tmp_path, HEADER)
    store.add((1, 0), S.STATUS_OK, [_row(1, 0)], [])
    store.add((1, 1), S.STATUS_OK, [_row(1, 1)], [])
    monkeypatch.setattr(output_store, "crash_point", interrupt)
    with pytest.raises(KeyboardInterrupt):
        store.commit()
    monkeypatch.undo()
    assert store.pending() == (2 if step != "manifest" else 0)  # buffered until its manifest line is written
    store.commit()  # what the job does after Ctrl-C
    store.close()
    manifest = output_store.read_manifest(tmp_path)
    assert sorted(img for imgs in manifest.parts.values() for img in imgs) == [[1, 0, "ok"], [1, 1, "ok"]]
    OutputStore(tmp_path, HEADER).close()
    assert [(r[S.SCENE_ID], r[S.IM_ID]) for r in results_io.load_all_estimates(tmp_path)] == [(1, 0), (1, 1)]
    assert {p.name for p in (tmp_path / "estimates").glob("*.parquet")} == set(manifest.parts)


def test_the_next_open_removes_recordings_of_images_not_committed(tmp_path):
    with OutputStore(tmp_path, HEADER) as store:
        store.add((1, 0), S.STATUS_OK, [_row(1, 0)], [])
        store.commit()
        store.add((1, 1), S.STATUS_OK, [_row(1, 1)], [])
        assert store.discard() == 1  # an interrupted job's buffered image: not committed
    rec = tmp_path / "recordings"
    rec.mkdir()
    for name in ("000001_000000.rrd", "000001_000001.rrd", "notes.rrd"):
        (rec / name).write_bytes(b"x")
    OutputStore(tmp_path, HEADER).close()
    assert sorted(p.name for p in rec.iterdir()) == ["000001_000000.rrd", "notes.rrd"]  # others' files kept


def test_committed_estimates_come_in_image_order_file_by_file(tmp_path):
    with OutputStore(tmp_path, HEADER) as store:
        for batch in ([(1, 2), (1, 0)], [(2, 0), (1, 1)], [(3, 5), (2, 1)]):  # images finished out of order
            for key in batch:
                store.add(key, S.STATUS_OK, [_row(*key), {**_row(*key), S.INSTANCE: 1}], [])
            store.commit()
    cols = [S.SCENE_ID, S.IM_ID, S.INSTANCE]
    pieces = [t.to_pylist() for t in output_store.committed_estimates_in_order(tmp_path, cols)]
    keys = [[(r[S.SCENE_ID], r[S.IM_ID]) for r in piece] for piece in pieces]
    # the files in the order of their first images (1, 0), (1, 1), (2, 1): each piece is what lies below the next
    assert keys == [[(1, 0)] * 2, [(1, 1)] * 2 + [(1, 2)] * 2 + [(2, 0)] * 2, [(2, 1)] * 2 + [(3, 5)] * 2]
    assert [r[S.INSTANCE] for piece in pieces for r in piece] == [0, 1] * 6  # each image's rows as written
