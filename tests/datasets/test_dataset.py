import json
import shutil

import numpy as np
import pytest

from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset
from plausible.pipeline import support_plane
from plausible.pipeline.geometry.transforms import transform_points
from plausible.pipeline.types import ImageKey


def test_targets_models_and_world_frame(cuboid_dataset):
    ds = Dataset(cuboid_dataset)
    keys = ds.image_keys()
    assert keys == [ImageKey(s, 0) for s in (1, 2, 3, 4)]
    rec = ds.load_image(keys[2])
    assert not rec.plane_estimated and rec.depth_m.shape == (480, 640)
    for g in rec.gt:  # ground truth is above the table in the world frame
        assert transform_points(rec.T_world_cam, g.t_m2c_m[None])[0, 2] > 0
    m = ds.load_model(rec.targets[0][0])
    assert m.is_box and m.mass_kg > 0 and m.friction == 0.6 and len(m.symmetries) >= 3
    with pytest.raises(DatasetError, match="unknown obj_id 99"):
        ds.load_model(99)


def test_support_plane_estimated_without_w2c(cuboid_dataset, tmp_path):
    ds_dir = tmp_path / "now2c"
    shutil.copytree(cuboid_dataset, ds_dir)
    cam_path = ds_dir / "test" / "000001" / "scene_camera.json"
    cams = json.loads(cam_path.read_text())
    for c in cams.values():
        c.pop("cam_R_w2c"), c.pop("cam_t_w2c")
    cam_path.write_text(json.dumps(cams))
    true = Dataset(cuboid_dataset).load_image(ImageKey(1, 0))
    raw = Dataset(ds_dir).load_image(ImageKey(1, 0))
    assert raw.T_world_cam is None and not raw.plane_estimated  # the reader only reads
    est = support_plane.resolve_world_frame(raw, np.random.default_rng(0))
    assert est.plane_estimated
    # same table normal in the camera frame, and objects at the same heights above it
    n_true = true.T_cam_world[:3, 2]
    n_est = est.T_cam_world[:3, 2]
    assert np.degrees(np.arccos(np.clip(n_true @ n_est, -1, 1))) < 1.0
    for g in true.gt:
        h_true = transform_points(true.T_world_cam, g.t_m2c_m[None])[0, 2]
        h_est = transform_points(est.T_world_cam, g.t_m2c_m[None])[0, 2]
        assert abs(h_true - h_est) < 0.005


def test_targets_fall_back_to_ground_truth(cuboid_dataset, tmp_path):
    ds_dir = tmp_path / "notargets"
    shutil.copytree(cuboid_dataset, ds_dir)
    (ds_dir / "test_targets_bop19.json").unlink()
    ds = Dataset(ds_dir)
    assert ds.image_keys() == [ImageKey(s, 0) for s in (1, 2, 3, 4)]
    assert sum(c for _, c in ds.targets(ImageKey(3, 0))) == 2
