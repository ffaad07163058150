"""The estimation job end to end on real pybullet, pyrender (EGL), 2-worker Ray, Parquet and .rrd."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from plausible.datasets import bop_io, results_io
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.estimate.rows import FINAL_COLUMNS
from plausible.pipeline.geometry.symmetry import box_symmetries, closest_symmetric_rotation
from plausible.pipeline.geometry.transforms import geodesic_angle
from plausible.pipeline.pose.config import (
    EstimatorConfig,
    FilterConfig,
    FinalCheckConfig,
    PatternSearchConfig,
    ProposalConfig,
)
from plausible.schemas import estimates as S

RERUN = Path(sys.executable).parent / "rerun"
FILTER_ONLY = Path(__file__).parents[1] / "data" / "filter_only.json"  # no support tree, refinement or sweep
# Every stage of the search (support tree, filter, pattern search with a global round, sweep with its polish)
# on a small budget, for tests of what the paths report
LIGHT_SEARCH = apply_config_file(EstimatorConfig(), Path(__file__).parents[1] / "data" / "light_search.json")


def _errors(dataset: Path, out: Path, method="pipf"):
    """(scene_id, position error m, rotation error rad) per estimated instance, matched by obj_id."""
    rows = results_io.load_bop_csv(results_io.bop_csv_path(out, method, dataset.name, "test"))
    info = bop_io.load_models_info(dataset / "models" / "models_info.json")
    errs = []
    for r in rows:
        gt = bop_io.load_scene_gt(dataset / "test" / f"{r['scene_id']:06d}" / "scene_gt.json")[r["im_id"]]
        g = next(g for g in gt if g.obj_id == r["obj_id"])
        size = np.array([info[r["obj_id"]][k] for k in ("size_x", "size_y", "size_z")]) / 1000
        errs.append(
            (
                r["scene_id"],
                np.linalg.norm(r["t_m"] - g.t_m2c_m),
                geodesic_angle(r["R"], closest_symmetric_rotation(r["R"], g.R_m2c, box_symmetries(size))),
            )
        )
    return np.array(errs)


@pytest.fixture(scope="module")
def job_out(ray_local, cuboid_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("est")
    cfg = estimate_poses.build_config("pipf", seed=0, particles=64, iterations=24)
    # one commit for the whole run however slow the machine (the default flushes every 60 s)
    summary = estimate_poses.run(str(cuboid_dataset), str(out), cfg, workers=2, progress=False, flush_s=3600.0)
    return out, summary


def test_touching_and_stacked_within_2cm(job_out, cuboid_dataset):
    out, summary = job_out
    assert summary["counts"] == {"ok": 4, "error": 0, "skipped": 0}
    errs = _errors(cuboid_dataset, out)
    n_targets = len(bop_io.load_targets(cuboid_dataset / "test_targets_bop19.json"))
    assert len(errs) == n_targets
    # A touching (1) and a stacked (3) scene within 2 cm on this small budget; the filter
    # can still lock onto a side-swapped optimum elsewhere, so the others are held to a share.
    for scene in (1, 3):
        assert errs[errs[:, 0] == scene, 1].max() < 0.02, errs
    assert np.mean(errs[:, 1] < 0.02) >= 0.75, errs


def test_outputs_follow_the_formats(job_out, cuboid_dataset):
    out, summary = job_out
    # FORMATS.md: OUT/estimates/ is a Parquet dataset read whole, its files holding many images
    files = sorted((out / "estimates").glob("*.parquet"))
    assert len(files) == 1
    table = pq.read_table(out / "estimates")
    assert table.schema.equals(S.ESTIMATES_SCHEMA)
    S.validate(table)
    rows = table.to_pylist()
    assert sorted({(r[S.SCENE_ID], r[S.IM_ID]) for r in rows}) == [(s, 0) for s in (1, 2, 3, 4)]
    assert all(r[S.STATUS] == "ok" and r[S.SETTLED] for r in rows)
    for r in rows:
        R = np.array(r[S.R_M2C]).reshape(3, 3)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6)
    manifest = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    assert manifest[0]["kind"] == "run" and manifest[0]["method"] == "pipf"
    assert [m["estimates"] for m in manifest[1:]] == [files[0].name]
    csv_path = results_io.bop_csv_path(out, "pipf", cuboid_dataset.name, "test")
    lines = csv_path.read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    first = lines[1].split(",")
    assert len(first[4].split()) == 9 and len(first[5].split()) == 3
    run = json.loads((out / "run.json").read_text())
    assert run["counts"]["ok"] == 4 and run["config"]["filter"]["n_particles"] == 64
    assert run["versions"]["ray"] and run["timings"]["evaluations"] > 0
    assert not list(out.rglob("*.tmp"))


def test_rows_say_what_each_instance_rests_on_and_that_it_stays(job_out):
    """The contact graph from the final physical state (FORMATS.md ``supported_by``), computed on
    the Ray actors: touching boxes stand on the table, a stack's upper box on the lower one."""
    out, _ = job_out
    rows = [r for r in results_io.load_all_estimates(out) if r["status"] == "ok"]
    by_scene: dict = {}
    for r in rows:
        assert r[S.SUPPORTED_BY], r  # everything estimated rests on something
        assert r[S.DISPLACEMENT_1S_MM] is not None and r[S.DISPLACEMENT_1S_MM] < 5.0, r
        # at rest: within the tolerance of the final check, which re-settles what moves more
        assert r[S.AT_REST] is (r[S.DISPLACEMENT_1S_MM] <= FinalCheckConfig.rest_tol_m * 1000), r
        assert r[S.RESETTLED] is not None and 0 <= r[S.RESETTLED] <= FinalCheckConfig.resettle_rounds, r
        by_scene.setdefault(r[S.SCENE_ID], []).append(r)
    for scene in (1, 2):  # touching: side by side on the table
        assert all(r[S.SUPPORTED_BY] == [0] for r in by_scene[scene]), by_scene[scene]
    for scene in (3, 4):  # stacked: some box rests on another listed one
        obj_ids = {r[S.OBJ_ID] for r in by_scene[scene]}
        assert any(set(r[S.SUPPORTED_BY]) & obj_ids for r in by_scene[scene]), by_scene[scene]
        assert any(0 in r[S.SUPPORTED_BY] for r in by_scene[scene])


def test_the_overlay_draws_each_estimate_in_its_colour_over_the_image(job_out, cuboid_dataset):
    from PIL import Image

    from plausible.jobs.evaluate import overlay

    out, _ = job_out
    paths = overlay.run(str(cuboid_dataset), str(out))
    assert [p.name for p in paths] == [f"{s:06d}_000000.png" for s in (1, 2, 3, 4)]
    rows = results_io.estimates_by_image(out)
    for path, (key, image_rows) in zip(paths, sorted(rows.items())):
        img = np.asarray(Image.open(path))
        rgb = bop_io.load_rgb(cuboid_dataset / "test" / f"{key[0]:06d}" / "rgb" / f"{key[1]:06d}.png")
        assert img.shape == rgb.shape
        for color in overlay.PALETTE[: len(image_rows)]:  # every instance's outline is drawn
            assert np.count_nonzero(np.all(img == color, axis=2)) > 20, (path, color)
        assert np.mean(np.any(img != rgb, axis=2)) < 0.6  # the image shows through


def test_recordings_verify(job_out):
    out, _ = job_out
    rrds = sorted((out / "recordings").glob("*.rrd"))
    assert len(rrds) == 4
    proc = subprocess.run([str(RERUN), "rrd", "verify", *map(str, rrds)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_rerun_skips_done_images(job_out, cuboid_dataset, ray_local):
    out, _ = job_out
    before = {p: p.stat().st_mtime_ns for p in (out / "estimates").glob("*.parquet")}
    cfg = estimate_poses.build_config("pipf", seed=0, particles=64, iterations=24)
    summary = estimate_poses.run(str(cuboid_dataset), str(out), cfg, workers=2, progress=False)
    assert summary["counts"] == {"ok": 0, "error": 0, "skipped": 4}
    assert {p: p.stat().st_mtime_ns for p in (out / "estimates").glob("*.parquet")} == before
    assert len(_errors(cuboid_dataset, out)) > 0  # the CSV still holds the earlier rows


COMPARED = (S.T_M2C_MM, S.R_M2C, S.LOGLIK, *FINAL_COLUMNS)  # the final check's columns too


def _estimates(out: Path) -> dict:
    return {(r[S.SCENE_ID], r[S.OBJ_ID]): tuple(r[c] for c in COMPARED) for r in results_io.load_all_estimates(out)}


# the paths' agreement is what these tests check, not the search: the support tree a single path
AGREEING = replace(LIGHT_SEARCH, tree=replace(LIGHT_SEARCH.tree, beam=1, placements=1))
SEED3 = estimate_poses.build_config("pipf", seed=3, particles=6, iterations=2, base=AGREEING)


@pytest.fixture(scope="module")
def serial_seed3(cuboid_dataset, tmp_path_factory) -> Path:
    """The serial run of :data:`SEED3` on 2 images, which both path tests compare with (a
    configuration and seed give the same estimates: one run serves both)."""
    out = tmp_path_factory.mktemp("serial_seed3")
    estimate_poses.run(str(cuboid_dataset), str(out), SEED3, serial=True, limit=2, progress=False)
    return out


def test_serial_and_ray_paths_agree(ray_local, cuboid_dataset, serial_seed3, tmp_path):
    cfg = SEED3
    estimate_poses.run(str(cuboid_dataset), str(tmp_path / "ray1"), cfg, workers=1, limit=2, progress=False)
    estimate_poses.run(
        str(cuboid_dataset), str(tmp_path / "ray2"), cfg, workers=2, in_flight=2, limit=2, progress=False
    )
    serial = _estimates(serial_seed3)
    assert len(serial) >= 4
    assert _estimates(tmp_path / "ray1") == serial
    assert _estimates(tmp_path / "ray2") == serial
    other = estimate_poses.build_config("pipf", seed=4, particles=6, iterations=2, base=AGREEING)
    estimate_poses.run(str(cuboid_dataset), str(tmp_path / "seed4"), other, serial=True, limit=1, progress=False)
    seed4 = _estimates(tmp_path / "seed4")  # the first image's instances: another seed, other estimates
    assert seed4 and seed4 != {k: v for k, v in serial.items() if k[0] == min(s for s, _ in serial)}


def test_a_re_settled_estimate_is_what_both_paths_report(ray_local, cuboid_dataset, serial_seed3, tmp_path):
    """With a rest tolerance (10 um) the estimates do not meet, they are re-settled: the serial and
    the Ray path report the same re-settled poses, in the rows and in the BOP CSV, with their own
    log-likelihood; the filter's estimates (the default tolerance's rows) are left behind."""
    strict = replace(AGREEING, final=FinalCheckConfig(rest_tol_m=1e-5))
    cfg = estimate_poses.build_config("pipf", seed=3, particles=6, iterations=2, base=strict)
    estimate_poses.run(str(cuboid_dataset), str(tmp_path / "serial"), cfg, serial=True, limit=2, progress=False)
    estimate_poses.run(
        str(cuboid_dataset), str(tmp_path / "ray2"), cfg, workers=2, in_flight=2, limit=2, progress=False
    )
    serial = _estimates(tmp_path / "serial")
    assert _estimates(tmp_path / "ray2") == serial
    rows = results_io.load_all_estimates(tmp_path / "serial")
    assert any(r[S.RESETTLED] >= 1 for r in rows)
    assert all(r[S.AT_REST] is (r[S.DISPLACEMENT_1S_MM] <= 0.01) for r in rows)
    before = {(r[S.SCENE_ID], r[S.OBJ_ID]): r for r in results_io.load_all_estimates(serial_seed3)}  # plain
    csv = results_io.load_bop_csv(results_io.bop_csv_path(tmp_path / "serial", "pipf", cuboid_dataset.name, "test"))
    for r, c in zip(rows, csv):
        assert (c["scene_id"], c["obj_id"]) == (r[S.SCENE_ID], r[S.OBJ_ID])
        assert np.allclose(c["t_m"] * 1000, r[S.T_M2C_MM], atol=1e-3)  # the CSV shows the reported pose
        b = before[(r[S.SCENE_ID], r[S.OBJ_ID])]
        assert b[S.RESETTLED] == 0  # at the default tolerance these estimates are at rest
        moved = np.linalg.norm(np.subtract(r[S.T_M2C_MM], b[S.T_M2C_MM]))
        assert moved < 3.0  # a stable estimate settles by a fraction of a millimetre or so
        if r[S.RESETTLED]:
            assert moved > 0 and r[S.LOGLIK] != b[S.LOGLIK]
        else:
            assert moved == 0 and r[S.LOGLIK] == b[S.LOGLIK]


# A search of 4 evaluations (no refinement, no patches, no plane refinement): the final check's own share shows.
CHEAP = EstimatorConfig(
    refine_given_plane=False,
    filter=FilterConfig(initial_factor=1),
    proposals=ProposalConfig(segment_prob=0),
    refinement=PatternSearchConfig(rounds=0),
)


def test_a_final_check_that_fails_is_an_error_row_in_both_paths(ray_local, cuboid_dataset, tmp_path):
    """A final check that raises (its test lasts NaN seconds) fails its image in the serial and in the
    Ray path alike: an error row with the same reason, no estimate reported as if it had been checked."""
    broken = replace(CHEAP, final=FinalCheckConfig(rest_s=float("nan")))
    cfg = estimate_poses.build_config("pipf", seed=3, particles=4, iterations=0, base=broken)
    reasons = {}
    for name, path in (("serial", {"serial": True}), ("ray", {"workers": 2})):
        summary = estimate_poses.run(
            str(cuboid_dataset), str(tmp_path / name), cfg, limit=1, progress=False, recordings="none", **path
        )
        assert summary["counts"] == {"ok": 0, "error": 1, "skipped": 0}, name
        (row,) = results_io.load_all_estimates(tmp_path / name)
        assert row[S.STATUS] == "error" and row[S.R_M2C] is None, name
        reasons[name] = row[S.REASON]
        assert not results_io.load_bop_csv(
            results_io.bop_csv_path(tmp_path / name, "pipf", cuboid_dataset.name, "test")
        )
    assert reasons["ray"] == reasons["serial"] and "NaN" in reasons["ray"], reasons


def test_times_under_ray_count_the_final_check(ray_local, cuboid_dataset, tmp_path):
    """Under Ray the final check's seconds are the image's work (``time_s``, the BOP CSV's ``time``), as in
    the serial path: with a long check (600 s of simulation) after a search of 4 evaluations, the check is
    most of the image's work in the serial path, and the Ray path's time is about as long."""
    slow = replace(CHEAP, final=FinalCheckConfig(rest_s=600.0, resettle_rounds=0))
    cfg = estimate_poses.build_config("pipf", seed=3, particles=4, iterations=0, base=slow)
    times = {}
    for name, path in (("serial", {"serial": True}), ("ray", {"workers": 2})):
        out = tmp_path / name
        estimate_poses.run(str(cuboid_dataset), str(out), cfg, limit=1, progress=False, recordings="none", **path)
        row = results_io.load_all_estimates(out)[0]  # one image: its rows share its time
        assert row[S.STATUS] == "ok"
        times[name] = row[S.TIME_S]
        for csv in results_io.load_bop_csv(results_io.bop_csv_path(out, "pipf", cuboid_dataset.name, "test")):
            assert csv["time"] == pytest.approx(row[S.TIME_S], rel=1e-3)
    assert times["ray"] > 0.6 * times["serial"], times  # without the check it would be a small part of it


def test_bad_inputs_get_error_rows_and_the_rest_finish(ray_local, cuboid_dataset, tmp_path):
    ds = tmp_path / "bad"
    shutil.copytree(cuboid_dataset, ds)
    test = ds / "test"
    (test / "000001" / "depth" / "000000.png").write_bytes(b"not a png")  # corrupt PNG
    (test / "000003" / "scene_camera.json").write_text("{}")  # missing camera
    targets = json.loads((ds / "test_targets_bop19.json").read_text())
    targets = [t for t in targets if t["scene_id"] != 4] + [
        {"scene_id": 4, "im_id": 0, "obj_id": 99, "inst_count": 1}
    ]  # unknown obj_id
    (ds / "test_targets_bop19.json").write_text(json.dumps(targets))
    out = tmp_path / "out"
    filter_only = apply_config_file(EstimatorConfig(), FILTER_ONLY)  # the error rows are tested, not the search
    cfg = estimate_poses.build_config("pipf", seed=0, particles=6, iterations=1, base=filter_only)
    summary = estimate_poses.run(str(ds), str(out), cfg, workers=2, progress=False)
    assert summary["counts"] == {"ok": 1, "error": 3, "skipped": 0}
    reasons = {}
    for (scene, im), rows in results_io.estimates_by_image(out).items():
        reasons[f"{scene:06d}_{im:06d}"] = rows[0][S.REASON] if rows[0][S.STATUS] == "error" else "ok"
    assert reasons["000002_000000"] == "ok"
    assert "000001/depth/000000.png" in reasons["000001_000000"] and "PNG" in reasons["000001_000000"]
    assert "scene_camera.json" in reasons["000003_000000"] and "no camera" in reasons["000003_000000"]
    assert "unknown obj_id 99" in reasons["000004_000000"]
    assert sorted(p.name for p in (out / "recordings").glob("*.rrd")) == ["000002_000000.rrd"]
    csv_rows = results_io.bop_csv_path(out, "pipf", ds.name, "test").read_text().splitlines()[1:]
    assert csv_rows and all(r.startswith("2,") for r in csv_rows)


def test_cli_reports_a_missing_dataset(tmp_path, capsys):
    rc = estimate_poses.main(["--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--serial"])
    assert rc == 2
    assert "dataset directory not found" in capsys.readouterr().err


def test_config_file_changes_the_filter_and_bad_files_are_named(cuboid_dataset, tmp_path, capsys):
    good = tmp_path / "fast.json"
    good.write_text(
        json.dumps(
            {
                "filter": {"initial_factor": 1},
                "refinement": {"rounds": 0},
                "tree": {"beam": 0},
                "physics": {"max_time_s": 0.3},
            }
        )
    )
    out = tmp_path / "o"
    rc = estimate_poses.main(
        [
            "--dataset",
            str(cuboid_dataset),
            "--out",
            str(out),
            "--serial",
            "--limit",
            "1",
            "--particles",
            "4",
            "--iterations",
            "1",
            "--config",
            str(good),
            "--no-progress",
        ]
    )
    assert rc == 0
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["refinement"]["rounds"] == 0 and run["config"]["filter"]["n_particles"] == 4
    assert run["config"]["physics"]["max_time_s"] == 0.3
    # 4 initial particles (factor 1) and 4 in the one iteration, no refinement
    assert results_io.load_all_estimates(out)[0][S.EVALUATIONS] == 8
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"filter": {"n_particle": 4}}))
    rc = estimate_poses.main(
        ["--dataset", str(cuboid_dataset), "--out", str(tmp_path / "o2"), "--serial", "--config", str(bad)]
    )
    err = capsys.readouterr().err
    assert rc == 2 and str(bad) in err and "filter.n_particle: unknown field" in err
    assert not (tmp_path / "o2").exists()


def test_exit_codes_say_whether_every_image_succeeded(cuboid_dataset, tmp_path, capsys):
    ds = tmp_path / "ds"
    shutil.copytree(cuboid_dataset, ds)
    args = ["--dataset", str(ds), "--serial", "--limit", "2", "--particles", "4", "--iterations", "1", "--no-progress"]
    args += ["--config", str(FILTER_ONLY)]  # the exit codes are tested, not the search
    assert estimate_poses.main([*args, "--out", str(tmp_path / "ok")]) == estimate_poses.EXIT_OK
    (ds / "test" / "000001" / "depth" / "000000.png").write_bytes(b"not a png")
    assert estimate_poses.main([*args, "--out", str(tmp_path / "some")]) == estimate_poses.EXIT_SOME_FAILED
    rows = results_io.load_all_estimates(tmp_path / "some")
    assert {r[S.STATUS] for r in rows} == {"ok", "error"}  # the good image is still written
    (ds / "test" / "000002" / "depth" / "000000.png").write_bytes(b"not a png")
    assert estimate_poses.main([*args, "--out", str(tmp_path / "none")]) == estimate_poses.EXIT_ALL_FAILED
    assert estimate_poses.main(["--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "s/image throughput" in err and "s latency" in err


def test_time_column_is_the_image_s_own_work_not_its_latency(job_out):
    out, summary = job_out
    rows = {(r[S.SCENE_ID], r[S.IM_ID]): r for r in results_io.load_all_estimates(out) if r[S.STATUS] == "ok"}
    assert rows and all(r[S.TIME_S] > 0 for r in rows.values())
    # With several images in flight each waits for the others: latencies add up to more than the
    # run took, work does not (2 workers and the driver work at once).
    t = summary["timings"]
    assert sum(r[S.LATENCY_S] for r in rows.values()) > t["compute_wall_s"]
    assert sum(r[S.TIME_S] for r in rows.values()) <= 3 * t["compute_wall_s"]
