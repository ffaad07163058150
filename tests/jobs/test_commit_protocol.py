"""The pose job's commit protocol (plausible.datasets.output_store): a job killed at any step of a
commit resumes to the outputs of a run that was never killed; runs are never mixed in one OUT."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from plausible.datasets import output_store, results_io
from plausible.datasets.output_store import OutputError, OutputStore
from plausible.jobs.estimate import job as estimate_poses
from plausible.schemas import estimates as S

HEADER = {"method": "pipf", "seed": 0, "config_digest": "abc", "dataset": "d", "split": "test"}
TIMES = (S.TIME_S, S.LATENCY_S)  # seconds measured, not estimated: differ between any two runs
# The filter alone (no support tree, refinement or sweep: tests/data/filter_only.json): the store is what is
# tested, and a search of 10 evaluations instead of about 2000 saves some 10 s of each of the 9 images these
# tests estimate.
FILTER_ONLY = Path(__file__).parents[1] / "data" / "filter_only.json"
ARGS = ["--serial", "--limit", "1", "--particles", "2", "--iterations", "1", "--no-progress", "--flush-images", "1"]
ARGS += ["--config", str(FILTER_ONLY)]

# Runs the job in a child process that dies (os._exit, no clean-up) right after commit step argv[1].
KILLER = """
import os, sys
from plausible.datasets import output_store
from plausible.jobs.estimate import job as estimate_poses
def crash(step):
    if step == sys.argv[1]:
        os._exit(9)
output_store.crash_point = crash
sys.exit(estimate_poses.main(sys.argv[2:]))
"""


def _row(scene, im, status="ok"):
    row = {S.SCENE_ID: scene, S.IM_ID: im, S.STATUS: status, S.REASON: "", S.METHOD: "pipf"}
    row.update({S.TIME_S: 1.0, S.LATENCY_S: 1.0, S.SEED: 0})
    if status != "ok":
        row[S.REASON] = "x.png: not a PNG"
    return row


def _outputs(out: Path, dataset_name: str) -> dict:
    """Everything a run leaves that must not depend on how it got there."""
    est = [{k: v for k, v in r.items() if k not in TIMES} for r in results_io.load_all_estimates(out)]
    csv = results_io.bop_csv_path(out, "pipf", dataset_name, "test").read_text().splitlines()
    committed = {p.name for p in output_store.committed_parts(out)}
    assert {p.name for p in (out / "estimates").glob("*.parquet")} == committed  # no leftovers
    assert not list(out.rglob("*.tmp"))
    return {
        "estimates": est,
        "traces": results_io.load_all_traces(out),
        "csv": [line.rsplit(",", 1)[0] for line in csv],  # the last column is the time
        "recordings": sorted(p.name for p in (out / "recordings").glob("*.rrd")),
    }


@pytest.fixture(scope="module")
def undisturbed(cuboid_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("undisturbed")
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(out), *ARGS]) == 0
    return _outputs(out, cuboid_dataset.name)


@pytest.mark.parametrize("step", ["recording", "estimates", "traces", "manifest"])
def test_a_job_killed_at_any_commit_step_resumes_to_identical_outputs(step, undisturbed, cuboid_dataset, tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", KILLER, step, "--dataset", str(cuboid_dataset), "--out", str(out), *ARGS]
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYOPENGL_PLATFORM": "egl"})
    assert proc.returncode == 9, proc.stderr[-2000:]
    committed = output_store.read_manifest(out).images()
    assert bool(committed) == (step == "manifest")  # committed only once its manifest line is written
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(out), *ARGS]) == 0
    assert _outputs(out, cuboid_dataset.name) == undisturbed
    runs = json.loads((out / "run.json").read_text())["counts"]
    assert runs == ({"ok": 0, "error": 0, "skipped": 1} if committed else {"ok": 1, "error": 0, "skipped": 0})


def test_a_deleted_csv_is_rebuilt_from_the_committed_estimates(undisturbed, cuboid_dataset, tmp_path):
    out = tmp_path / "out"
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(out), *ARGS]) == 0
    results_io.bop_csv_path(out, "pipf", cuboid_dataset.name, "test").unlink()
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(out), *ARGS]) == 0
    assert _outputs(out, cuboid_dataset.name)["csv"] == undisturbed["csv"]


def test_another_method_seed_or_configuration_is_refused_with_exit_2(cuboid_dataset, tmp_path, capsys):
    out = tmp_path / "out"
    cfg = estimate_poses.build_config("pipf", 0, 2, 1)
    header = estimate_poses._store_header(cfg, estimate_poses.Dataset(str(cuboid_dataset)))
    OutputStore(out, header).close()
    base = ["--dataset", str(cuboid_dataset), "--out", str(out), "--serial", "--no-progress"]
    for extra, named in (
        (["--method", "icp", "--seed", "7"], "method 'pipf'"),
        (["--particles", "3"], "config_digest"),
    ):
        assert estimate_poses.main([*base, *extra]) == estimate_poses.EXIT_USAGE
        err = capsys.readouterr().err
        assert "holds another run" in err and named in err and "another --out" in err
    assert not (out / "estimates").exists() and not (out / "bop").exists()  # nothing was written


def test_store_refuses_another_run_and_a_second_job(tmp_path):
    OutputStore(tmp_path, HEADER).close()
    with pytest.raises(OutputError, match=r"seed 0 \(this run: 1\)"):
        OutputStore(tmp_path, {**HEADER, "seed": 1})
    with OutputStore(tmp_path, HEADER):
        with pytest.raises(OutputError, match="another job is writing"):
            OutputStore(tmp_path, HEADER)
    OutputStore(tmp_path, HEADER).close()  # the lock went with the first job


def test_a_lock_held_by_another_process_is_respected(tmp_path):
    OutputStore(tmp_path, HEADER).close()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl,os,sys,time; fd=os.open(sys.argv[1], os.O_RDWR); "
         "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); time.sleep(30)", str(tmp_path / ".lock")],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match="another job"):
            OutputStore(tmp_path, HEADER)
    finally:
        holder.kill()
        holder.wait()
    fd = os.open(tmp_path / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free again once its holder is gone
    os.close(fd)


def test_leftovers_of_a_killed_job_are_removed_and_committed_files_kept(tmp_path):
    with OutputStore(tmp_path, HEADER) as store:
        store.add((1, 0), "ok", [_row(1, 0)], [])
        store.commit()
    kept = sorted((tmp_path / "estimates").glob("*.parquet"))
    (tmp_path / "estimates" / "part-dead-000000.parquet").write_bytes(b"half")  # no manifest line
    (tmp_path / "estimates" / ".part-x.parquet.abc.tmp").write_bytes(b"half")
    (tmp_path / "recordings").mkdir()
    (tmp_path / "recordings" / ".000001_000000.rrd.x.tmp").write_bytes(b"half")
    with open(tmp_path / "manifest.jsonl", "ab") as f:
        f.write(b'{"kind":"commit","estimates":"part-dead-0')  # torn last line: not a commit
    with OutputStore(tmp_path, HEADER) as store:
        assert store.committed() == {(1, 0): "ok"}
    assert sorted((tmp_path / "estimates").glob("*.parquet")) == kept
    assert not list(tmp_path.rglob("*.tmp"))


def test_failed_images_are_released_for_a_retry_and_their_rows_leave_the_dataset(tmp_path):
    with OutputStore(tmp_path, HEADER) as store:
        for key, status in (((1, 0), "ok"), ((2, 0), "error"), ((3, 0), "error")):
            store.add(key, status, [_row(*key, status)], [])
        store.commit()
        assert store.release_failed([(2, 0)]) == 1  # (3, 0) is not in this run's images
        assert store.committed() == {(1, 0): "ok", (3, 0): "error"}
    table = pq.read_table(tmp_path / "estimates")
    assert sorted(zip(table.column(S.SCENE_ID).to_pylist(), table.column(S.STATUS).to_pylist())) == [
        (1, "ok"),
        (3, "error"),
    ]
    assert len(list((tmp_path / "estimates").glob("*.parquet"))) == 1


def test_an_unwritable_out_is_an_output_error(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="cannot write the output folder"):
        OutputStore(tmp_path / "file" / "out", HEADER)
