"""How deep posed boxes and their footprints overlap (pure functions)."""

import numpy as np
import pytest

from plausible.pipeline.geometry.box_overlap import footprint_overlap_m, penetration_depth
from plausible.pipeline.geometry.transforms import matrix_to_quat, rpy_to_matrix

H = np.array([0.05, 0.04, 0.03])


def _at(xyz, yaw=0.0, roll=0.0) -> np.ndarray:
    return np.concatenate([xyz, matrix_to_quat(rpy_to_matrix(np.array([roll, 0.0, yaw])))])


@pytest.mark.parametrize("dx", [0.09, 0.095, 0.099])
def test_side_by_side_boxes_overlap_by_what_they_share_along_x(dx):
    a, b = _at([0, 0, 0.03]), _at([dx, 0, 0.03])
    assert penetration_depth(a, H, b, H) == pytest.approx(0.10 - dx, abs=1e-9)
    assert footprint_overlap_m(a, H, b, H) == pytest.approx(0.10 - dx, abs=1e-9)


def test_apart_boxes_are_negative_and_a_stack_overlaps_in_footprint_only():
    a = _at([0, 0, 0.03])
    assert penetration_depth(a, H, _at([0.2, 0, 0.03]), H) < 0  # side by side, apart
    top = _at([0.01, 0, 0.0905])  # resting on a: 0.5 mm above its top
    assert penetration_depth(a, H, top, H) < 0
    assert footprint_overlap_m(a, H, top, H) == pytest.approx(0.08, abs=1e-9)  # the smaller of 9 cm (x) and 8 cm (y)


def test_a_turned_box_is_tested_on_its_own_axes():
    a = _at([0, 0, 0.03])
    # turned 45 degrees, its corner reaches 0.05 * cos45 + 0.04 * sin45 ~ 6.4 cm from its centre along x
    b = _at([0.05 + 0.0636 - 0.005, 0, 0.03], yaw=np.pi / 4)
    assert 0.0 < penetration_depth(a, H, b, H) < 0.01
    assert penetration_depth(a, H, _at([0.05 + 0.0636 + 0.005, 0, 0.03], yaw=np.pi / 4), H) < 0
    # and a box tilted onto its edge still has a footprint
    assert footprint_overlap_m(a, H, _at([0.0, 0.0, 0.2], roll=np.pi / 2), H) > 0.05
