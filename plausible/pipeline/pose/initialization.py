"""Box geometry of resting objects: the world AABB of a rotated box (its face-down rotations:
:mod:`plausible.pipeline.geometry.box_faces`)."""

from __future__ import annotations

import numpy as np


def world_aabb_half_extents(half_extents: np.ndarray, R_world_obj: np.ndarray) -> np.ndarray:
    """Half extents (..., 3) of the world-axis-aligned box around rotated boxes.

    Parameters
    ----------
    half_extents : (..., 3) float64
    R_world_obj : (..., 3, 3) float64
    """
    return np.einsum("...ij,...j->...i", np.abs(R_world_obj), half_extents)
