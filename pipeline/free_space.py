"""Free-space tests against an observed depth image: what the camera would have seen."""

from __future__ import annotations

import numpy as np

from pipeline import camera


def in_free_space(points_cam: np.ndarray, depth_m: np.ndarray, intr: camera.Intrinsics, margin_m: float) -> np.ndarray:
    """(k,) bool: points the camera would have seen: more than ``margin_m`` in front of the depth
    measured at their pixel. Points off the image, behind the camera or over pixels without a
    reading are not judged (False).

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    """
    p = np.asarray(points_cam, np.float64).reshape(-1, 3)
    out = np.zeros(len(p), bool)
    front = p[:, 2] > 1e-6
    if not front.any():
        return out
    uv = camera.project(p[front], intr)
    u, v = np.round(uv[:, 0]).astype(np.int64), np.round(uv[:, 1]).astype(np.int64)
    h, w = depth_m.shape
    inb = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    z_obs = np.zeros(len(u))
    z_obs[inb] = depth_m[v[inb], u[inb]]
    idx = np.flatnonzero(front)
    out[idx] = inb & (z_obs > 0) & (p[front, 2] < z_obs - margin_m)
    return out


def on_observed_surface(points_cam: np.ndarray, depth_m: np.ndarray, intr: camera.Intrinsics, tolerance_m: float) -> np.ndarray:
    """(k,) bool: points the camera saw: within ``tolerance_m`` of the depth measured at their pixel.

    Points off the image, behind the camera or over pixels without a reading are False.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    depth_m : (h, w) float, m, 0 = no reading
    """
    p = np.asarray(points_cam, np.float64).reshape(-1, 3)
    out = np.zeros(len(p), bool)
    front = np.flatnonzero(p[:, 2] > 1e-6)
    if len(front) == 0:
        return out
    uv = np.round(camera.project(p[front], intr)).astype(np.int64)
    h, w = depth_m.shape
    inb = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    z_obs = np.zeros(len(front))
    z_obs[inb] = depth_m[uv[inb, 1], uv[inb, 0]]
    out[front] = inb & (z_obs > 0) & (np.abs(p[front, 2] - z_obs) <= tolerance_m)
    return out
