"""A box's faces and the rotations that rest it on each (pipeline/geometry/box_faces.py)."""

import numpy as np
import pytest

from plausible.pipeline.geometry import box_faces


def test_each_rotation_puts_its_face_down_exactly():
    R = box_faces.face_down_rotations()
    assert R.shape == (6, 3, 3)
    assert np.array_equal(np.einsum("kij,kil->kjl", R, R), np.broadcast_to(np.eye(3), (6, 3, 3)))  # rotations
    assert set(np.unique(R)) <= {-1.0, 0.0, 1.0}  # exact: no rounding left in a pose built on them
    for face, R_k in zip(box_faces.FACES, R):
        assert np.array_equal(R_k @ box_faces.face_normal(face), [0.0, 0.0, -1.0])


def test_the_upright_faces_keep_the_model_z_vertical_and_an_order_is_kept():
    R = box_faces.face_down_rotations(box_faces.UPRIGHT)
    assert np.array_equal(R[0], np.eye(3)) and np.array_equal(np.abs(R[1, :, 2]), [0.0, 0.0, 1.0])
    some = ("+y", "-z")
    assert np.array_equal(box_faces.face_down_rotations(some)[0], box_faces.face_down("+y"))
    with pytest.raises(ValueError, match="one of"):
        box_faces.face_down("z")
