"""Free-space tests against an observed depth image: what the camera would have seen."""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry import camera, checks


def observed_depth(points_cam: np.ndarray, depth_m: np.ndarray, intr: camera.Intrinsics) -> np.ndarray:
    """(k,) float64, m: the depth measured at each point's pixel; 0 where there is none (no
    reading, off the image, or the point behind the camera).

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    """
    p = checks.points("points_cam", points_cam)
    z_obs = np.zeros(len(p))
    front = np.flatnonzero(p[:, 2] > 1e-6)
    if len(front) == 0:
        return z_obs
    uv = camera.project(p[front], intr)
    u, v = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
    h, w = depth_m.shape
    inb = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    z_obs[front[inb]] = depth_m[v[inb], u[inb]]
    return z_obs


def in_free_space(points_cam: np.ndarray, depth_m: np.ndarray, intr: camera.Intrinsics, margin_m: float) -> np.ndarray:
    """(k,) bool: points the camera would have seen: more than ``margin_m`` in front of the depth
    measured at their pixel. Points off the image, behind the camera or over pixels without a
    reading are not judged (False).

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    """
    p = checks.points("points_cam", points_cam)
    z_obs = observed_depth(p, depth_m, intr)
    return (z_obs > 0) & (p[:, 2] < z_obs - margin_m)


def above_seen_table(
    points_cam: np.ndarray,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    support: tuple[np.ndarray, float],
    tolerance_m: float,
) -> np.ndarray:
    """(k,) bool: points above the table on a ray that the camera saw reach the table.

    Where a pixel's reading is the table itself (within ``tolerance_m`` of the support plane),
    everything above the table in front of it is free, however close to the table: a free-space
    margin along the ray (:func:`in_free_space`) would leave a wedge just above the table.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    intr : Intrinsics
    support : ((3,) float64, float)
        Support plane ``n . x + d = 0``, ``n`` toward the objects.
    tolerance_m : float
    """
    p = checks.points("points_cam", points_cam)
    n, d = np.asarray(support[0], np.float64), float(support[1])
    z_obs = observed_depth(p, depth_m, intr)
    seen = p * (z_obs / np.where(p[:, 2] > 1e-6, p[:, 2], np.inf))[:, None]  # the reading on each point's ray
    table = (z_obs > 0) & (np.abs(seen @ n + d) <= tolerance_m)
    return table & (p @ n + d > 0) & (p[:, 2] < z_obs)


def on_observed_surface(
    points_cam: np.ndarray, depth_m: np.ndarray, intr: camera.Intrinsics, tolerance_m: float
) -> np.ndarray:
    """(k,) bool: points the camera saw: within ``tolerance_m`` of the depth measured at their pixel.

    Points off the image, behind the camera or over pixels without a reading are False.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    """
    p = checks.points("points_cam", points_cam)
    z_obs = observed_depth(p, depth_m, intr)
    return (z_obs > 0) & (np.abs(p[:, 2] - z_obs) <= tolerance_m)
