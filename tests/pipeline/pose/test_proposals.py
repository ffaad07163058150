from dataclasses import replace

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix
from plausible.pipeline.pose import proposals
from plausible.pipeline.pose.config import ProposalConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.initialization import world_aabb_half_extents

# placements as the plain ones the tests read: no tilt, no surface alignment, no patches
PLAIN = ProposalConfig(tilt_prob=0.0, surface_prob=0.0, segment_prob=0.0)


def test_box_distance_inside_and_outside():
    state = np.array([0.0, 0.0, 0.05, 1, 0, 0, 0])
    half = np.array([0.1, 0.05, 0.05])
    d = proposals.box_distances(np.array([[0, 0, 0.05], [0.2, 0, 0.05], [0.1, 0.05, 0.2]]), state, half)
    assert np.allclose(d, [0.0, 0.1, 0.1])


def test_place_object_prefers_unexplained_points_and_avoids_overlap():
    rng = np.random.default_rng(0)
    pts = np.r_[
        np.c_[rng.uniform(-0.05, 0.05, (200, 2)), np.full(200, 0.06)],
        np.c_[rng.uniform(0.3, 0.35, (200, 2)), np.full(200, 0.04)],
    ]
    other = np.array([[0.0, 0.0, 0.03, 1, 0, 0, 0]])
    other_half = np.array([[0.06, 0.06, 0.03]])
    free = ~proposals.explained(pts, other, other_half, 0.01)
    assert free[200:].all() and not free[:200].any()
    half = np.array([0.03, 0.02, 0.02])
    evidence = SceneEvidence(pts, np.stack([half, other_half[0]]))
    scene = np.stack([np.zeros(7), other[0]])
    for _ in range(20):
        s, hidden = proposals.place_object(evidence, 0, scene, [1], free, rng, replace(PLAIN, hidden_prob=0.0))
        assert not hidden
        assert s[0] > 0.25  # at the unexplained cluster
        aabb = world_aabb_half_extents(half, quat_to_matrix(s[3:]))
        assert s[2] - aabb[2] > 0  # above the table


def test_hidden_placement_rests_on_table_under_observed_surface():
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-0.05, 0.05, (100, 2)), np.full(100, 0.08)]
    half = np.array([0.02, 0.02, 0.02])
    evidence = SceneEvidence(pts, half[None])
    s, hidden = proposals.place_object(
        evidence, 0, np.zeros((1, 7)), [], np.zeros(100, bool), rng, replace(PLAIN, hidden_prob=1.0)
    )
    assert hidden
    aabb = world_aabb_half_extents(half, quat_to_matrix(s[3:]))
    assert abs(s[2] - aabb[2]) < 0.003 and abs(s[0]) < 0.1


def test_propose_and_perturb_keep_shapes_and_unit_quaternions():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 0.1, (50, 3)) + [0, 0, 0.02]
    half = np.array([[0.03, 0.02, 0.01], [0.02, 0.02, 0.02]])
    evidence = SceneEvidence(pts, half)
    s = proposals.propose_scene(evidence, rng, replace(PLAIN, hidden_prob=0.2))
    assert s.shape == (2, 7)
    moves = replace(
        PLAIN, move_fraction=0.5, jump_prob=0.2, flip_prob=0.2, hidden_prob=0.2, turn_prob=0.0, swap_prob=0.0
    )
    p = proposals.perturb_scene(s, evidence, rng, moves, 0.01, 0.05)
    assert p.shape == (2, 7) and np.allclose(np.linalg.norm(p[:, 3:], axis=1), 1)
    assert not np.allclose(p, s)


def test_lift_onto_puts_overlapping_objects_on_top():
    half = np.array([[0.1, 0.1, 0.02], [0.03, 0.03, 0.02]])
    states = np.array([[0.0, 0.0, 0.02, 1, 0, 0, 0], [0.01, 0.0, 0.02, 1, 0, 0, 0]])  # lid and box intersect
    out = proposals.lift_onto(states, half, 1)
    assert np.isclose(out[0, 2], 0.02 + 0.02 + 0.02 + 0.002) and np.array_equal(out[1], states[1])


def test_surface_aligned_pose_lays_a_face_on_the_points():
    from plausible.pipeline.geometry.transforms import rpy_to_matrix

    rng = np.random.default_rng(3)
    R_plane = rpy_to_matrix(np.array([0.5, 0.0, 0.3]))  # a tilted plane
    uv = rng.uniform(-0.05, 0.05, (300, 2)) * [2.0, 0.7]
    pts = uv @ R_plane[:, :2].T + [0.1, 0.0, 0.1]
    half = np.array([0.09, 0.035, 0.015])
    for _ in range(10):
        pose = proposals.surface_aligned_pose(pts, half, np.array([0.1, -1.0, 1.0]), rng)
        R = quat_to_matrix(pose[3:])
        normal_axis = int(np.argmax(np.abs(R.T @ R_plane[:, 2])))
        assert abs(abs(R[:, normal_axis] @ R_plane[:, 2]) - 1) < 1e-6
        # centre half a size behind the surface
        assert np.isclose(abs((pose[:3] - pts.mean(0)) @ R_plane[:, 2]), half[normal_axis], atol=1e-6)
    assert proposals.surface_aligned_pose(pts[:3], half, None, rng) is None


def test_resting_rotations_of_a_non_box_model_are_drawn_with_a_random_yaw():
    from plausible.pipeline.geometry.transforms import quat_to_matrix, rpy_to_matrix
    from plausible.pipeline.pose.proposals import random_resting_rotation

    on_side = rpy_to_matrix(np.array([np.pi / 2, 0.0, 0.0]))  # a mug lying on its side
    upright = np.eye(3)
    rests = (np.stack([on_side, upright]), np.array([0.0, 1.0]))  # only upright is ever drawn
    rng = np.random.default_rng(0)
    yaws = []
    for _ in range(50):
        R = quat_to_matrix(random_resting_rotation(rng, 0.0, rests))
        assert np.allclose(R[2], upright[2], atol=1e-9)  # the model's up stays up: only the yaw varies
        yaws.append(np.arctan2(R[1, 0], R[0, 0]))
    assert np.std(yaws) > 1.0
    rests_side = (np.stack([on_side]), np.array([1.0]))
    R = quat_to_matrix(random_resting_rotation(rng, 0.0, rests_side))
    assert np.allclose(R[2], on_side[2], atol=1e-9)
