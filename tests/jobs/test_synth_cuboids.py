import json

import numpy as np
import pytest

from plausible.datasets import bop_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.generate.cuboids import GeneratorConfig, generate, main, strip_extrinsics
from plausible.jobs.generate.realistic_scene import model_body
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import geodesic_angle, invert_transform, matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.types import ImageKey
from plausible.workers.physics.world import PhysicsWorld


@pytest.fixture(scope="module")
def realistic(tmp_path_factory):
    """One realistic scene per category (seed 3)."""
    out = tmp_path_factory.mktemp("realistic") / "real"
    return generate(out, GeneratorConfig(scenes_per_category=1, seed=3, profile="realistic"), progress=False)


def _world_states(rec) -> np.ndarray:
    return np.stack([matrix_to_pose7(rec.T_world_cam @ g.T_cam_obj) for g in rec.gt])


def test_every_category_is_physically_settled(tmp_path):
    root = generate(tmp_path / "all", GeneratorConfig(scenes_per_category=1), progress=False)
    info = json.loads((root / "dataset_info.json").read_text())
    assert [s["category"] for s in info["scenes"].values()] == ["touching", "stacked", "slant", "occluded", "clutter"]
    ds = Dataset(root)
    world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0))
    for key in ds.image_keys():
        rec = ds.load_image(key)
        states = _world_states(rec)
        world.set_bodies([model_body(g.obj_id) for g in rec.gt])
        after, settled, _ = world.project(states)
        assert settled, key
        assert np.max(np.linalg.norm(after[:, :3] - states[:, :3], axis=1)) < 0.003, key
        d = rec.depth_m
        assert 0.001 < np.mean(d == 0) < 0.2  # some dropouts, mostly valid
    gt_info = json.loads((root / "test" / "000004" / "scene_gt_info.json").read_text())["0"]
    assert gt_info[0]["visib_fract"] == 0.0 and gt_info[1]["visib_fract"] > 0.5  # occluded: hidden support
    world.close()


def test_generation_is_deterministic(tmp_path):
    cfg = GeneratorConfig(scenes_per_category=1, categories=("stacked",), seed=5)
    a = generate(tmp_path / "a", cfg, progress=False)
    b = generate(tmp_path / "b", cfg, progress=False)
    pa_ = (a / "test" / "000001" / "depth" / "000000.png").read_bytes()
    assert pa_ == (b / "test" / "000001" / "depth" / "000000.png").read_bytes()
    assert Dataset(a).load_image(ImageKey(1, 0)).gt[0].obj_id in (1, 4)


def test_realistic_scenes_settle_on_a_finite_table_with_the_floor_beyond(realistic):
    info = json.loads((realistic / "dataset_info.json").read_text())
    ds = Dataset(realistic)
    world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0))
    floor_seen = 0
    for key in ds.image_keys():
        meta = info["scenes"][str(key.scene_id)]
        rec = ds.load_image(key)
        cam = meta["camera"]
        assert 0.7 <= cam["distance_m"] <= 1.6 and 33.0 <= cam["elevation_deg"] <= 72.0
        # the truth, not the written extrinsics, gives settled ground truth on z = 0
        T_cw_true = np.eye(4)
        T_cw_true[:3, :3] = np.reshape(cam["cam_R_w2c_true"], (3, 3))
        T_cw_true[:3, 3] = np.array(cam["cam_t_w2c_true"]) / 1000.0
        rec.T_world_cam = invert_transform(T_cw_true)
        states = _world_states(rec)
        world.set_bodies([world.shapes.body_spec(ds.load_model(g.obj_id)) for g in rec.gt])
        after, settled, _ = world.project(states)
        assert settled and np.max(np.linalg.norm(after[:, :3] - states[:, :3], axis=1)) < 0.005, key
        table = meta["surroundings"]
        assert 0.6 <= table["table_size_m"][0] <= 1.2 and 0.5 <= table["table_size_m"][1] <= 0.9
        assert -0.8 <= table["floor_z_m"] <= -0.7
        # the depth shows the floor: readings whose true world z is near the floor's
        pts = camera.valid_points(rec.depth_m, rec.intrinsics)
        z = pts @ rec.T_world_cam[:3, :3].T[:, 2] + rec.T_world_cam[2, 3]
        floor_seen += np.mean(np.abs(z - table["floor_z_m"]) < 0.03) > 0.02
        assert np.mean(rec.depth_m == 0) < 0.3
        assert set(meta["roles"]) <= {
            "touching",
            "bottom",
            "top",
            "support",
            "leaning",
            "hidden support",
            "occluder",
            "clutter",
            "can",
        }
        for c in meta["companions"]:  # distractors are not listed, cans are
            assert (c["obj_id"] == 0) == (c["obj_id"] not in [g.obj_id for g in rec.gt])
    assert floor_seen >= 3
    world.close()


def test_realistic_extrinsics_are_a_few_degrees_off_and_can_be_left_out(realistic, tmp_path):
    info = json.loads((realistic / "dataset_info.json").read_text())
    ds = Dataset(realistic)
    for key in ds.image_keys():
        cam = info["scenes"][str(key.scene_id)]["camera"]
        given = ds.load_image(key).T_world_cam
        R_true = np.reshape(cam["cam_R_w2c_true"], (3, 3))
        angle = np.degrees(geodesic_angle(invert_transform(given)[:3, :3] @ R_true.T, np.eye(3)))
        assert 1.0 - 1e-6 <= angle <= 4.0 + 1e-6
        assert np.isclose(angle, cam["extrinsics_error"]["rotation_deg"], atol=1e-4)
    bare = strip_extrinsics(realistic, tmp_path / "bare")
    for path in sorted((bare / "test").glob("*/scene_camera.json")):
        assert all(c.R_w2c is None for c in bop_io.load_scene_camera(path).values())
    rec = Dataset(bare).load_image(ds.image_keys()[0], require_targets=True)
    assert rec.T_world_cam is None
    assert (realistic / "test" / "000001" / "depth" / "000000.png").read_bytes() == (
        bare / "test" / "000001" / "depth" / "000000.png"
    ).read_bytes()


def test_realistic_models_hold_near_square_boxes_and_a_symmetric_can(realistic):
    info = bop_io.load_models_info(realistic / "models" / "models_info.json")
    near_square = []
    for m in info.values():
        sides = sorted([m["size_x"], m["size_y"], m["size_z"]])
        near_square += [1.05 <= sides[i + 1] / sides[i] <= 1.10 for i in range(2)]
    assert sum(near_square) >= 2
    cans = [m for m in info.values() if "symmetries_continuous" in m]
    assert cans and all(np.allclose(m["symmetries_continuous"][0]["axis"], [0, 0, 1]) for m in cans)


def test_random_model_axes_turn_the_meshes_and_keep_the_ground_truth(tmp_path):
    cfg = dict(scenes_per_category=1, categories=("touching",), seed=11, profile="realistic")
    plain = generate(tmp_path / "plain", GeneratorConfig(**cfg), progress=False)
    turned = generate(tmp_path / "turned", GeneratorConfig(**cfg, random_model_axes=True), progress=False)
    a, b = Dataset(plain), Dataset(turned)
    assert (plain / "test/000001/depth/000000.png").read_bytes() == (
        turned / "test/000001/depth/000000.png"
    ).read_bytes()
    for ga, gb in zip(a.load_image(ImageKey(1, 0)).gt, b.load_image(ImageKey(1, 0)).gt):
        ma, mb = a.load_model(ga.obj_id), b.load_model(gb.obj_id)
        if not ma.is_box:
            continue
        assert not mb.is_box  # its model frame is no longer the box's axes
        pa = ma.vertices @ ga.R_m2c.T + ga.t_m2c_m
        pb = mb.vertices @ gb.R_m2c.T + gb.t_m2c_m
        # the same box in the camera: every corner of one is a corner of the other
        dist = np.linalg.norm(pa[:, None] - pb[None], axis=-1).min(axis=1)
        assert dist.max() < 1e-6


def test_the_command_line_writes_a_realistic_dataset_without_extrinsics(tmp_path, capsys):
    assert (
        main(
            [
                "--out",
                str(tmp_path / "cli"),
                "--scenes-per-category",
                "1",
                "--categories",
                "stacked",
                "--no-extrinsics",
                "--seed",
                "2",
            ]
        )
        == 0
    )
    info = json.loads((tmp_path / "cli" / "dataset_info.json").read_text())
    assert info["generator"]["profile"] == "realistic" and info["generator"]["extrinsics"] is False
    assert Dataset(tmp_path / "cli").load_image(ImageKey(1, 0)).T_world_cam is None
