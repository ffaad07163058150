"""A front-back symmetry prior for what no mirror plane completed: reflection through the silhouette rim.

The camera sees an object up to its silhouette; the 3D points along the silhouette (the rim)
lie, for a round or boxy object, near the section that separates the visible front from the
hidden back. Mirroring the object's points through the plane fitted to its rim gives a guess
of the back that is exact for a ball and close for most compact objects. It is only a guess:
these points never enter the cloud directly; they shape the closed mesh where the cloud has
holes (farther than ``gap`` from every point), and the mesh in turn closes the cloud
(``closure``). Mirrored points in observed free space or below the support plane are dropped.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from pipeline import camera
from pipeline.free_space import in_free_space


def rim_points(points_cam: np.ndarray, intr: camera.Intrinsics) -> np.ndarray:
    """The points of an object's segment that lie on the boundary of its image region.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
        The observed segment (camera frame).
    intr : Intrinsics

    Returns
    -------
    (r, 3) float64, m
    """
    p = np.asarray(points_cam, np.float64).reshape(-1, 3)
    uv = np.round(camera.project(p, intr)).astype(np.int64)
    lo = uv.min(axis=0) - 2
    idx = uv - lo
    shape = tuple(idx.max(axis=0)[::-1] + 3)
    mask = np.zeros(shape, bool)
    mask[idx[:, 1], idx[:, 0]] = True
    mask = ndimage.binary_closing(mask, iterations=2)
    mask = ndimage.binary_fill_holes(mask)
    edge = mask & ~ndimage.binary_erosion(mask, iterations=2)
    return p[edge[idx[:, 1], idx[:, 0]]]


def rim_plane(rim: np.ndarray, depth_quantile: float = 0.85) -> tuple[np.ndarray, float] | None:
    """Plane ``n . x + d = 0`` of the rim, ``n`` toward the camera; None if too few points.

    The orientation is the rim's least-squares plane. Its offset is not the rim's mean: the
    points seen within a pixel or two of a silhouette lie on a surface turning away from the
    camera, well in front of the true contour (by ``sqrt(2 r delta)``: 12 mm for a 4 cm ball
    and a 2 mm band), so the plane goes through the deeper rim points (``depth_quantile`` of their depth along it).
    """
    rim = np.asarray(rim, np.float64).reshape(-1, 3)
    if len(rim) < 10:
        return None
    c = rim.mean(axis=0)
    _, _, vt = np.linalg.svd(rim - c, full_matrices=False)
    n = vt[2] if vt[2] @ c < 0 else -vt[2]  # the camera (origin) on the positive side
    return n, float(np.quantile(-(rim @ n), depth_quantile))


def back_guess(
    cloud_cam: np.ndarray,
    segment_cam: np.ndarray,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    support: tuple[np.ndarray, float],
    gap_m: float,
    margin_m: float,
) -> np.ndarray:
    """Points of the cloud mirrored through the rim plane that fill its holes.

    Parameters
    ----------
    cloud_cam : (k, 3) float64, m
        The completed cloud so far.
    segment_cam : (s, 3) float64, m
        The observed segment (for the rim).
    depth_m : (h, w) float, m
    intr : Intrinsics
    support : ((3,) float64, float)
        Support plane, normal toward the object.
    gap_m : float
        Only mirrored points farther than this from the cloud are kept.
    margin_m : float
        Free-space margin.

    Returns
    -------
    (q, 3) float64, m
    """
    plane = rim_plane(rim_points(segment_cam, intr))
    if plane is None:
        return np.zeros((0, 3))
    n, d = plane
    pts = np.asarray(cloud_cam, np.float64)
    front = pts[pts @ n + d > 0]  # the side facing the camera is mirrored to the back
    mirrored = front - 2.0 * (front @ n + d)[:, None] * n
    sn, sd = support
    keep = (mirrored @ sn + sd > -0.002) & ~in_free_space(mirrored, depth_m, intr, margin_m)
    mirrored = mirrored[keep]
    if len(mirrored) == 0:
        return mirrored
    far = cKDTree(pts).query(mirrored)[0] > gap_m
    return mirrored[far]
