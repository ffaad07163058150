"""The support plane (RANSAC + least squares) and the world frame it defines.

Real captures show more than the table: a floor beyond it, walls, shelves. The largest plane is
then often the floor, so the support plane is chosen among the planes RANSAC finds one after
another as the one the observed objects stand on (:func:`support_score`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from plausible.pipeline import table_region
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import invert_transform, rotation_between

MAX_RANSAC_POINTS = 20000  # valid pixels sampled for the plane search
MAX_CANDIDATE_PLANES = 6  # planes found one after another (each one's inliers removed; a far, noisy floor may take 3)
MIN_PLANE_SHARE = 0.03  # a candidate holds at least this share of the sampled points
OBJECT_BAND_M = (0.01, 0.30)  # points this high above a plane (m) may be objects standing on it
EDGE_M = 0.05  # points below a plane count against it only this far inside its edges (flying pixels)
BELOW_M = 0.02  # points this far below a plane, over its extent, mean it holds nothing up
MIN_UPRIGHT = 0.17  # a support normal points up in the image: -y_cam component >= cos(80 deg)
MERGE_GAP_M = 0.025  # parallel candidate planes closer than this are one (a box top is 3 cm or more above)
REFINE_BAND_M = 0.04  # a given table is looked for among the points this close to it ...
REFINE_MAX_DEG = 8.0  # ... and accepted this far turned from it at most ...
REFINE_MAX_M = 0.02  # ... and this far from it (the tops of 3 cm boxes lie within the band)
REFINE_MIN_DEG, REFINE_MIN_M = 0.5, 0.003  # smaller corrections are noise: the given frame stays
REFINE_MIN_SHARE = 0.3  # the observed table holds this share of the points near the given one


def fit_plane_lstsq(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through points: ``n . x + d = 0`` with ``|n| = 1``.

    Parameters
    ----------
    points : (k, 3) float64, k >= 3

    Returns
    -------
    normal : (3,) float64
        Direction of least variance (SVD of the centred points).
    d : float
    """
    points = np.asarray(points, dtype=np.float64)
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[-1]
    return n, float(-n @ c)


def ransac_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    threshold_m: float = 0.01,
    iterations: int = 200,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Dominant plane of a point cloud.

    Parameters
    ----------
    points : (k, 3) float64
    rng : numpy.random.Generator
    threshold_m : float
        Inlier distance (m).
    iterations : int
        RANSAC hypotheses.

    Returns
    -------
    normal : (3,) float64, unit
    d : float
        Plane ``normal . x + d = 0``, refitted on the inliers.
    inliers : (k,) bool
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 3:
        raise ValueError(f"need at least 3 points to fit a plane, got {len(points)}")
    best_count, best = -1, None
    for _ in range(iterations):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        count = int(np.count_nonzero(np.abs(points @ n - n @ a) < threshold_m))
        if count > best_count:
            best_count, best = count, (n, -float(n @ a))
    if best is None:
        raise ValueError("all RANSAC samples were degenerate (collinear points)")
    n, d = best
    inliers = np.abs(points @ n + d) < threshold_m
    n, d = fit_plane_lstsq(points[inliers])
    inliers = np.abs(points @ n + d) < threshold_m
    return n, d, inliers


def world_from_plane(normal_cam: np.ndarray, d_cam: float) -> np.ndarray:
    """World frame from a support plane seen by the camera: ``T_cam_world`` (4, 4).

    World z is the plane normal turned toward the camera, the origin is where the optical
    axis meets the plane (the foot of the camera's perpendicular if it misses), and world
    x is the camera's x axis projected onto the plane.

    Parameters
    ----------
    normal_cam : (3,) float64
        Plane normal in the camera frame.
    d_cam : float
        Offset: ``normal_cam . x + d_cam = 0`` for plane points (m).
    """
    n = np.asarray(normal_cam, dtype=np.float64)
    n = n / np.linalg.norm(n)
    d = float(d_cam)
    # The camera centre (origin) must be on the positive side: n . 0 + d > 0.
    if d < 0:
        n, d = -n, -d
    axis = np.array([0.0, 0.0, 1.0])
    denom = n @ axis
    if abs(denom) > 1e-6 and -d / denom > 0:
        origin = axis * (-d / denom)
    else:
        origin = -d * n
    x = np.array([1.0, 0.0, 0.0]) - n * n[0]
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - n * n[1]
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, n, origin
    return T


def candidate_planes(
    points: np.ndarray, rng: np.random.Generator, threshold_m: float = 0.01
) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Planes found one after another, the inliers of each removed before the next search.

    Parameters
    ----------
    points : (k, 3) float64, camera frame, m
    rng : numpy.random.Generator
    threshold_m : float

    Returns
    -------
    list of (normal (3,), d, inliers (k,) bool)
        At most ``MAX_CANDIDATE_PLANES``, largest first, each with at least ``MIN_PLANE_SHARE``
        of the points; normals turned toward the camera (``d > 0``).
    """
    points = np.asarray(points, dtype=np.float64)
    left = np.ones(len(points), bool)
    out = []
    for _ in range(MAX_CANDIDATE_PLANES):
        if left.sum() < max(3, MIN_PLANE_SHARE * len(points)):
            break
        n, d, inl = ransac_plane(points[left], rng, threshold_m)
        if inl.sum() < MIN_PLANE_SHARE * len(points):
            break
        inliers = np.zeros(len(points), bool)
        inliers[np.flatnonzero(left)[inl]] = True
        if d < 0:
            n, d = -n, -d
        out.append((n, d, inliers))
        left &= ~inliers
    return out


def support_score(
    points: np.ndarray, normal: np.ndarray, d: float, inliers: np.ndarray, others: np.ndarray | None = None
) -> float:
    """How much a plane looks like what the objects stand on.

    Over the plane's extent (the convex hull of the connected part of its inliers,
    :func:`plausible.pipeline.table_region.table_region`: a table turned in the image does not take
    in the floor past its edges), the points just above it (``OBJECT_BAND_M``, and above three
    times the plane's own depth noise: a far floor's noise is not objects) count for it and the
    points 2-30 cm below it, 5 cm or more inside its edges, against it (``BELOW_M``; a floor much
    farther below, and the mixed depths of flying pixels at its edges, say nothing); points of
    the other candidate planes (a wall's foot) count for nothing: a table holds objects and hides
    what is under it; a floor beyond a table holds little within 30 cm (the table top is higher),
    and the top of a box has the table below it. A plane whose normal does not point up in the image (a wall facing the
    camera) scores nothing.

    Parameters
    ----------
    points : (k, 3) float64, camera frame, m
    normal : (3,) float64, unit, toward the camera
    d : float
    inliers : (k,) bool
    others : (k,) bool, optional
        The inliers of the other candidate planes: a wall's foot above the floor is no object.

    Returns
    -------
    float
        Points above minus points below, as a share of all points; ``-inf`` for a wall.
    """
    n = np.asarray(normal, np.float64)
    if -n[1] < MIN_UPRIGHT:
        return -np.inf
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    height = points @ n + d
    local = np.stack([points @ a, points @ b, height], axis=1)  # a world frame on the plane
    region = table_region.table_region(local)
    if region is None:
        return -np.inf
    over = region.contains(local, overhang_m=0.0, max_height_m=np.inf)
    inside = region.contains(local, overhang_m=-EDGE_M, max_height_m=np.inf)  # away from its edges
    near = np.abs(height[inliers])
    noise = 1.4826 * float(np.median(near)) if len(near) else 0.0  # the plane's own depth noise
    if others is not None:
        over &= ~others
        inside &= ~others
    above = over & (height > max(OBJECT_BAND_M[0], 3.0 * noise)) & (height < OBJECT_BAND_M[1])
    below = inside & (height < -max(BELOW_M, 3.0 * noise)) & (height > -OBJECT_BAND_M[1])
    return float(above.sum() - below.sum()) / len(points)


def merge_parallel(planes: list, max_deg: float = 3.0, max_gap_m: float = MERGE_GAP_M) -> list:
    """Candidate planes with the planes parallel to and within ``max_gap_m`` of an earlier
    (larger) one merged into it: a far, noisy floor is found as several thin slabs, one plane."""
    out: list = []
    cos_max = np.cos(np.deg2rad(max_deg))
    for n, d, inl in planes:
        for k, (n0, d0, inl0) in enumerate(out):
            if n @ n0 > cos_max and abs(d - d0) < max_gap_m:
                out[k] = (n0, d0, inl0 | inl)
                break
        else:
            out.append((n, d, inl))
    return out


def support_plane(points: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """The plane the observed objects stand on: the best :func:`support_score` among
    :func:`candidate_planes` (the largest plane when none scores above 0).

    Returns
    -------
    normal : (3,) float64, unit, toward the camera
    d : float, m
    """
    planes = merge_parallel(candidate_planes(points, rng))
    if not planes:
        raise ValueError("no plane found in the depth image")
    any_plane = np.any([inl for _, _, inl in planes], axis=0)
    scores = [support_score(points, n, d, inl, any_plane & ~inl) for n, d, inl in planes]
    k = int(np.argmax(scores)) if max(scores) > 0 else 0
    return planes[k][0], planes[k][1]


def estimate_world_frame(depth_m: np.ndarray, intr: camera.Intrinsics, rng: np.random.Generator) -> np.ndarray:
    """``T_world_cam`` (4, 4) of a world frame on the plane the objects stand on (:func:`support_plane`).

    Parameters
    ----------
    depth_m : (h, w) float32, m, 0 = no reading
    intr : camera.Intrinsics
    rng : numpy.random.Generator
        Draws the sampled pixels and RANSAC's hypotheses.
    """
    pts = camera.valid_points(depth_m, intr)
    sample = pts[rng.choice(len(pts), min(len(pts), MAX_RANSAC_POINTS), replace=False)]
    n, d = support_plane(sample, rng)
    return invert_transform(world_from_plane(n, d))


def resolve_world_frame(record, rng: np.random.Generator):
    """``record`` itself when its dataset gave the world frame, else a copy with the frame estimated.

    Parameters
    ----------
    record : ImageRecord or StrokeImage
        Anything with ``depth_m``, ``intrinsics``, ``T_world_cam`` ((4, 4) or None when the
        dataset has no ``cam_R_w2c``) and ``plane_estimated``.
    rng : numpy.random.Generator
        The image's plane stream (:attr:`plausible.pipeline.seeding.Stream.PLANE`).
    """
    if record.T_world_cam is not None:
        return record
    T_world_cam = estimate_world_frame(record.depth_m, record.intrinsics, rng)
    return dataclasses.replace(record, T_world_cam=T_world_cam, plane_estimated=True)


def refine_world_frame(
    depth_m: np.ndarray, intr: camera.Intrinsics, T_world_cam: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, float, float] | None:
    """The given world frame moved onto the table the depth shows, when the two disagree.

    Real extrinsics are a few degrees and centimetres off. The plane is looked for among the
    points within ``REFINE_BAND_M`` of the given table (z = 0); if it holds enough of them, is
    within ``REFINE_MAX_DEG`` and ``REFINE_MAX_M`` of it and differs by more than
    ``REFINE_MIN_DEG`` or ``REFINE_MIN_M``,
    the frame is turned (the smallest rotation of its z axis onto the observed normal) and
    shifted (its origin onto the observed plane).

    Returns
    -------
    (T_world_cam (4, 4), angle_deg, offset_m) or None
        None when the given frame stands (no better plane, or the difference is noise).
    """
    T_cam_world = invert_transform(T_world_cam)
    R, t = T_cam_world[:3, :3], T_cam_world[:3, 3]
    n_given = R[:, 2]
    d_given = -float(n_given @ t)
    pts = camera.valid_points(depth_m, intr)
    near = pts[np.abs(pts @ n_given + d_given) < REFINE_BAND_M]
    if len(near) < 100:
        return None
    near = near[rng.choice(len(near), min(len(near), MAX_RANSAC_POINTS), replace=False)]
    n, d, inliers = ransac_plane(near, rng)
    if n @ n_given < 0:
        n, d = -n, -d
    angle = float(np.degrees(np.arccos(np.clip(n @ n_given, -1.0, 1.0))))
    offset = float(n @ t + d)  # the given origin's height above the observed plane
    if inliers.mean() < REFINE_MIN_SHARE or angle > REFINE_MAX_DEG or abs(offset) > REFINE_MAX_M:
        return None
    if angle < REFINE_MIN_DEG and abs(offset) < REFINE_MIN_M:
        return None
    T = np.eye(4)
    T[:3, :3] = rotation_between(n_given, n) @ R
    T[:3, 3] = t - offset * n
    return invert_transform(T), angle, offset
