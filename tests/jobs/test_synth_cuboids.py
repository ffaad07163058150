import json

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.jobs.synth_cuboids import GeneratorConfig, _spec, generate
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.poses import matrix_to_pose7
from plausible.pipeline.types import ImageKey
from plausible.workers.physics import PhysicsWorld


def test_every_category_is_physically_settled(tmp_path):
    root = generate(tmp_path / "all", GeneratorConfig(scenes_per_category=1), progress=False)
    info = json.loads((root / "dataset_info.json").read_text())
    assert [s["category"] for s in info["scenes"].values()] == ["touching", "stacked", "slant", "occluded", "clutter"]
    ds = Dataset(root)
    world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0))
    for key in ds.image_keys():
        rec = ds.load_image(key)
        states = np.stack([matrix_to_pose7(rec.T_world_cam @ g.T_cam_obj) for g in rec.gt])
        world.set_bodies([_spec(g.obj_id) for g in rec.gt])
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
