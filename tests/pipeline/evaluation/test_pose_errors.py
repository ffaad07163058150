import numpy as np
import pytest

from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.symmetry import box_symmetries
from plausible.pipeline.geometry.transforms import rpy_to_matrix
from plausible.pipeline.types import ObjectModel


def _box(size=(0.1, 0.2, 0.3)):
    size = np.array(size)
    syms = []
    for R in box_symmetries(size):
        T = np.eye(4)
        T[:3, :3] = R
        syms.append(T)
    return ObjectModel(
        1,
        np.zeros((8, 3)),
        np.zeros((12, 3), np.int64),
        size,
        float(np.linalg.norm(size)),
        True,
        1.0,
        0.5,
        0.0,
        tuple(syms),
    )


def test_a_symmetric_flip_costs_nothing_and_a_quarter_turn_costs_90_degrees():
    model, R = _box(), rpy_to_matrix(np.array([0.3, -0.2, 1.0]))
    t = np.array([0.0, 0.1, 0.8])
    flipped = R @ rpy_to_matrix(np.array([0.0, 0.0, np.pi]))
    e = pose_errors.instance_errors(flipped, t, R, t, model, np.eye(4))
    assert e["rotation_error_deg"] < 1e-6 and e["add_s_mm"] < 1e-6 and e["position_error_cm"] == 0
    e = pose_errors.instance_errors(flipped, t + [0.01, 0, 0], R, t, model, np.eye(4))
    assert e["position_error_cm"] == pytest.approx(1.0) and 0 < e["add_s_mm"] <= 10.0
    turned = R @ rpy_to_matrix(np.array([0.0, 0.0, np.pi / 2]))  # not a symmetry of this box
    e = pose_errors.instance_errors(turned, t, R, t, model, np.eye(4))
    assert e["rotation_error_deg"] == pytest.approx(90.0) and e["add_s_mm"] > 10


def test_matching_pairs_nearest_instances_of_the_same_object():
    class G:
        def __init__(self, obj_id, t):
            self.obj_id, self.t_m2c_m = obj_id, np.array(t, float)

    gt = [G(1, [0, 0, 1]), G(1, [0.3, 0, 1]), G(2, [0, 0.3, 1])]
    est = [{"obj_id": 1, "t_m": np.array([0.29, 0, 1])}, {"obj_id": 1, "t_m": np.array([0.01, 0, 1])}]
    assert sorted(pose_errors.match_instances(est, gt)) == [(0, 1), (1, 0)]


def test_summary_statistics():
    group = [
        {
            "position_error_cm": p,
            "rotation_error_deg": r,
            "roll_error_deg": 0.0,
            "pitch_error_deg": 0.0,
            "yaw_error_deg": r,
            "add_s_mm": 1.0,
        }
        for p, r in ((0.5, 1.0), (2.0, 3.0))
    ]
    s = pose_errors.summarize(group)
    assert s["n"] == 2 and s["position_cm_mean"] == pytest.approx(1.25) and s["within_1cm_5deg"] == 0.5
    assert s["yaw_deg_var"] == pytest.approx(1.0)
    assert pose_errors.summarize([]) == {"n": 0}
