"""Completing the face an object rests on: points filling its contact footprint on the support plane.

The camera never sees the underside of an object on a table, yet where the object's walls come
down to the table (points within ``contact_height`` of the plane whose surface is near vertical,
after symmetry completion) it rests on it: the convex hull of those points' projections is
filled with a grid of points on the plane. An object that touches the table at a point or along
a line (a sphere, a lying cylinder) has no such walls and gets none; when the cloud stops short
of the plane altogether (the camera, looking down, saw nothing of a ball below its widest
section) the object still rests on it: :func:`resting_point` puts the contact below the cloud.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from plausible.pipeline.catalogue.free_space import on_observed_surface
from plausible.pipeline.geometry import camera, checks


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,), (3,) completing ``normal`` to a right-handed orthonormal basis."""
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def contact_footprint(
    points: np.ndarray,
    normal: np.ndarray,
    d: float,
    contact_height_m: float,
    spacing_m: float,
    min_points: int = 20,
    normals: np.ndarray | None = None,
    wall_max_cos: float = 1.0,
) -> np.ndarray:
    """Grid points on the support plane inside the object's contact footprint.

    Parameters
    ----------
    points : (k, 3) float64, m
        The object's points (camera frame).
    normal, d : (3,) float64, float (m)
        Support plane ``n . x + d = 0``, ``n`` pointing toward the object.
    contact_height_m : float
        Points lower than this above the plane define the footprint.
    spacing_m : float
        Grid step.
    min_points : int
        Fewer contact points than this: no footprint.
    normals : (k, 3) float64, optional
        Unit normals of the points (sign irrelevant).
    wall_max_cos : float
        With normals, only low points on walls (``|normal . n| < wall_max_cos``) count: the
        sides of a box or a mug come down to the table and outline its footprint, while the low
        points of a curved bottom (a sphere, a lying cylinder) face down and touch it at a point
        or along a line only.

    Returns
    -------
    (q, 3) float64, m
        On the plane; empty when there is no footprint.
    """
    pts = checks.points("points", points)
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    h = pts @ n + d
    use = h < contact_height_m
    if normals is not None:
        use &= np.abs(checks.points("normals", normals) @ n) < wall_max_cos
    low = pts[use]
    if len(low) < min_points:
        return np.zeros((0, 3))
    proj = low - (low @ n + d)[:, None] * n
    e1, e2 = plane_basis(n)
    origin = -d * n
    xy = np.stack([(proj - origin) @ e1, (proj - origin) @ e2], axis=1)
    try:
        hull = ConvexHull(xy)
    except QhullError:
        return np.zeros((0, 3))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    gx = np.arange(lo[0], hi[0] + spacing_m, spacing_m)
    gy = np.arange(lo[1], hi[1] + spacing_m, spacing_m)
    g = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    inside = np.all(g @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-9, axis=1)
    g = g[inside]
    return origin + g[:, :1] * e1 + g[:, 1:] * e2


def resting_point(points: np.ndarray, normal: np.ndarray, d: float, clearance_m: float) -> np.ndarray:
    """The point where an object that the cloud leaves hanging above the support plane touches it.

    An object on a table rests on it, yet the camera, looking down, may see nothing of it
    below its widest section (a ball's lower half). When the cloud's lowest point is more than
    ``clearance_m`` above the plane, the object is taken to touch the plane below the cloud's
    centroid (where a ball and most convex objects touch it).

    Parameters
    ----------
    points : (k, 3) float64, m
    normal, d : (3,) float64, float (m)
        Support plane ``normal . x + d = 0``, ``normal`` toward the object.

    Returns
    -------
    (1, 3) float64, or (0, 3) when the cloud comes down to the plane
    """
    p = checks.points("points", points)
    n = np.asarray(normal, np.float64)
    if len(p) == 0:
        return np.zeros((0, 3))
    h = p @ n + d
    if h.min() <= clearance_m:
        return np.zeros((0, 3))
    c = p.mean(axis=0)
    return (c - (c @ n + d) * n)[None]


def drop_seen_table(
    footprint: np.ndarray,
    cloud: np.ndarray,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    tolerance_m: float,
    wall_gap_m: float,
) -> np.ndarray:
    """The footprint points the object hides: those where the camera sees the table itself are dropped.

    Under an object the camera sees the object, not the table; a footprint point whose pixel
    shows the table at that very point (within ``tolerance_m`` of the measured depth) is table
    the object does not cover, unless it lies within ``wall_gap_m`` of the cloud (the foot of a
    wall, seen from the side).

    Parameters
    ----------
    footprint : (q, 3) float64, m
        Footprint points on the support plane (camera frame).
    cloud : (k, 3) float64, m
        The object's points.
    depth_m : (h, w) float, m, 0 = no reading
    intr : Intrinsics
    tolerance_m, wall_gap_m : float

    Returns
    -------
    (r, 3) float64, m, r <= q
    """
    fp = checks.points("footprint", footprint)
    if len(fp) == 0 or len(cloud) == 0:
        return fp
    seen = on_observed_surface(fp, depth_m, intr, tolerance_m)
    if seen.any():
        seen[seen] = cKDTree(checks.points("cloud", cloud)).query(fp[seen])[0] > wall_gap_m
    return fp[~seen]
