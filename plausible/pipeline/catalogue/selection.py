"""Selecting an object's points from strokes: convex hull and stroke-distance tests, support-plane removal.

Algorithm 1 of Desingh et al.: a cloud point belongs to the object when it lies inside (or on)
the convex hull of the geometric strokes' 3D points, or within ``epsilon`` of a stroke (AABB
tree over the strokes' segments); points on the support plane are then removed and small
disconnected clusters (stray readings, pieces of neighbours) dropped, unless they lie inside
the drawn outline (:func:`closed_outline`, :func:`inside_polygon`): a part of the object
that a depth step cuts off from the rest (a mug's handle, a leg behind a belly) is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from plausible.pipeline.geometry import aabb_tree, checks


class DegenerateHullError(ValueError):
    """The strokes' 3D points span no volume (too few, collinear or coplanar)."""


@dataclass(frozen=True)
class Hull:
    """Convex hull as half-spaces ``normals @ x + offsets <= 0``.

    Attributes
    ----------
    normals : (f, 3) float64
        Outward unit facet normals.
    offsets : (f,) float64, m
    vertices : (v, 3) float64, m
    volume : float, m^3
    lo, hi : (3,) float64, m
        Bounding box of the vertices.
    """

    normals: np.ndarray
    offsets: np.ndarray
    vertices: np.ndarray
    volume: float
    lo: np.ndarray
    hi: np.ndarray


def convex_hull(points: np.ndarray, min_thickness_m: float) -> Hull:
    """Convex hull of 3D points.

    Parameters
    ----------
    points : (k, 3) float64, m
    min_thickness_m : float
        A point set whose RMS spread along its flattest principal axis is below this is
        degenerate (a line or a plane): its hull would select almost nothing.

    Raises
    ------
    DegenerateHullError
    """
    pts = checks.points("points", points)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 4:
        raise DegenerateHullError(f"{len(pts)} stroke points cannot span a volume (need at least 4)")
    spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False) / np.sqrt(len(pts))
    if spread[2] < min_thickness_m:
        raise DegenerateHullError(
            f"the strokes' 3D points are flat: RMS spread {spread[2] * 1000:.2f} mm across their "
            f"flattest axis < {min_thickness_m * 1000:.2f} mm"
        )
    try:
        h = ConvexHull(pts)
    except QhullError as e:
        raise DegenerateHullError(f"qhull failed on the strokes' 3D points: {str(e).splitlines()[0]}") from e
    eq = h.equations
    verts = pts[h.vertices]
    return Hull(eq[:, :3].copy(), eq[:, 3].copy(), verts, float(h.volume), verts.min(axis=0), verts.max(axis=0))


def extend_along_rays(points_cam: np.ndarray, toward_m: float, away_m: float = 0.0) -> np.ndarray:
    """The points and their copies moved along their viewing rays, toward and away from the camera.

    The camera sees only the near side of an object, and that side bulges in front of the hull
    of strokes traced along its silhouette and over it (a sphere's cap lies in front of its
    outline's hull). Whatever the camera sees between itself and the strokes, inside their
    image outline, is the object's visible surface, so the hull is stretched toward the camera
    (``toward_m``). It may also be stretched away from it (``away_m``): an outline traced a
    pen's width inside the silhouette lands on the near, front-facing surface, while the
    object's visible edge curves away behind it (a teddy lying on its side shows its flank
    up to 2 cm deeper than the outline's points). What the backward stretch adds of the table
    or of objects behind is removed later (support plane, disconnected clusters outside the
    outline or too small).

    Parameters
    ----------
    points_cam : (k, 3) float64, m (camera frame: the camera centre is the origin)
    toward_m, away_m : float

    Returns
    -------
    (2k, 3) float64, or (3k, 3) when ``away_m > 0``
    """
    p = checks.points("points_cam", points_cam)
    r = np.linalg.norm(p, axis=1, keepdims=True)
    out = [p, p * (np.maximum(r - toward_m, 0.05 * r) / np.maximum(r, 1e-12))]
    if away_m > 0:
        out.append(p * ((r + away_m) / np.maximum(r, 1e-12)))
    return np.concatenate(out)


def inside_hull(hull: Hull, points: np.ndarray, tolerance_m: float = 0.0, chunk: int = 65536) -> np.ndarray:
    """(k,) bool: points inside the hull or within ``tolerance_m`` outside a facet plane.

    Parameters
    ----------
    hull : Hull
    points : (k, 3) float64, m
    """
    pts = checks.points("points", points)
    out = np.zeros(len(pts), bool)
    with np.errstate(invalid="ignore"):
        box = np.all((pts >= hull.lo - tolerance_m) & (pts <= hull.hi + tolerance_m), axis=1)
    idx = np.flatnonzero(box)
    for s in range(0, len(idx), chunk):
        sel = idx[s : s + chunk]
        signed = pts[sel] @ hull.normals.T + hull.offsets
        out[sel] = np.all(signed <= tolerance_m, axis=1)
    return out


def select_points(
    points: np.ndarray,
    tree: aabb_tree.AABBTree,
    hull: Hull | None,
    epsilon_m: float,
    hull_tolerance_m: float,
) -> np.ndarray:
    """(k,) bool: points inside/on the hull or within ``epsilon_m`` of a stroke segment.

    Parameters
    ----------
    points : (k, 3) float64, m (finite)
    tree : AABBTree over the geometric strokes
    hull : Hull of the geometric strokes' points, or None (none: near the strokes only)
    """
    pts = checks.points("points", points)
    keep = np.zeros(len(pts), bool) if hull is None else inside_hull(hull, pts, hull_tolerance_m)
    rest = np.flatnonzero(~keep)
    if len(rest):
        keep[rest] = aabb_tree.within(tree, pts[rest], epsilon_m)
    return keep


def above_plane(points: np.ndarray, normal: np.ndarray, d: float, clearance_m: float) -> np.ndarray:
    """(k,) bool: points more than ``clearance_m`` above the plane ``n . x + d = 0`` (n up)."""
    return np.asarray(points, np.float64) @ np.asarray(normal, np.float64) + float(d) > clearance_m


def refine_plane(
    points: np.ndarray, normal: np.ndarray, d: float, band_m: float, min_points: int = 200, max_tilt_deg: float = 10.0
) -> tuple[np.ndarray, float]:
    """Least-squares refit of a support plane on the points within ``band_m`` of it.

    Returns the input plane when fewer than ``min_points`` lie in the band or the refit tilts by
    more than ``max_tilt_deg``. The normal keeps its orientation.

    Parameters
    ----------
    points : (k, 3) float64, m
    normal, d : (3,) float64, float (m)

    Returns
    -------
    normal : (3,) float64
    d : float
    """
    pts = checks.points("points", points)
    n = np.asarray(normal, np.float64)
    band = pts[np.abs(pts @ n + d) < band_m]
    if len(band) < min_points:
        return n, float(d)
    c = band.mean(axis=0)
    _, _, vt = np.linalg.svd(band - c, full_matrices=False)
    m = vt[-1] * np.sign(vt[-1] @ n)
    if np.degrees(np.arccos(np.clip(m @ n, -1, 1))) > max_tilt_deg:
        return n, float(d)
    return m, float(-m @ c)


def keep_large_components(
    points: np.ndarray,
    radius_m: float,
    min_fraction: float,
    protected: np.ndarray | None = None,
    min_protected: int = 8,
    max_gap_m: float | None = None,
) -> np.ndarray:
    """(k,) bool: points of the connected clusters (links shorter than ``radius_m``) whose size
    is at least ``min_fraction`` of the largest cluster's, or most of whose points are ``protected``.

    Parameters
    ----------
    points : (k, 3) float64, m
    protected : (k,) bool, optional
        Points known to be the object's (inside its drawn outline): a cluster that is mostly
        protected is kept when it has at least ``min_protected`` points (a few stray readings
        at a depth edge are still dropped). A self-occluded part (a mug's handle seen beside its
        body, a teddy's leg behind its belly) is cut off from the rest by a depth step, while
        a neighbour's piece caught by the strokes' hull lies outside the outline.
    max_gap_m : float, optional
        When given, a cluster farther than this from the largest one is dropped, however large or protected:
        an outline drawn loosely around the object also encloses a neighbour's piece, and the strokes'
        hull stretched along the rays a reading far in front or behind, which are not the object.
    """
    pts = checks.points("points", points)
    k = len(pts)
    if k == 0:
        return np.zeros(0, bool)
    pairs = cKDTree(pts).query_pairs(radius_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(k, k))
    _, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels)
    keep = sizes >= min_fraction * sizes.max()
    if protected is not None:
        share = np.bincount(labels, weights=np.asarray(protected, np.float64), minlength=len(sizes)) / sizes
        keep |= (share >= 0.5) & (sizes >= min_protected)
    if max_gap_m is not None and keep.sum() > 1:
        largest = int(np.argmax(sizes))
        gap = cKDTree(pts[labels == largest]).query(pts)[0]
        nearest = np.full(len(sizes), np.inf)
        np.minimum.at(nearest, labels, gap)
        keep &= nearest <= max_gap_m
    return keep[labels]


def closed_outline(uv: np.ndarray, max_gap: float = 0.15) -> bool:
    """Whether a 2D stroke closes on itself (an outline, not a scribble).

    It does when its end comes back within ``max_gap`` of its length to the first fifth of it
    (by arc length; an outline traced a little more than once around overlaps its start).

    Parameters
    ----------
    uv : (k, 2) float64, px
    """
    p = np.asarray(uv, np.float64).reshape(-1, 2)
    if len(p) < 8:
        return False
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    length = float(arc[-1])
    head = p[arc <= 0.2 * length]
    gap = float(np.linalg.norm(head - p[-1], axis=1).min())
    return length > 0 and gap <= max_gap * length


def drawn_outlines(geometric_uv: list) -> list:
    """The closed outlines among a person's geometric strokes ((k, 2) float64 px each, in drawing order).

    A stroke that closes on itself (:func:`closed_outline`) and encloses
    an area (not a scribble drawn back and forth: 4 pi area / perimeter^2 of 0.2 or more) is one; so are two
    consecutive strokes that do so together, neither alone (an outline drawn with the pen lifted once).

    Returns
    -------
    list of (m, 2) float64, px
    """

    def loop(uv: np.ndarray) -> bool:
        if not closed_outline(uv):
            return False
        x, y = uv[:, 0], uv[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        perimeter = float(np.linalg.norm(np.diff(np.vstack([uv, uv[:1]]), axis=0), axis=1).sum())
        return perimeter > 0 and 4 * np.pi * area / perimeter**2 >= 0.2

    closed = [loop(np.asarray(uv, np.float64)) for uv in geometric_uv]
    out = [uv for uv, c in zip(geometric_uv, closed) if c]
    i = 0
    while i < len(geometric_uv) - 1:
        pair = np.concatenate([geometric_uv[i], geometric_uv[i + 1]])
        if not (closed[i] or closed[i + 1]) and loop(pair):
            out.append(pair)
            i += 1  # each stroke in one pair at most
        i += 1
    return out


def inside_polygon(uv: np.ndarray, polygon: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """(k,) bool: points inside a closed polygon (non-zero winding number, so an outline that
    overlaps its start counts once).

    Parameters
    ----------
    uv : (k, 2) float64, px
    polygon : (m, 2) float64, px; closed implicitly (last vertex to first)
    """
    q = np.asarray(uv, np.float64).reshape(-1, 2)
    a = np.asarray(polygon, np.float64).reshape(-1, 2)
    b = np.roll(a, -1, axis=0)
    out = np.zeros(len(q), bool)
    for s in range(0, len(q), chunk):
        x, y = q[s : s + chunk, :1], q[s : s + chunk, 1:]
        cross = (b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])
        up = (a[:, 1] <= y) & (b[:, 1] > y) & (cross > 0)
        down = (a[:, 1] > y) & (b[:, 1] <= y) & (cross < 0)
        out[s : s + chunk] = (up.sum(axis=1) - down.sum(axis=1)) != 0
    return out
