"""Pose hypotheses of meshes fitted to the observed segments (pure numpy: ray-cast boxes and
cylinders stand in for rendered meshes)."""

import numpy as np
import pytest

from plausible.pipeline.geometry import camera, raycast, symmetry
from plausible.pipeline.geometry.transforms import (
    geodesic_angle,
    invert_transform,
    make_transform,
    quat_to_matrix,
    rpy_to_matrix,
)
from plausible.pipeline.pose import hypotheses as H
from plausible.pipeline.synth.views import look_at

INTR = camera.Intrinsics.from_K(np.array([[572.4, 0, 319.5], [0, 573.6, 239.5], [0, 0, 1]]), 640, 480)
BOX = np.array([0.06, 0.04, 0.025])  # half extents (m)
T_BOX = make_transform(rpy_to_matrix(np.array([0.0, 0.0, 0.4])), np.array([0.05, -0.02, 0.025]))
T_CYL = make_transform(np.eye(3), np.array([-0.10, 0.06, 0.05]))  # r 3 cm, half height 5 cm, standing
T_WORLD_CAM = look_at(np.array([0.55, -0.45, 0.55]), np.array([0.0, 0.0, 0.03]))
T_CAM_WORLD = invert_transform(T_WORLD_CAM)


def _box_mesh(h):
    v = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    f = [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
    return v, np.array(f)


def _observed():
    rays = raycast.RayGrid.of(INTR)
    shapes = [("box", BOX), ("cylinder", 0.03, 0.05, 2)]
    T = np.array([T_CAM_WORLD @ T_BOX, T_CAM_WORLD @ T_CYL])
    depth = raycast.shapes_depth(raycast.table_depth(rays, T_CAM_WORLD, 1.0), rays, T, shapes)
    cloud = camera.organized_cloud(depth, INTR)
    world = cloud[np.isfinite(cloud[..., 2])] @ T_WORLD_CAM[:3, :3].T + T_WORLD_CAM[:3, 3]
    return depth, world[world[:, 2] > 0.01]


def test_segments_are_the_separate_objects_largest_first():
    _, pts = _observed()
    segs = H.segments(pts)
    assert len(segs) == 2
    assert len(segs[0]) >= len(segs[1])
    centres = sorted(s[:, 0].mean() for s in segs)
    assert centres[0] < -0.05 < 0.0 < centres[1]  # the cylinder's on the left, the box's on the right


def test_segments_refuse_points_of_another_shape():
    with pytest.raises(ValueError, match=r"expected \(k, 3\) points"):
        H.segments(np.zeros((10, 2)))


def test_the_best_fit_of_a_box_is_its_true_pose_up_to_symmetry():
    depth, pts = _observed()
    evidence = H.DepthEvidence.of(depth, INTR, T_CAM_WORLD)
    v, f = _box_mesh(BOX)
    model = H.model_samples(v, f, None, 800, np.random.default_rng(0))
    box_segment = max(H.segments(pts), key=lambda s: s[:, 0].mean())
    states, scores = H.fit_model(evidence, box_segment, model)
    assert len(states) and np.all(np.diff(scores) <= 0)
    best = states[0]
    assert np.linalg.norm(best[:3] - T_BOX[:3, 3]) < 0.005
    R_best = quat_to_matrix(best[3:])
    R_true = symmetry.closest_symmetric_rotation(R_best, T_BOX[:3, :3], symmetry.box_symmetries(2 * BOX))
    # a starting point for the filter, which refines it: the planar ICP's few point-to-point
    # iterations leave a few degrees of yaw (6.4 here), the position within millimetres
    assert np.degrees(geodesic_angle(R_best, R_true)) < 8.0


def test_a_model_too_tall_for_a_segment_gets_no_hypothesis_there():
    depth, pts = _observed()
    evidence = H.DepthEvidence.of(depth, INTR, T_CAM_WORLD)
    v, f = _box_mesh(np.array([0.02, 0.02, 0.12]))  # a 24 cm post, only upright or lying
    rest_up = (np.eye(3)[None], np.array([1.0]))
    model = H.model_samples(v, f, rest_up, 400, np.random.default_rng(0))
    assert all(len(H.fit_model(evidence, s, model)[0]) == 0 for s in H.segments(pts))


def test_seeded_scenes_draw_their_objects_from_the_hypotheses_apart():
    base = np.zeros((40, 2, 7))
    base[..., 3] = 1.0
    a = np.array([[0.1, 0.0, 0.02, 1, 0, 0, 0], [0.3, 0.0, 0.02, 1, 0, 0, 0]], float)
    hyps = H.Hypotheses([a, a.copy()], [np.array([10.0, 5.0]), np.array([10.0, 5.0])])
    rng = np.random.default_rng(1)
    assert np.array_equal(H.seed_scenes(base, hyps, rng, share=0.0), base)
    seeded = H.seed_scenes(base, hyps, rng, share=1.0)
    assert np.all(np.isin(seeded[:, :, 0], [0.1, 0.3]))  # every object at a hypothesis ...
    assert np.all(seeded[:, 0, 0] != seeded[:, 1, 0])  # ... never both at the same one


def test_hypothesis_moves_change_one_object_at_a_time():
    state = np.tile([0.0, 0.0, 0.02, 1, 0, 0, 0], (3, 1))
    hyps = H.Hypotheses([np.array([[0.1, 0, 0.02, 1, 0, 0, 0]]), np.zeros((0, 7)), np.ones((2, 7))], [None] * 3)
    moves = H.hypothesis_moves(state, hyps)
    assert moves.shape == (3, 3, 7)
    changed = np.any(moves != state, axis=2)
    assert np.array_equal(changed.sum(axis=1), [1, 1, 1]) and list(np.argmax(changed, axis=1)) == [0, 2, 2]
