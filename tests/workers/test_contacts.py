"""The contact graph and the 1 s stability check of a final estimate (real pybullet)."""

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat
from plausible.workers.physics.collision_shapes import BodySpec
from plausible.workers.physics.world import PhysicsWorld

H = [0.05, 0.04, 0.03]  # half extents (m)


def _box(h=H):
    return BodySpec(np.array(h, float), None, np.zeros(3), 0.2, 0.6, 0.0)


def _rot_y(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def test_a_stack_rests_on_the_table_and_the_lower_box():
    w = PhysicsWorld()
    w.set_bodies([_box(), _box()])
    states = np.array([[0, 0, 0.03, 1, 0, 0, 0], [0.01, 0, 0.09, 1, 0, 0, 0]], float)
    assert w.supports(states) == [[-1], [0]]  # the lower box is not held up by the upper one
    assert w.displacement(states).max() < 0.002  # at rest
    w.close()


def test_boxes_side_by_side_hold_neither_up():
    w = PhysicsWorld()
    w.set_bodies([_box(), _box()])
    states = np.array([[0, 0, 0.03, 1, 0, 0, 0], [0.1005, 0, 0.03, 1, 0, 0, 0]], float)
    assert w.supports(states) == [[-1], [-1]]
    w.close()


def test_a_leaning_box_rests_on_the_table_and_its_neighbour():
    w = PhysicsWorld()
    thin = [0.01, 0.04, 0.06]
    w.set_bodies([_box([0.03, 0.04, 0.07]), _box(thin)])  # the thin box leans on the tall one's side
    R = _rot_y(-20.0)  # leaning towards -x, onto the first box
    corners = np.array([[sx * thin[0], 0.0, sz * thin[2]] for sx in (-1, 1) for sz in (-1, 1)]) @ R.T
    lean = np.concatenate([[0.0, 0.0, 0.0], matrix_to_quat(R)])
    lean[2] = -corners[:, 2].min() + 0.0005  # its lowest edge on the table
    lean[0] = 0.03 - corners[:, 0].min() + 0.0005  # its leftmost point at the first box's side
    states = np.array([[0, 0, 0.07, 1, 0, 0, 0], lean])
    sup = w.supports(states, within_m=0.004)
    assert sup[0] == [-1] and sup[1] == [-1, 0]
    w.close()


def test_a_floating_box_moves_in_a_second_of_simulation():
    w = PhysicsWorld()
    w.set_bodies([_box()])
    states = np.array([[0, 0, 0.10, 1, 0, 0, 0]], float)
    assert w.supports(states) == [[]]
    assert w.displacement(states)[0] > 0.05  # it falls
    w.close()
