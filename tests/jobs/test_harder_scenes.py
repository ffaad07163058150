"""The harder generators: cuboid clutter of 6 and 8 boxes in columns up to three high, boxes and
cylinders mixed, and crowded mesh clutter, all settled by pybullet and at rest."""

import json

import numpy as np
import pytest

from plausible.datasets.dataset import Dataset
from plausible.jobs.generate import cuboids, meshes
from plausible.pipeline.geometry.transforms import invert_transform, make_transform, matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth import cuboid_scenes as cs
from plausible.workers.physics.world import PhysicsWorld


@pytest.fixture(scope="module")
def harder(tmp_path_factory):
    """One realistic scene of each harder category (tuning seed 7)."""
    cfg = cuboids.GeneratorConfig(scenes_per_category=1, categories=cs.EXTRA_CATEGORIES, seed=7, profile="realistic")
    return cuboids.generate(tmp_path_factory.mktemp("harder") / "ds", cfg, progress=False)


def _true_world_states(ds: Dataset, key, meta: dict) -> np.ndarray:
    """(m, 7) the ground truth in the world of the true (unperturbed) camera."""
    cam = meta["camera"]
    T_cw = make_transform(np.reshape(cam["cam_R_w2c_true"], (3, 3)), np.array(cam["cam_t_w2c_true"]) / 1000.0)
    T_wc = invert_transform(T_cw)
    return np.stack([matrix_to_pose7(T_wc @ g.T_cam_obj) for g in ds.load_image(key).gt])


def _tallest_stack(ids, states) -> int:
    """The most objects in a column, each resting on the one below (:func:`cuboid_scenes.rests_on`)."""
    on = {
        i: j
        for i in range(len(ids))
        for j in range(len(ids))
        if i != j and cs.rests_on(*((ids[k], states[k]) for k in (i, j)))
    }

    def height(i):
        return 1 + (height(on[i]) if i in on else 0)

    return max(height(i) for i in range(len(ids)))


def test_harder_cuboid_scenes_stack_up_to_three_high_and_are_at_rest(harder):
    ds = Dataset(harder)
    scenes = json.loads((harder / "dataset_info.json").read_text())["scenes"]
    assert [s["category"] for s in scenes.values()] == ["clutter6", "clutter8", "mixed"]
    world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0))
    for key in ds.image_keys():
        meta = scenes[str(key.scene_id)]
        ids, roles = meta["obj_ids"], meta["roles"]
        states = _true_world_states(ds, key, meta)
        world.set_bodies([world.shapes.body_spec(ds.load_model(i)) for i in ids])
        after, settled, _ = world.project(states)
        assert settled and np.max(np.linalg.norm(after[:, :3] - states[:, :3], axis=1)) < 0.005, key
        tallest = _tallest_stack(ids, states)
        cyl = [cs.is_cylinder(i) for i in ids]
        if meta["category"] == "mixed":
            assert 4 <= len(ids) <= 6 and 1 <= sum(cyl) <= 2 and not all(cyl)
        else:
            assert len(ids) == {"clutter6": 6, "clutter8": 8}[meta["category"]] and not any(cyl)
            assert tallest >= (3 if meta["category"] == "clutter8" else 2), (key, roles)
            assert roles.count("bottom") == roles.count("top") >= 1
        for k, role in enumerate(roles):  # each middle and top still on the object listed before it
            if role in cs.ON_PREVIOUS:
                assert cs.rests_on((ids[k], states[k]), (ids[k - 1], states[k - 1])), (key, k)
        gt_info = json.loads((ds.scene_dir(key.scene_id) / "scene_gt_info.json").read_text())["0"]
        assert all(e["visib_fract"] > 0.1 for e in gt_info)
    world.close()


def test_the_command_line_takes_the_harder_categories_of_the_realistic_profile_only(tmp_path, capsys):
    args = ["--out", str(tmp_path / "x"), "--scenes-per-category", "1", "--categories", "clutter8"]
    with pytest.raises(SystemExit):
        cuboids.main([*args, "--profile", "tabletop"])
    assert "need the realistic profile" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cuboids.main([*args[:-1], "clutter9"])
    assert "clutter6" in cuboids.build_parser().format_help()


def test_crowded_mesh_clutter_holds_four_to_six_objects_piled_up(tmp_path):
    out = tmp_path / "crowded"
    argv = ["--out", str(out), "--scenes", "2", "--kinds", "slab,can,box", "--profile", "crowded", "--seed", "3"]
    assert meshes.main([*argv, "--width", "320", "--height", "240", "-q"]) == 0
    info = json.loads((out / "dataset_info.json").read_text())
    assert info["generator"]["objects"] == [4, 6] and info["generator"]["relation_odds"]["apart"] == 0.0
    for meta in info["scenes"].values():
        assert 4 <= len(meta["roles"]) <= 6
        assert any(r in ("stacked", "leaning") for r in meta["relations"]), meta["relations"]
    assert "crowded" in meshes.build_parser().format_help()
