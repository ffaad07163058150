"""Bad input to the pose job: arguments and OUT refused before any work (exit 2), and each bad image
entry an error row naming its file, the other images untouched."""

from __future__ import annotations

import fcntl
import json
import math
import os
import shutil

import numpy as np
import pytest
from PIL import Image

from plausible.datasets import results_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset
from plausible.jobs.estimate import job as estimate_poses
from plausible.pipeline.types import ImageKey
from plausible.schemas import estimates as S


@pytest.mark.parametrize(
    "args, message",
    [
        (["--iterations", "-3"], "--iterations -3: cannot be negative"),
        (["--particles", "0"], "--particles 0: need at least 1"),
        (["--workers", "-1"], "--workers -1: must be a positive integer"),
        (["--workers", "0"], "--workers 0: must be a positive integer"),
        (["--in-flight", "0"], "--in-flight 0: must be a positive integer"),
        (["--limit", "0"], "--limit 0: must be a positive integer"),
        (["--recordings", "some"], "--recordings some: choose all, failed, none or sample:N"),
        (["--recordings", "sample:0"], "--recordings sample:0"),
        (["--flush-images", "0"], "--flush-images 0"),
    ],
)
def test_bad_arguments_exit_2_before_any_work(args, message, cuboid_dataset, tmp_path, capsys):
    out = tmp_path / "out"
    # the Ray path (no --serial): refused before Ray is started or OUT is created
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_implicit_auto_ray_address_is_refused(cuboid_dataset, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "auto")
    assert estimate_poses.main(["--dataset", str(cuboid_dataset), "--out", str(tmp_path / "o")]) == 2
    assert "RAY_ADDRESS=auto would join" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_an_unwritable_or_locked_out_exits_2(cuboid_dataset, tmp_path, capsys):
    (tmp_path / "file").write_text("")
    args = ["--dataset", str(cuboid_dataset), "--serial", "--no-progress"]
    assert estimate_poses.main([*args, "--out", str(tmp_path / "file" / "out")]) == 2
    assert "cannot write the output folder" in capsys.readouterr().err
    out = tmp_path / "busy"
    out.mkdir()
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)  # another job's lock (flock locks are per open file)
    try:
        assert estimate_poses.main([*args, "--out", str(out)]) == 2
        assert "another job is writing" in capsys.readouterr().err
    finally:
        os.close(fd)


def _bad_dataset(src, dst):
    """Scene 1: depth 320x240 under a 640x480 cam_K; 2: fx = 0; 3: inst_count -1; 4: inst_count 500."""
    shutil.copytree(src, dst)
    depth = dst / "test" / "000001" / "depth" / "000000.png"
    Image.open(depth).resize((320, 240), Image.NEAREST).save(depth)
    cam_path = dst / "test" / "000002" / "scene_camera.json"
    cams = json.loads(cam_path.read_text())
    cams["0"]["cam_K"][0] = 0.0
    cam_path.write_text(json.dumps(cams))
    targets = json.loads((dst / "test_targets_bop19.json").read_text())
    for t in targets:
        t["inst_count"] = {3: -1, 4: 500}.get(t["scene_id"], t["inst_count"])
    (dst / "test_targets_bop19.json").write_text(json.dumps(targets))
    return dst


def test_each_bad_image_entry_is_an_error_row_naming_its_file(cuboid_dataset, tmp_path):
    ds = _bad_dataset(cuboid_dataset, tmp_path / "bad")
    out = tmp_path / "out"
    cfg = estimate_poses.build_config("pipf", seed=0, particles=2, iterations=0)
    summary = estimate_poses.run(str(ds), str(out), cfg, serial=True, progress=False)
    assert summary["counts"] == {"ok": 0, "error": 4, "skipped": 0}
    reasons = {k[0]: rows[0][S.REASON] for k, rows in results_io.estimates_by_image(out).items()}
    assert "000001/depth/000000.png: depth is 320x240 px" in reasons[1] and "another image size" in reasons[1]
    assert "000002/scene_camera.json: image 0 cam_K has fx = 0" in reasons[2]
    assert "test_targets_bop19.json" in reasons[3] and "inst_count -1 must be a positive integer" in reasons[3]
    assert "inst_count 500 must be a positive integer of at most 20" in reasons[4]


def test_one_bad_scene_camera_entry_fails_its_image_only(cuboid_dataset, tmp_path):
    ds_dir = tmp_path / "two"
    shutil.copytree(cuboid_dataset, ds_dir)
    cam_path = ds_dir / "test" / "000001" / "scene_camera.json"
    cams = json.loads(cam_path.read_text())
    cams["1"] = {**cams["0"], "cam_K": [math.nan, *cams["0"]["cam_K"][1:]]}  # json writes NaN
    cam_path.write_text(json.dumps(cams))
    ds = Dataset(ds_dir)
    assert ds.load_image(ImageKey(1, 0)).depth_m.shape == (480, 640)  # its neighbour still loads
    with pytest.raises(DatasetError, match=r"000001/scene_camera.json: image 1 cam_K must be 9 finite numbers"):
        ds.load_image(ImageKey(1, 1))


def test_a_principal_point_inside_the_middle_of_the_image_is_accepted(cuboid_dataset, tmp_path):
    ds_dir = tmp_path / "offc"
    shutil.copytree(cuboid_dataset, ds_dir)
    cam_path = ds_dir / "test" / "000001" / "scene_camera.json"
    cams = json.loads(cam_path.read_text())
    cams["0"]["cam_K"][2] = 0.7 * 640  # off centre, as some real cameras are, but plausible
    cam_path.write_text(json.dumps(cams))
    rec = Dataset(ds_dir).load_image(ImageKey(1, 0))
    assert np.isclose(rec.intrinsics.cx, 448.0)


@pytest.mark.parametrize("serial", [True, False])
def test_a_search_round_of_no_scene_is_an_error_row_not_a_hang(serial, cuboid_dataset, tmp_path, monkeypatch, request):
    from plausible.pipeline.pose.search import StagedSearch

    if not serial:
        request.getfixturevalue("ray_local")
    monkeypatch.setattr(StagedSearch, "proposals", lambda self: np.zeros((0, self.n_objects, 7)))
    cfg = estimate_poses.build_config("pipf", 0, 4, 1)
    out = tmp_path / ("serial" if serial else "ray")
    summary = estimate_poses.run(
        str(cuboid_dataset), str(out), cfg, serial=serial, workers=2, progress=False, recordings="none", limit=2
    )
    assert summary["counts"] == {"ok": 0, "error": 2, "skipped": 0}  # every image has its row, none is lost
    rows = [r for rs in results_io.estimates_by_image(out).values() for r in rs]
    assert len(rows) == 2 and all("proposed no scene to score" in r[S.REASON] for r in rows)
