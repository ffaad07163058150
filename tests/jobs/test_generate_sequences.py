"""The sequence generator, with real pybullet and pyrender: frames in time order whose ground truth
agrees with the events, boxes at rest, untouched boxes unmoved, a dataset the reader loads."""

import json
from dataclasses import replace

import numpy as np
import pytest

from plausible.datasets import bop_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.generate import realistic_scene
from plausible.jobs.generate import sequences as gen
from plausible.pipeline.geometry.transforms import geodesic_angle, invert_transform, matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth.cuboid_scenes import box_size_m
from plausible.pipeline.synth.distractors import Shape
from plausible.pipeline.synth.realistic import RealisticConfig
from plausible.pipeline.synth.sequences import SequenceConfig
from plausible.pipeline.types import ImageKey

FRAMES = 6


def _config(**changes) -> gen.SequenceGeneratorConfig:
    base = gen.SequenceGeneratorConfig(
        scenes=1, objects=(3, 3), width=320, height=240, sequence=SequenceConfig(frames=(FRAMES, FRAMES))
    )
    return replace(base, **changes)


@pytest.fixture(scope="module", params=["fixed", "moving"])
def dataset(request, tmp_path_factory):
    cfg = _config(camera=request.param)
    if request.param == "moving":  # with distractors in every scene, and nothing ever still
        realistic = RealisticConfig(distractors=replace(RealisticConfig().distractors, probability=1.0))
        cfg = replace(cfg, distractors=True, realistic=realistic, sequence=replace(cfg.sequence, still_probability=0.0))
    return gen.generate(tmp_path_factory.mktemp("data") / f"seq_{request.param}", cfg, progress=False), cfg


def _true_cameras(root, scene_id: int) -> dict[int, np.ndarray]:
    """im_id -> true T_world_cam from dataset_info.json."""
    frames = json.loads((root / "dataset_info.json").read_text())["scenes"][str(scene_id)]["camera"]["frames_true"]
    out = {}
    for im_id, c in frames.items():
        T_cw = np.eye(4)
        T_cw[:3, :3], T_cw[:3, 3] = np.reshape(c["cam_R_w2c_true"], (3, 3)), np.array(c["cam_t_w2c_true"]) / 1000
        out[int(im_id)] = invert_transform(T_cw)
    return out


def _world_poses(ds: Dataset, scene_id: int) -> dict[int, dict[int, np.ndarray]]:
    """im_id -> {obj_id: T_world_obj} of the ground truth, in the true world frame."""
    cams = _true_cameras(ds.root, scene_id)
    gt = bop_io.load_scene_gt(ds.scene_dir(scene_id) / "scene_gt.json")
    return {im: {g.obj_id: cams[im] @ g.T_cam_obj for g in insts} for im, insts in gt.items()}


def test_the_dataset_is_a_sequence_the_reader_loads(dataset):
    root, cfg = dataset
    info = json.loads((root / "dataset_info.json").read_text())
    assert info["sequence"] is True and info["generator"]["camera"] == cfg.camera
    ds = Dataset(root)
    assert ds.image_keys() == [ImageKey(1, t) for t in range(FRAMES)]
    obj_ids = info["scenes"]["1"]["obj_ids"]
    assert len(obj_ids) == 3 and len(set(obj_ids)) == 3  # one instance per model
    for key in ds.image_keys():
        rec = ds.load_image(key)
        assert sorted(rec.targets) == sorted((i, 1) for i in obj_ids)  # every box of the scene, every frame
        assert {g.obj_id for g in rec.gt} <= set(obj_ids)
        assert rec.T_world_cam is not None and rec.depth_m.shape == (240, 320)
    gt_info = bop_io.load_scene_gt_info(ds.scene_dir(1) / "scene_gt_info.json")
    gt = bop_io.load_scene_gt(ds.scene_dir(1) / "scene_gt.json")
    assert all(len(gt_info[t]) == len(gt[t]) for t in range(FRAMES))
    assert all(e["visib_fract"] >= 0.05 for t in range(FRAMES) for e in gt_info[t])


def _check_event(e: dict, before: dict, now: dict) -> None:
    """One event against the two frames' world poses ({obj_id: T_world_obj})."""
    assert e["event"] in ("moved", "added", "removed") and e["action"] in ("pick", "place", "push", "stack")
    if e["event"] == "removed":
        assert e["obj_id"] in before and e["obj_id"] not in now and e["action"] == "pick"
    elif e["event"] == "added":
        assert e["obj_id"] not in before and e["obj_id"] in now and e["action"] in ("place", "stack")
    else:
        Ta, Tb = before[e["obj_id"]], now[e["obj_id"]]
        moved = np.linalg.norm(Tb[:3, 3] - Ta[:3, 3])
        assert moved > 0.01 or np.degrees(geodesic_angle(Ta[:3, :3], Tb[:3, :3])) > 5.0


def check_events(ds: Dataset, scene_id: int) -> int:
    """Every frame's ground truth against ``scene_events.json``; the number of events."""
    poses = _world_poses(ds, scene_id)
    events = json.loads((ds.scene_dir(scene_id) / "scene_events.json").read_text())
    assert events["0"] == [] and sorted(events, key=int) == [str(t) for t in range(len(poses))]
    for t in range(1, len(poses)):
        before, now = poses[t - 1], poses[t]
        assert len(events[str(t)]) <= 1  # one box acted on at most
        for e in events[str(t)]:
            _check_event(e, before, now)
        acted = {e["obj_id"] for e in events[str(t)]}
        for obj_id in (set(before) | set(now)) - acted:
            assert (obj_id in before) == (obj_id in now)  # no unannounced appearance or disappearance
            if obj_id in now:  # untouched: unchanged within 2 mm
                assert np.linalg.norm(now[obj_id][:3, 3] - before[obj_id][:3, 3]) < 0.002
                assert np.degrees(geodesic_angle(now[obj_id][:3, :3], before[obj_id][:3, :3])) < 1.0
    return sum(len(v) for v in events.values())


def test_the_ground_truth_agrees_with_the_events(dataset):
    root, cfg = dataset
    n_events = check_events(Dataset(root), 1)
    if cfg.sequence.still_probability == 0.0:
        assert n_events == FRAMES - 1  # something happens between every two frames


def _lowest_z(T_world_obj: np.ndarray, size_m: np.ndarray) -> float:
    corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T * size_m
    return float((corners @ T_world_obj[:3, :3].T + T_world_obj[:3, 3])[:, 2].min())


def check_at_rest(ds: Dataset, scene_id: int, world) -> None:
    """Every frame's boxes (and distractors) above the table and at rest as written."""
    info = json.loads((ds.root / "dataset_info.json").read_text())["scenes"][str(scene_id)]
    others = [Shape(c["kind"], tuple(x / 1000 for x in c["dims_mm"])) for c in info["companions"]]
    other_specs = [realistic_scene.shape_body(realistic_scene.shape_mesh(s), s) for s in others]
    T_others = [np.reshape(c["T_world"], (4, 4)) for c in info["companions"]]
    for t, by_id in _world_poses(ds, scene_id).items():
        ids = sorted(by_id)
        assert min(_lowest_z(by_id[i], box_size_m(i)) for i in ids) > -0.001  # nothing below the table
        boxes = [Shape("box", tuple(box_size_m(i))) for i in ids]
        world.set_bodies(
            [realistic_scene.shape_body(realistic_scene.model_mesh(i), b) for i, b in zip(ids, boxes)] + other_specs
        )
        moved = world.displacement(matrix_to_pose7(np.stack([by_id[i] for i in ids] + T_others)), 1.0)
        assert moved.max() < 0.003, (t, moved)  # supported: at rest as written


def test_every_frame_is_at_rest_on_the_table(dataset):
    from plausible.workers.physics.world import PhysicsWorld

    world = PhysicsWorld(PhysicsConfig.plain())
    try:
        check_at_rest(Dataset(dataset[0]), 1, world)
    finally:
        world.close()


def test_the_written_extrinsics_carry_one_calibration_error(dataset):
    root, cfg = dataset
    ds = Dataset(root)
    cams = _true_cameras(root, 1)
    D = [ds.load_image(ImageKey(1, t)).T_world_cam @ invert_transform(cams[t]) for t in range(FRAMES)]
    assert all(np.allclose(d, D[0], atol=1e-6) for d in D)
    assert not np.allclose(D[0], np.eye(4), atol=1e-4)  # off the truth, like the cuboid generator's
    moved = [np.linalg.norm(cams[t][:3, 3] - cams[t - 1][:3, 3]) for t in range(1, FRAMES)]
    if cfg.camera == "fixed":
        assert max(moved) == 0.0
    else:
        assert all(0.002 < m < 0.08 for m in moved)


def test_a_scene_does_not_depend_on_how_many_are_generated(tmp_path):
    cfg = _config(width=160, height=120, sequence=SequenceConfig(frames=(3, 3)))
    one = gen.generate(tmp_path / "one", cfg, progress=False)
    two = gen.generate(tmp_path / "two", replace(cfg, scenes=2), progress=False)
    for name in ("scene_gt.json", "scene_events.json", "scene_camera.json"):
        assert (one / "test" / "000001" / name).read_text() == (two / "test" / "000001" / name).read_text()
    assert (two / "test" / "000002" / "scene_gt.json").read_text() != (
        one / "test" / "000001" / "scene_gt.json"
    ).read_text()


def test_the_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = [
        "--out",
        str(out),
        "--scenes",
        "1",
        "--objects",
        "2",
        "--frames",
        "2-3",
        "--width",
        "160",
        "--height",
        "120",
    ]
    assert gen.main(argv + ["-q"]) == 0
    info = json.loads((out / "dataset_info.json").read_text())
    assert info["sequence"] and info["generator"]["objects"] == [2, 2] and info["generator"]["frames"] == [2, 3]
    assert 2 <= info["scenes"]["1"]["frames"] <= 3
    for bad in (["--objects", "12"], ["--frames", "0-3"], ["--objects", "x"]):
        with pytest.raises(SystemExit) as e:
            gen.main(["--out", str(tmp_path / "bad")] + bad)
        assert e.value.code == 2
    assert not (tmp_path / "bad").exists()
