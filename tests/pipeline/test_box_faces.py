"""A box's faces and the rotations that rest it on each (pipeline/geometry/box_faces.py)."""

import numpy as np
import pytest

from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.transforms import rotation_between, rpy_to_matrix


def test_each_rotation_puts_its_face_down_exactly_by_the_smallest_turn():
    R = box_faces.face_down_rotations()
    assert R.shape == (6, 3, 3)
    assert np.array_equal(np.einsum("kij,kil->kjl", R, R), np.broadcast_to(np.eye(3), (6, 3, 3)))  # rotations
    assert set(np.unique(R)) <= {-1.0, 0.0, 1.0} and not np.signbit(R[R == 0]).any()  # exact
    for face, R_k in zip(box_faces.FACES, R):
        n = box_faces.face_normal(face)
        assert np.array_equal(R_k @ n, [0.0, 0.0, -1.0])
        assert np.array_equal(R_k, rotation_between(n, np.array([0.0, 0.0, -1.0])))
        assert np.allclose(rpy_to_matrix(np.array([*box_faces.FACE_DOWN_RP[face], 0.0])), R_k, atol=1e-15)


def test_the_upright_faces_keep_the_model_z_vertical_and_an_order_is_kept():
    R = box_faces.face_down_rotations(box_faces.UPRIGHT)
    assert np.array_equal(R[0], np.eye(3)) and np.array_equal(np.abs(R[1, :, 2]), [0.0, 0.0, 1.0])
    assert np.array_equal(box_faces.face_down_rotations(("+y", "-z"))[0], box_faces.face_down("+y"))
    with pytest.raises(ValueError, match="one of"):
        box_faces.face_down("z")


def test_the_axis_rotations_are_the_24_proper_signed_permutations():
    R = box_faces.axis_rotations()
    assert R.shape == (24, 3, 3) and np.allclose(np.linalg.det(R), 1.0)
    assert len({r.tobytes() for r in R}) == 24 and set(np.unique(np.abs(R))) == {0.0, 1.0}
