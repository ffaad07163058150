"""Object symmetries and pose errors that respect them (boxes: the 180-degree turns about their axes)."""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.transforms import geodesic_angle


def box_symmetries(size: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """Proper rotations (k, 3, 3) mapping a centred box of ``size`` onto itself.

    All signed permutation matrices with determinant +1 that permute only axes of equal
    length (within ``tol``, m): 4 for a box of three distinct sides, 8 with two equal, 24
    for a cube. The identity is first.

    Parameters
    ----------
    size : (3,) float64
        Side lengths (m).
    """
    size = np.asarray(size, dtype=np.float64)
    out = [np.eye(3)]
    for R in box_faces.axis_rotations().transpose(0, 2, 1):  # signed permutations: |R| @ size permutes the sides
        if np.all(np.abs(np.abs(R) @ size - size) <= tol) and not np.allclose(R, np.eye(3)):
            out.append(R)
    return np.array(out)


def cylinder_symmetries(axis: int, steps: int = 36) -> np.ndarray:
    """Rotations (2 steps, 3, 3) approximating a solid cylinder's symmetries about model ``axis``:
    ``steps`` turns about the axis, each also flipped end over end. The identity is first."""
    out = []
    other = (axis + 1) % 3
    flip = -np.eye(3)
    flip[other, other] = 1.0  # 180 degrees about a perpendicular axis
    for a in np.linspace(0.0, 2 * np.pi, steps, endpoint=False):
        R = np.eye(3)
        p, q = [k for k in range(3) if k != axis]
        R[p, p], R[p, q], R[q, p], R[q, q] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
        out.append(R)
    return np.array(out + [R @ flip for R in out])


def object_symmetries(model) -> np.ndarray:
    """Proper rotations (k, 3, 3) an estimate may be off by without being wrong: a box's
    (:func:`box_symmetries`), a cylinder's (:func:`cylinder_symmetries`), else the model's
    listed discrete ones. The identity is first."""
    if getattr(model, "cylinder_axis", -1) >= 0:
        return cylinder_symmetries(model.cylinder_axis)
    if model.is_box:
        return box_symmetries(model.size)
    return np.array([np.eye(3)] + [np.asarray(s, np.float64)[:3, :3] for s in model.symmetries])


def closest_symmetric_rotation(R_est: np.ndarray, R_gt: np.ndarray, symmetries: np.ndarray) -> np.ndarray:
    """The ground-truth rotation ``R_gt @ S`` (3, 3) closest to ``R_est`` over symmetries ``S``."""
    candidates = np.einsum("ij,kjl->kil", R_gt, symmetries)
    k = int(np.argmin(geodesic_angle(np.broadcast_to(R_est, candidates.shape), candidates)))
    return candidates[k]
