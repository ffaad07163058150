"""Flat-faced priors: a box seen from one side is still a box, and a prism standing is its top face extruded.

A box resting on the table (on any face) shows its whole top face to a camera above it, so the
selected points' footprint on the table (their projection) is the box's footprint and their
highest points its top. When the top points cover the footprint's minimum-area rectangle (a
cylinder's disc covers pi/4 of it, a hexagon 3/4, a ball's cap much less) and nearly every
selected point lies on that box's surface, the object is taken for that box: its faces complete
the cloud where no observation reached and close the mesh. A prism standing on its base (a hexagonal or
triangular one, turned any way: seen corner-on, its far corner is hidden) shows its whole top face too: when
that face covers the footprint and the points lie on its extrusion down to the table
(:func:`fit_prism`), the object is that prism. Frames: camera, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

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


class _OnPlane(NamedTuple):
    """Selected points over the support plane: ``p`` (k, 3) m, the plane's ``n`` (3,) and ``d`` (m), heights
    ``h`` (k,) m, the plane's ``basis`` (2, 3), the points on it ``q`` (k, 2) m and ``top`` (k,) bool, the
    points of the top face (within the top band below the 98th percentile of heights)."""

    p: np.ndarray
    n: np.ndarray
    d: float
    h: np.ndarray
    basis: np.ndarray
    q: np.ndarray
    top: np.ndarray


def _on_plane(points: np.ndarray, plane: tuple, top_band_m: float, tolerance_m: float) -> _OnPlane | None:
    """The points (k, 3) m over ``plane`` with their top face, or None: fewer than 50 points, fewer than 20 on
    the top face, or a top lower than twice ``tolerance_m``."""
    p = np.asarray(points, np.float64)
    n, d = np.asarray(plane[0], np.float64), float(plane[1])
    if len(p) < 50:
        return None
    h = p @ n + d
    basis = _plane_basis(n)
    h_top = float(np.quantile(h, 0.98))
    top = h > h_top - top_band_m
    if top.sum() < 20 or h_top < 2 * tolerance_m:
        return None
    return _OnPlane(p, n, d, h, basis, p @ basis.T, top)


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
    on = _on_plane(points, plane, top_band_m, tolerance_m)
    rect = None if on is None else _min_area_rectangle(on.q)
    if rect is None:
        return None
    p, n, d, h, basis, q, top = on
    ang, _, hull_half2 = rect
    c, s = np.cos(ang), np.sin(ang)
    r = q @ np.array([[c, -s], [s, c]])  # extents from quantiles: the hull is inflated by the noise
    lo, hi = np.quantile(r, 0.01, axis=0), np.quantile(r, 0.99, axis=0)
    centre2, half2 = np.array([[c, -s], [s, c]]) @ (0.5 * (lo + hi)), 0.5 * (hi - lo)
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


@dataclass(frozen=True)
class Prism:
    """An upright prism on the support plane: a convex polygon (its top face) extruded down to the table.

    Attributes
    ----------
    polygon : (m, 2) float64, m
        The top face's corners, counter-clockwise in the plane basis ``basis``.
    basis : (2, 3) float64
        Two unit vectors spanning the table's plane (camera frame).
    normal : (3,) float64
        The plane's unit normal, up.
    d : float, m
        The plane's offset (``normal . x + d = 0``).
    height : float, m
    """

    polygon: np.ndarray
    basis: np.ndarray
    normal: np.ndarray
    d: float
    height: float

    def _local(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(points, np.float64)
        return p @ self.basis.T, p @ self.normal + self.d

    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Outward unit normals (m, 2) of the polygon's edges and their offsets (m,): inside when n . q <= c."""
        a, b = self.polygon, np.roll(self.polygon, -1, axis=0)
        e = b - a
        nrm = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)
        return nrm, np.einsum("ij,ij->i", nrm, a)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The prism as a closed mesh: vertices (2m, 3) m (camera frame) and outward faces (4m - 4, 3) int64."""
        m = len(self.polygon)
        base = self.polygon @ self.basis - self.d * self.normal  # on the plane
        verts = np.concatenate([base, base + self.height * self.normal])
        fan = np.array([[0, i, i + 1] for i in range(1, m - 1)], np.int64)
        sides = [[i, (i + 1) % m, m + (i + 1) % m] for i in range(m)] + [[i, m + (i + 1) % m, m + i] for i in range(m)]
        faces = np.concatenate([fan[:, ::-1], fan + m, np.array(sides, np.int64)])
        # counter-clockwise in (basis[0], basis[1]); outward when that frame and the normal are right-handed
        if np.cross(self.basis[0], self.basis[1]) @ self.normal < 0:
            faces = faces[:, ::-1]
        return verts, faces

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(k,) m: distance of each point (k, 3) to the prism's surface."""
        q, h = self._local(points)
        nrm, c = self._edges()
        side = q @ nrm.T - c  # (k, m) signed distance to each edge's line, > 0 outside
        inside2 = np.all(side <= 0, axis=1)
        out2 = np.where(inside2, 0.0, _polygon_distance(q, self.polygon))
        dz = np.maximum(np.maximum(h - self.height, -h), 0.0)
        outside = np.hypot(out2, dz)
        inner = np.minimum(-side.max(axis=1), np.minimum(self.height - h, h))
        return np.where(inside2 & (dz == 0), inner, outside)

    def explains(self, points: np.ndarray, tolerance_m: float) -> np.ndarray:
        """(k,) bool: points (k, 3) within ``tolerance_m`` of the surface (a point inside is not: a cup's
        inside is no prism's)."""
        return self.surface_distance(points) < tolerance_m


def _polygon_distance(q: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(k,) m: distance of 2D points (k, 2) to a closed polygon's edges (m, 2)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    e = b - a
    t = np.clip(np.einsum("kmj,mj->km", q[:, None, :] - a[None], e) / np.einsum("mj,mj->m", e, e), 0.0, 1.0)
    closest = a[None] + t[..., None] * e[None]
    return np.linalg.norm(q[:, None, :] - closest, axis=2).min(axis=1)


def fit_prism(
    points: np.ndarray,
    plane: tuple[np.ndarray, float],
    top_band_m: float,
    min_top_cover: float,
    tolerance_m: float,
    min_inliers: float,
    max_open_share: float = 0.05,
) -> Prism | None:
    """The upright prism the selected points ``points`` (k, 3) m show, or None when they do not show one.

    Its top face is the convex hull, on the table's plane, of the points within ``top_band_m`` below the top
    (the 98th percentile of heights), at their median height; it is taken when that face covers at least
    ``min_top_cover`` of the convex hull of all the points' footprint (its walls come straight down: a
    triangular or hexagonal prism standing, whichever way it is turned) and ``min_inliers`` of the points
    lie within ``tolerance_m`` of its surface, with at most ``max_open_share`` of them below the top face
    and more than ``tolerance_m`` inside its edges (seen through it: a cup's inside, a bowl's).

    Parameters
    ----------
    points : (k, 3) float64, m, camera frame
    plane : ((3,) float64, float)
        Support plane ``n . x + d = 0``, n up (m).
    top_band_m, min_top_cover, tolerance_m, min_inliers : as :func:`fit_box`
    max_open_share : float
    """
    on = _on_plane(points, plane, top_band_m, tolerance_m)
    if on is None:
        return None
    p, n, d, h, basis, q, top = on
    try:
        foot, face = ConvexHull(q), ConvexHull(q[top])
    except (QhullError, ValueError):
        return None
    if face.volume < min_top_cover * foot.volume:
        return None
    polygon = q[top][face.vertices]  # counter-clockwise (scipy's 2D hulls are)
    # the hull of noisy points is inflated by the noise: its corners are moved in by twice the top's scatter
    height = float(np.median(h[top]))
    noise = 1.4826 * float(np.median(np.abs(h[top] - height)))
    centre = polygon.mean(axis=0)
    out = np.linalg.norm(polygon - centre, axis=1, keepdims=True)
    polygon = centre + (polygon - centre) * np.maximum(1.0 - 2.0 * noise / np.maximum(out, 1e-9), 0.5)
    prism = Prism(polygon, basis, n, d, height)
    nrm, c = prism._edges()
    under_top = (-(q @ nrm.T - c).max(axis=1) > tolerance_m) & ~top  # seen through the top face: an opening
    if float(np.mean(under_top)) > max_open_share or float(np.mean(prism.explains(p, tolerance_m))) < min_inliers:
        return None
    return prism
