"""Continuous symmetries in the pose errors: a can turned about its axis is the same pose."""

import numpy as np
import pytest

from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.transforms import geodesic_angle, rpy_to_matrix
from plausible.pipeline.types import ObjectModel

R_CAN, H_CAN = 0.03, 0.12


def _can() -> ObjectModel:
    """Ring vertices of a can (axis z), its end-over-end flip as its discrete symmetry."""
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    rings = [np.c_[R_CAN * np.cos(a), R_CAN * np.sin(a), np.full_like(a, z)] for z in np.linspace(-0.06, 0.06, 7)]
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    size = np.array([2 * R_CAN, 2 * R_CAN, H_CAN])
    return ObjectModel(1, np.concatenate(rings), np.zeros((0, 3), np.int64), size, 0.13, False, 0.2, 0.5, 0.0, (flip,))


AXIS = ((np.array([0.0, 0.0, 1.0]), np.zeros(3)),)


def test_closest_turn_is_the_best_of_all_turns():
    rng = np.random.default_rng(3)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for _ in range(5):
        R_est, R_base = (rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(2))
        best = pose_errors.closest_turn(R_est, R_base, axis)
        grid = np.linspace(-np.pi, np.pi, 3601)
        angles = [geodesic_angle(R_est, R_base @ pose_errors.axis_rotation(axis, g)) for g in grid]
        assert geodesic_angle(R_est, R_base @ pose_errors.axis_rotation(axis, best)) <= min(angles) + 1e-9


def test_a_can_turned_about_its_axis_or_flipped_costs_nothing_tilted_it_does():
    model, R = _can(), rpy_to_matrix(np.array([0.4, -0.2, 1.3]))
    t = np.array([0.05, -0.02, 0.7])
    turned = R @ pose_errors.axis_rotation(AXIS[0][0], np.radians(73))
    e = pose_errors.instance_errors(turned, t, R, t, model, np.eye(4), AXIS)
    assert e["rotation_error_deg"] < 1e-6 and e["add_s_mm"] < 2.0 and e["mssd_mm"] < 2.0
    plain = pose_errors.instance_errors(turned, t, R, t, model, np.eye(4))  # without the axis: 73 degrees
    assert plain["rotation_error_deg"] == pytest.approx(73, abs=1e-6) and plain["mssd_mm"] > 30
    flipped = turned @ rpy_to_matrix(np.array([np.pi, 0.0, 0.0]))
    assert pose_errors.instance_errors(flipped, t, R, t, model, np.eye(4), AXIS)["rotation_error_deg"] < 1e-6
    tilted = turned @ rpy_to_matrix(np.array([np.radians(20), 0.0, 0.0]))
    e = pose_errors.instance_errors(tilted, t, R, t, model, np.eye(4), AXIS)
    assert e["rotation_error_deg"] == pytest.approx(20, abs=1e-6) and e["mssd_mm"] > 10


def test_an_axis_off_the_origin_moves_the_symmetric_position():
    model, R, t = _can(), np.eye(3), np.array([0.0, 0.0, 0.8])
    offset = np.array([0.02, 0.0, 0.0])  # the axis runs through (2 cm, 0, 0) of the model frame
    Q = pose_errors.axis_rotation(np.array([0.0, 0.0, 1.0]), np.pi)
    t_turned = t + R @ (offset - Q @ offset)  # the same object turned half about that axis: 4 cm away
    e = pose_errors.instance_errors(R @ Q, t_turned, R, t, model, np.eye(4), ((np.array([0.0, 0.0, 1.0]), offset),))
    assert e["position_error_cm"] < 1e-6 and e["rotation_error_deg"] < 1e-6
    e = pose_errors.instance_errors(R @ Q, t_turned, R, t, model, np.eye(4), AXIS)
    assert e["position_error_cm"] == pytest.approx(4.0)
