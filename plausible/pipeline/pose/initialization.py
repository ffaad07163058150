"""Box geometry of resting objects: the six face-down rotations and the world AABB of a rotated box."""

from __future__ import annotations

import numpy as np

# The six rotations that put each body axis (+-x, +-y, +-z) up: a box resting on a face.
_FACE_UP = np.array(
    [
        np.eye(3),
        [[1, 0, 0], [0, -1, 0], [0, 0, -1]],
        [[0, 0, 1], [0, 1, 0], [-1, 0, 0]],
        [[0, 0, -1], [0, 1, 0], [1, 0, 0]],
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
        [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
    ],
    dtype=np.float64,
)


def face_down_rotations() -> np.ndarray:
    """(6, 3, 3) rotations resting a body on each of its six axis-aligned faces."""
    return _FACE_UP.copy()


def world_aabb_half_extents(half_extents: np.ndarray, R_world_obj: np.ndarray) -> np.ndarray:
    """Half extents (..., 3) of the world-axis-aligned box around rotated boxes.

    Parameters
    ----------
    half_extents : (..., 3) float64
    R_world_obj : (..., 3, 3) float64
    """
    return np.einsum("...ij,...j->...i", np.abs(R_world_obj), half_extents)
