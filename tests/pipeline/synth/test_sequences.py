"""The pure parts of the sequence generator: free spots, pushes, stacks, actions, events, the orbit."""

import numpy as np
import pytest

from plausible.pipeline import events
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import geodesic_angle, invert_transform, make_transform
from plausible.pipeline.synth import sequences as sq
from plausible.pipeline.synth import surroundings as su
from plausible.pipeline.synth.distractors import Shape, min_distance, symmetries

BOX = Shape("box", (0.12, 0.08, 0.06))
SMALL = Shape("box", (0.06, 0.045, 0.03))
CFG = sq.SequenceConfig()
INTR = camera.Intrinsics.from_K(np.array([[572.4, 0, 319.5], [0, 573.6, 239.5], [0, 0, 1.0]]), 640, 480)


def _on_table(shape, xy, yaw=0.0):
    return sq.standing_pose(shape, sq.yaw_matrix(yaw), np.asarray(xy, float), 0.0)


def _vertical_axis(T):
    return int(np.argmax(np.abs(T[2, :3])))


def test_a_free_spot_is_clear_of_the_others_on_the_table_and_in_the_workspace():
    table = su.Table(np.array([0.8, 0.6, 0.03]), np.zeros(2), 0.3)
    ws = sq.Workspace(np.zeros(2), 0.2, table, 0.03)
    others = [(BOX, _on_table(BOX, [0.0, 0.0])), (SMALL, _on_table(SMALL, [0.12, 0.05], 0.4))]
    sides = []
    for seed in range(25):
        T = sq.free_spot(np.random.default_rng(seed), BOX, others, ws, CFG)
        assert T is not None
        assert min_distance(BOX, T, others) >= CFG.clearance_m[0] - 1e-9
        assert np.isclose(sq.lowest_z(BOX, T), 0.001)  # 1 mm above the table
        assert np.linalg.norm(T[:2, 3]) <= ws.radius_m and ws.holds(BOX, T)
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        sides.append(_vertical_axis(T) != 2)
    assert 0 < sum(sides) < len(sides)  # upright mostly, on a side sometimes


def test_on_its_side_a_box_stands_on_another_face():
    cfg = sq.SequenceConfig(side_probability=1.0)
    ws = sq.Workspace(np.zeros(2), 0.2)
    for seed in range(10):
        T = sq.free_spot(np.random.default_rng(seed), BOX, [], ws, cfg)
        axis = _vertical_axis(T)
        assert axis in (0, 1) and np.isclose(T[2, 3], BOX.dims_m[axis] / 2 + 0.001)


def test_no_free_spot_in_a_full_workspace():
    ws = sq.Workspace(np.zeros(2), 0.01)
    others = [(BOX, _on_table(BOX, [0.0, 0.0]))]
    assert sq.free_spot(np.random.default_rng(0), SMALL, others, ws, CFG) is None


def test_the_workspace_wants_the_table_and_the_cameras_view():
    table = su.Table(np.array([0.6, 0.5, 0.03]), np.zeros(2), 0.0)
    cam = su.sample_camera(np.random.default_rng(1), np.zeros(3))
    ws = sq.Workspace(np.zeros(2), 1.0, table, 0.03, cameras=cam[None], intr=INTR)
    assert ws.holds(BOX, _on_table(BOX, [0.0, 0.0]))
    assert not ws.holds(BOX, _on_table(BOX, [0.28, 0.0]))  # over the table's edge
    behind = cam[:3, 3] - 0.3 * cam[:3, 2]
    off_table = sq.Workspace(np.zeros(2), 5.0, cameras=cam[None], intr=INTR)
    assert not off_table.holds(BOX, _on_table(BOX, behind[:2]))  # behind the camera


def test_a_push_slides_or_turns_the_box_on_the_table_by_the_asked_amounts():
    ws = sq.Workspace(np.zeros(2), 0.4)
    T0 = _on_table(BOX, [0.0, 0.0], 0.2)
    for seed in range(30):
        T = sq.push_pose(np.random.default_rng(seed), BOX, T0, [], ws, CFG)
        d = np.linalg.norm(T[:2, 3] - T0[:2, 3])
        turn = np.degrees(geodesic_angle(T0[:3, :3], T[:3, :3]))
        assert T[2, 3] == T0[2, 3] and np.allclose(T[:3, 2], T0[:3, 2])  # still on the same face
        assert d < 1e-9 or CFG.push_distance_m[0] - 1e-9 <= d <= CFG.push_distance_m[1] + 1e-9
        assert turn < 1e-6 or CFG.push_turn_deg[0] - 1e-6 <= turn <= CFG.push_turn_deg[1] + 1e-6
        assert d > 0.01 or turn > 5.0
        assert events.is_moved(T0, T, symmetries(BOX), CFG.moved)


def test_a_push_keeps_its_path_clear():
    ws = sq.Workspace(np.zeros(2), 0.4)
    T0 = _on_table(SMALL, [0.0, 0.0])
    walls = [(BOX, _on_table(BOX, [x, y], np.pi / 2 if x else 0.0)) for x, y in ((0.1, 0), (-0.1, 0))]
    walls += [(BOX, _on_table(BOX, [0, y])) for y in (0.075, -0.075)]
    for seed in range(10):
        T = sq.push_pose(np.random.default_rng(seed), SMALL, T0, walls, ws, CFG)
        if T is not None:  # boxed in: only a turn fits, if anything
            assert np.linalg.norm(T[:2, 3]) < 1e-9 and min_distance(SMALL, T, walls) > CFG.push_clearance_m


def test_a_stack_puts_the_box_on_the_targets_top_and_fails_on_an_occupied_one():
    ws = sq.Workspace(np.zeros(2), 0.4)
    target = (BOX, _on_table(BOX, [0.05, -0.02], 0.7))
    for seed in range(10):
        T = sq.stack_pose(np.random.default_rng(seed), SMALL, target, [], ws, CFG)
        assert np.isclose(sq.lowest_z(SMALL, T), sq.top_z(*target) + 0.001)
        assert np.linalg.norm(T[:2, 3] - target[1][:2, 3]) <= CFG.stack_offset_m + 1e-9
    on_top = sq.stack_pose(np.random.default_rng(0), SMALL, target, [], ws, CFG)
    assert sq.stack_pose(np.random.default_rng(1), SMALL, target, [(SMALL, on_top)], ws, CFG) is None


def test_the_first_frame_puts_every_box_down_apart_or_on_another():
    shapes = [BOX, SMALL, Shape("box", (0.1, 0.1, 0.05)), Shape("box", (0.08, 0.06, 0.04))]
    stacked = 0
    for seed in range(10):
        T = sq.initial_layout(np.random.default_rng(seed), shapes, CFG)
        if T is None:
            continue
        assert T.shape == (4, 4, 4)
        for k, (s, Tk) in enumerate(zip(shapes, T)):
            rest = [(o, To) for j, (o, To) in enumerate(zip(shapes, T)) if j != k]
            assert min_distance(s, Tk, rest) > 0.0005
            low = sq.lowest_z(s, Tk)
            assert np.isclose(low, 0.001) or any(np.isclose(low, sq.top_z(o, To) + 0.001) for o, To in rest)
            stacked += not np.isclose(low, 0.001)
            assert np.linalg.norm(Tk[:2, 3]) <= CFG.start_radius_m + CFG.stack_offset_m
    assert stacked > 0


def test_actions_respect_what_is_feasible():
    rng = np.random.default_rng(0)
    cfg = sq.SequenceConfig(max_absent=1)
    seen = set()
    for _ in range(400):
        present = rng.random(4) < 0.7
        resting = rng.random(4) < 0.6
        a = sq.choose_action(rng, present, resting, cfg)
        if a is None:
            assert not present.any() and not (~present).any()
            continue
        seen.add(a.kind)
        if a.kind == "pick":
            assert present[a.index] and (~present).sum() < 1 and present.sum() > cfg.min_present
        if a.kind == "push":
            assert present[a.index] and resting[a.index]
        if a.kind == "stack":
            assert a.target != a.index and present[a.target]
        else:
            assert a.target is None
    assert seen == set(sq.ACTIONS)
    assert sq.choose_action(rng, np.zeros(0, bool), np.zeros(0, bool), cfg) is None


def test_a_place_mostly_takes_a_picked_box_back():
    rng = np.random.default_rng(1)
    cfg = sq.SequenceConfig(action_odds=(0, 1, 0, 0), return_probability=0.8)
    present = np.array([True, False, True, True])
    picks = [sq.choose_action(rng, present, present, cfg).index for _ in range(300)]
    assert 0.7 < np.mean(np.array(picks) == 1) < 0.9


def test_events_come_from_two_frames_poses():
    T0 = np.stack([_on_table(BOX, [x, 0.0]) for x in (0.0, 0.2, 0.4, 0.6)])
    T1 = T0.copy()
    T1[1, 0, 3] += 0.03  # pushed 3 cm
    T1[2, 0, 3] += 0.001  # drifted 1 mm: no event
    before, after = np.array([True, True, True, True]), np.array([False, True, True, True])
    found = sq.frame_events([5, 6, 7, 8], [BOX] * 4, before, T0, after, T1, "push", CFG)
    assert found == [
        {"obj_id": 5, "event": "removed", "action": "push"},
        {"obj_id": 6, "event": "moved", "action": "push"},
    ]
    assert sq.frame_events([5, 6, 7, 8], [BOX] * 4, after, T1, before, T1, "place", CFG) == [
        {"obj_id": 5, "event": "added", "action": "place"}
    ]
    turned = T0.copy()
    turned[3, :3, :3] = sq.yaw_matrix(np.deg2rad(6.0)) @ T0[3, :3, :3]
    assert [e["obj_id"] for e in sq.frame_events([5, 6, 7, 8], [BOX] * 4, before, T0, before, turned, "push", CFG)] == [
        8
    ]
    assert sq.frame_events([5, 6, 7, 8], [BOX] * 4, before, T0, before, T0, None, CFG) == []
    half = T0.copy()  # a box turned half about the vertical looks as it did: no event (the tracker's rule)
    half[3, :3, :3] = sq.yaw_matrix(np.pi) @ T0[3, :3, :3]
    assert sq.frame_events([5, 6, 7, 8], [BOX] * 4, before, T0, before, half, "push", CFG) == []


def test_untouched_boxes_must_stay_within_the_tolerance():
    T0 = np.stack([_on_table(BOX, [x, 0.0]) for x in (0.0, 0.2)])
    T1 = T0.copy()
    T1[1, 1, 3] += 0.0015
    assert sq.untouched_still(T0, T1, np.array([True, True]), CFG)
    T1[1, 1, 3] += 0.001
    assert not sq.untouched_still(T0, T1, np.array([True, True]), CFG)
    assert sq.untouched_still(T0, T1, np.array([True, False]), CFG)  # the acted one may move


def test_an_action_result_is_checked_against_its_intent():
    ws = sq.Workspace(np.zeros(2), 0.5)
    shapes = [BOX, SMALL]
    T0 = np.stack([_on_table(BOX, [0.0, 0.0]), _on_table(SMALL, [0.2, 0.0])])
    pushed = T0.copy()
    pushed[1, 0, 3] += 0.05
    push = sq.Action("push", 1)
    assert sq.result_ok(push, shapes, True, T0, pushed, ws, CFG)
    assert not sq.result_ok(push, shapes, True, T0, T0, ws, CFG)  # blocked: it did not move
    stack = sq.Action("stack", 1, 0)
    stacked = T0.copy()
    stacked[1] = sq.standing_pose(SMALL, np.eye(3), np.zeros(2), sq.top_z(BOX, T0[0]) - 0.001)
    assert sq.result_ok(stack, shapes, True, T0, stacked, ws, CFG)
    assert not sq.result_ok(stack, shapes, True, T0, pushed, ws, CFG)  # slid off onto the table
    assert not sq.result_ok(sq.Action("place", 1), shapes, True, T0, stacked, ws, CFG)  # a place is on the table


def test_the_orbit_starts_at_the_first_camera_and_moves_slowly_around_the_scene():
    cam_cfg, cfg = su.CameraConfig(), sq.OrbitConfig()
    centre = np.array([0.02, -0.01, 0.03])
    for seed in range(10):
        rng = np.random.default_rng(seed)
        T0 = su.sample_camera(rng, centre, cam_cfg)
        cams = sq.orbit(rng, T0, centre, 25, cfg, cam_cfg)
        assert cams.shape == (25, 4, 4) and np.array_equal(cams[0], T0)
        az = np.unwrap([np.arctan2(*(T[:3, 3] - centre)[1::-1]) for T in cams])
        steps = np.degrees(np.diff(az))
        assert np.all(np.abs(steps) < cfg.azimuth_step_deg[1] + 0.5) and np.all(np.sign(steps) == np.sign(steps[0]))
        # the orbit turns about its look-at point, within a few cm of the centre
        assert abs(np.degrees(az[-1] - az[0])) <= cfg.max_azimuth_deg + 6.0
        moves = np.linalg.norm(np.diff(cams[:, :3, 3], axis=0), axis=1)
        assert np.all(moves < 0.08)  # a few cm per frame
        for T in cams:
            to_centre = centre - T[:3, 3]
            dist = np.linalg.norm(to_centre)
            assert cam_cfg.distance_m[0] - 0.05 <= dist <= cam_cfg.distance_m[1] + 0.05
            assert np.degrees(np.arccos(T[:3, 2] @ to_centre / dist)) < 6.0  # still looking at the scene
            assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 30])
def test_written_cameras_share_one_calibration_error(n):
    rng = np.random.default_rng(n)
    T0 = su.sample_camera(rng, np.zeros(3))
    cams = sq.orbit(rng, T0, np.zeros(3), n)
    given0, _ = su.perturb_extrinsics(rng, T0)
    written = sq.written_cameras(cams, given0)
    assert np.allclose(written[0], given0)
    D = [W @ invert_transform(C) for W, C in zip(written, cams)]
    assert all(np.allclose(d, D[0], atol=1e-12) for d in D)
    assert not np.allclose(D[0], make_transform(np.eye(3), np.zeros(3)))


def test_a_contact_push_ends_touching_a_box_on_the_table_and_clear_of_the_rest():
    ws = sq.Workspace(np.zeros(2), 0.4)
    T0 = _on_table(SMALL, [0.0, 0.0])
    target = (BOX, _on_table(BOX, [0.15, 0.02], 0.3))
    aside = (BOX, _on_table(BOX, [-0.15, 0.1]))
    on_top = (SMALL, sq.standing_pose(SMALL, np.eye(3), [-0.15, 0.1], sq.top_z(*aside)))  # not on the table
    found = 0
    for seed in range(10):
        T = sq.contact_push_pose(np.random.default_rng(seed), SMALL, T0, [target, aside, on_top], ws, CFG)
        if T is None:
            continue
        found += 1
        gaps = [min_distance(SMALL, T, [o]) for o in (target, aside)]
        assert min(gaps) <= CFG.contact_gap_m[1] + 1e-4 and min(gaps) > 0.0  # touching one of them, not in it
        assert T[2, 3] == T0[2, 3] and np.allclose(T[:3, :3], T0[:3, :3])  # slid, not turned
        assert np.linalg.norm(T[:2, 3] - T0[:2, 3]) >= CFG.push_distance_m[0]
        assert min_distance(SMALL, T, [on_top]) > 0.0
    assert found >= 5
    assert sq.contact_push_pose(np.random.default_rng(0), SMALL, T0, [on_top], ws, CFG) is None  # nothing on the table
