"""How much of what the camera sees above the table an estimate explains.

The share of observed points above the support plane that lie within a tolerance of the
surface of some estimated object. A wrong assignment, a missing object or an unlisted one
leaves points unexplained; a low share is worth a look whatever the likelihood says.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix

EXPLAINED_TOL_M = 0.01  # a point within this of an estimated object's surface is explained


def box_surface_distance(points: np.ndarray, state: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Unsigned distance (m) from points to the surface of a posed box (inside points too).

    Parameters
    ----------
    points : (k, 3) float64
        World points (m).
    state : (7,) float64
        Box pose (x, y, z, qw, qx, qy, qz), world frame.
    half_extents : (3,) float64
        Half sizes (m).

    Returns
    -------
    (k,) float64
    """
    local = (np.asarray(points, dtype=np.float64) - state[:3]) @ quat_to_matrix(state[3:7])
    q = np.abs(local) - np.asarray(half_extents, dtype=np.float64)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return np.abs(outside + inside)


def cylinder_surface_distance(
    points: np.ndarray, state: np.ndarray, radius_m: float, half_height_m: float, axis: int
) -> np.ndarray:
    """Unsigned distance (m) from points (k, 3) to the surface of a posed solid cylinder whose
    axis is body axis ``axis`` (state: (7,) world pose of its centre)."""
    local = (np.asarray(points, dtype=np.float64) - state[:3]) @ quat_to_matrix(state[3:7])
    radial = np.linalg.norm(np.delete(local, axis, axis=1), axis=1) - radius_m
    along = np.abs(local[:, axis]) - half_height_m
    q = np.column_stack([radial, along])
    return np.abs(np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.max(q, axis=1), 0.0))


def explained_share(points: np.ndarray, states: np.ndarray, shapes: list, tol_m: float = EXPLAINED_TOL_M) -> float:
    """Share of ``points`` (k, 3), world m, within ``tol_m`` of the surface of an estimated object.

    Parameters
    ----------
    points : (k, 3) float64
    states : (m, 7) float64
        World poses.
    shapes : list of m
        Each object's ``ObjectModel.ray_shape`` (``("box", half_extents)`` or ``("cylinder",
        radius, half_height, axis)``), or a (3,) half-extents array (its bounding box).

    Returns
    -------
    float, NaN without points
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return float("nan")
    near = np.zeros(len(points), bool)
    for s, shape in zip(np.asarray(states, dtype=np.float64), shapes):
        if isinstance(shape, tuple) and shape[0] == "cylinder":
            near |= cylinder_surface_distance(points, s, *shape[1:]) <= tol_m
        else:
            half = shape[1] if isinstance(shape, tuple) else shape
            near |= box_surface_distance(points, s, np.asarray(half, dtype=np.float64)) <= tol_m
    return float(np.mean(near))
