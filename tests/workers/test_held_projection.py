"""Projections that hold still what a move left alone (real pybullet), and which objects those are."""

import numpy as np

from plausible.pipeline.pose.settling import held_objects
from plausible.workers.physics.collision_shapes import BodySpec, extreme_points
from plausible.workers.physics.world import PhysicsWorld

H = np.array([0.05, 0.04, 0.03])  # half extents (m)


def _box():
    return BodySpec(H.copy(), None, np.zeros(3), 0.2, 0.6, 0.0)


def _points(m):
    return [extreme_points(_box()) for _ in range(m)]


def _scene():
    """A stack (0 under 1), a box (2) touching box 0's side, and a box (3) apart."""
    return np.array(
        [
            [0.0, 0.0, 0.03, 1, 0, 0, 0],
            [-0.005, 0.0, 0.0905, 1, 0, 0, 0],
            [0.1005, 0.0, 0.03, 1, 0, 0, 0],
            [0.4, 0.3, 0.03, 1, 0, 0, 0],
        ],
        float,
    )


def test_what_rests_on_a_moved_object_moves_with_it_and_the_rest_is_held():
    base = _scene()
    moved = base.copy()
    moved[0, 0] -= 0.02  # the bottom of the stack pulled aside
    held = held_objects(moved, base, _points(4))
    assert held.tolist() == [
        False,
        False,
        True,
        True,
    ]  # the box on it may fall; its side neighbour and the far box are held
    top = base.copy()
    top[1, 1] += 0.01  # the top box moved: nothing rests on it
    assert held_objects(top, base, _points(4)).tolist() == [True, False, True, True]


def test_nothing_held_when_everything_moved_and_everything_when_nothing_did():
    base = _scene()
    assert not held_objects(base + [0.001, 0, 0, 0, 0, 0, 0], base, _points(4)).any()
    assert held_objects(base, base, _points(4)).all()


def test_a_held_projection_keeps_the_unmoved_boxes_exactly_and_restores_their_masses():
    w = PhysicsWorld()
    w.set_bodies([_box() for _ in range(4)])
    base, settled, _ = w.project(_scene())
    assert settled
    cand = base.copy()
    cand[3, :2] += [0.03, -0.02]  # the far box moved and lifted a little
    cand[3, 2] += 0.01
    got, settled, _ = w.project(cand, base)
    assert settled
    assert np.array_equal(got[:3], base[:3])  # held: not a bit changed
    assert abs(got[3, 2] - 0.03) < 0.002 and np.allclose(got[3, :2], cand[3, :2], atol=0.005)  # landed on the table
    # the masses are back: the same bodies fall when lifted in a plain projection
    lifted = base.copy()
    lifted[:, 2] += 0.05
    fell, _, _ = w.project(lifted)
    assert np.all(fell[[0, 2, 3], 2] < 0.035)
    w.close()


def test_a_held_projection_drops_what_lost_its_support():
    w = PhysicsWorld()
    w.set_bodies([_box() for _ in range(4)])
    base, _, _ = w.project(_scene())
    cand = base.copy()
    cand[0, :2] = [-0.25, -0.2]  # the stack's bottom box taken away
    got, settled, _ = w.project(cand, base)
    assert settled
    assert got[1, 2] < 0.035  # the top box fell onto the table
    assert np.array_equal(got[[2, 3]], base[[2, 3]])
    w.close()


def test_a_move_into_a_held_box_is_simulated_whole_rather_than_left_inside_it():
    w = PhysicsWorld()
    w.set_bodies([_box() for _ in range(4)])
    base, _, _ = w.project(_scene())
    cand = base.copy()
    cand[3, :3] = base[2, :3] + [0.03, 0.0, 0.0]  # the far box put 3 cm into box 2 (which is held)
    got, _, _ = w.project(cand, base)
    pen = w.penetration_depths(got)
    assert pen.max() < 0.004
    w.close()
