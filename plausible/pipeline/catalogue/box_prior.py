"""A flat-faced prior: a box seen from one side is still a box.

A box resting on the table (on any face) shows its whole top face to a camera above it, so the
selected points' footprint on the table (their projection) is the box's footprint and their
highest points its top. When the top points cover the footprint's minimum-area rectangle (a
cylinder's disc covers pi/4 of it, a hexagon 3/4, a ball's cap much less) and nearly every
selected point lies on that box's surface, the object is taken for that box: its faces complete
the cloud where no observation reached and close the mesh. Frames: camera, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError


@dataclass(frozen=True)
class Box:
    """An oriented box on the support plane.

    Attributes
    ----------
    centre : (3,) float64, m, camera frame
    axes : (3, 3) float64
        Rows: unit axes (two in the table's plane, the third its normal, up), camera frame.
    half_extents : (3,) float64, m
    """

    centre: np.ndarray
    axes: np.ndarray
    half_extents: np.ndarray

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The box as a closed mesh: vertices (8, 3) m and outward faces (12, 3) int64."""
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], np.float64)
        verts = self.centre + (signs * self.half_extents) @ self.axes
        faces = np.array(
            [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
            np.int64,
        )  # fmt: skip
        if np.linalg.det(self.axes) < 0:
            faces = faces[:, ::-1]
        return verts, faces

    def explains(self, points: np.ndarray, tolerance_m: float) -> np.ndarray:
        """(k,) bool: points (k, 3) within ``tolerance_m`` of the surface or inside (a hole in a face)."""
        local = np.abs((np.asarray(points, np.float64) - self.centre) @ self.axes.T) - self.half_extents
        return np.all(local <= 0, axis=1) | (self.surface_distance(points) < tolerance_m)

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(k,) m: distance of each point (k, 3) to the box's surface."""
        local = np.abs((np.asarray(points, np.float64) - self.centre) @ self.axes.T) - self.half_extents
        outside = np.linalg.norm(np.maximum(local, 0.0), axis=1)
        inside = -np.max(np.minimum(local, 0.0), axis=1)
        return np.where(np.all(local <= 0, axis=1), inside, outside)


def _plane_basis(n: np.ndarray) -> np.ndarray:
    """(2, 3): two unit vectors spanning the plane orthogonal to ``n``."""
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


def _min_area_rectangle(q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Minimum-area rectangle of 2D points (k, 2): (angle rad, centre (2,), half sizes (2,)), or None.
    Its sides run along ``(cos a, sin a)`` and ``(-sin a, cos a)``."""
    try:
        hull = q[ConvexHull(q).vertices]
    except (QhullError, ValueError):
        return None
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    best = None
    for ang in np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2)):
        c, s = np.cos(ang), np.sin(ang)
        r = hull @ np.array([[c, -s], [s, c]])
        lo, hi = r.min(axis=0), r.max(axis=0)
        area = float(np.prod(hi - lo))
        if best is None or area < best[0]:
            centre = np.array([[c, -s], [s, c]]) @ (0.5 * (lo + hi))
            best = (area, float(ang), centre, 0.5 * (hi - lo))
    return None if best is None else best[1:]


def fit_box(
    points: np.ndarray,
    plane: tuple[np.ndarray, float],
    top_band_m: float,
    min_top_cover: float,
    tolerance_m: float,
    min_inliers: float,
) -> Box | None:
    """The box the selected points ``points`` (k, 3) m show, or None when they do not show one.

    Parameters
    ----------
    points : (k, 3) float64, m, camera frame
    plane : ((3,) float64, float)
        Support plane ``n . x + d = 0``, n up (m).
    top_band_m : float
        Points this close below the top (the 98th percentile of heights) are the top face.
    min_top_cover : float
        The top face's convex hull must cover this share of the footprint rectangle.
    tolerance_m : float
        A point this close to the box's surface, or inside it (a shape sorter's holes), is explained by it ...
    min_inliers : float
        ... and this share of the points must be.
    """
    p = np.asarray(points, np.float64)
    n, d = np.asarray(plane[0], np.float64), float(plane[1])
    if len(p) < 50:
        return None
    h = p @ n + d
    basis = _plane_basis(n)
    q = p @ basis.T
    rect = _min_area_rectangle(q)
    if rect is None:
        return None
    ang, _, hull_half2 = rect
    c, s = np.cos(ang), np.sin(ang)
    r = q @ np.array([[c, -s], [s, c]])  # extents from quantiles: the hull is inflated by the noise
    lo, hi = np.quantile(r, 0.01, axis=0), np.quantile(r, 0.99, axis=0)
    centre2, half2 = np.array([[c, -s], [s, c]]) @ (0.5 * (lo + hi)), 0.5 * (hi - lo)
    h_top = float(np.quantile(h, 0.98))
    top = h > h_top - top_band_m
    if top.sum() < 20 or h_top < 2 * tolerance_m:
        return None
    try:
        top_area = ConvexHull(q[top]).volume
    except (QhullError, ValueError):
        return None
    if top_area < min_top_cover * 4.0 * float(np.prod(hull_half2)):
        return None
    height = float(np.median(h[top]))
    axes = np.stack([c * basis[0] + s * basis[1], -s * basis[0] + c * basis[1], n])
    origin = -d * n  # the plane's point nearest the camera origin
    centre = origin - (origin @ basis.T) @ basis + centre2 @ basis + 0.5 * height * n
    box = Box(centre, axes, np.array([half2[0], half2[1], 0.5 * height]))
    if float(np.mean(box.explains(p, tolerance_m))) < min_inliers:
        return None
    return box
