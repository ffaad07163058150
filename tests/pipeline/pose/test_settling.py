import numpy as np
import pytest

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import settling

H = np.array([0.05, 0.04, 0.03])
CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * H


def _state(xyz, rpy=(0.0, 0.0, 0.0)):
    return np.concatenate([xyz, matrix_to_quat(rpy_to_matrix(np.array(rpy)))])


def test_objects_fall_onto_the_table_and_onto_each_other_not_into_them():
    states = np.stack([_state([0, 0, 0.3]), _state([0.01, 0, 0.6]), _state([0.5, 0, 0.2])])
    out = settling.drop_to_support(states, [CORNERS] * 3, clearance_m=0.0)
    assert out[0, 2] == pytest.approx(0.03) and out[2, 2] == pytest.approx(0.03)  # on the table
    assert out[1, 2] == pytest.approx(0.09)  # on the first box
    assert np.array_equal(out[:, 3:], states[:, 3:])


def test_nothing_moves_up_and_a_neighbour_level_with_an_object_blocks_its_drop():
    sunk = _state([0, 0, 0.02])  # 1 cm into the table: left to the simulation
    beside = np.stack([_state([0, 0, 0.1]), _state([0.06, 0, 0.12])])  # footprints overlap, level
    assert np.array_equal(settling.drop_to_support(sunk[None], [CORNERS]), sunk[None])
    out = settling.drop_to_support(beside, [CORNERS] * 2)
    assert out[0, 2] == beside[0, 2] and out[1, 2] == beside[1, 2]


def test_the_quasi_static_roll_picks_the_face_of_the_largest_ratio():
    # a 4 x 4 x 20 cm box tilted 5 deg stands on its small end (its centre of mass is over it up to
    # atan(2 / 10) = 11.3 deg); tilted 30 deg it falls on its side
    tall = np.array([0.02, 0.02, 0.1])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * tall
    for tilt, axis in ((np.radians(5), 2), (np.radians(10), 2), (np.radians(13), 1), (np.radians(30), 1)):
        s = settling.drop_to_support(_state([0, 0, 0.5], (tilt, 0.0, 0.0))[None], [corners], 0.0)[0]
        rolled = settling.topple_box(s, tall)
        R = quat_to_matrix(rolled[3:])
        down = np.argmax(np.abs(R.T @ [0, 0, -1]))
        assert down == axis
        low = (corners @ R.T + rolled[:3])[:, 2]
        assert np.sort(low)[:4] == pytest.approx(0.0, abs=1e-9)  # flat on the table
        assert np.min(low) == pytest.approx(0.0, abs=1e-9)


def test_only_boxes_alone_on_the_table_are_rolled():
    tilted = _state([0, 0, 0.0], (0.5, 0.3, 0.0))
    near = _state([0.07, 0, 0.03])
    states = settling.drop_to_support(np.stack([tilted, near]), [CORNERS] * 2)
    kept = settling.topple_isolated_boxes(states, [CORNERS] * 2, [H, H])
    assert np.array_equal(kept, states)  # its roll would reach the neighbour
    alone = settling.topple_isolated_boxes(states[:1], [CORNERS], [H])
    assert np.max(np.abs(quat_to_matrix(alone[0, 3:])[2])) == pytest.approx(1.0)
    assert np.array_equal(settling.topple_isolated_boxes(states[:1], [CORNERS], [None]), states[:1])
