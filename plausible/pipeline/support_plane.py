"""Dominant-plane estimation (RANSAC + least squares) and the world frame it defines."""

from __future__ import annotations

import dataclasses

import numpy as np

from plausible.pipeline import camera
from plausible.pipeline.poses import invert_transform

MAX_RANSAC_POINTS = 20000  # valid pixels sampled for the plane search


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


def estimate_world_frame(depth_m: np.ndarray, intr: camera.Intrinsics, rng: np.random.Generator) -> np.ndarray:
    """``T_world_cam`` (4, 4) of a world frame on the depth image's dominant plane (RANSAC).

    Parameters
    ----------
    depth_m : (h, w) float32, m, 0 = no reading
    intr : camera.Intrinsics
    rng : numpy.random.Generator
        Draws the sampled pixels and RANSAC's hypotheses.
    """
    pts = camera.valid_points(depth_m, intr)
    sample = pts[rng.choice(len(pts), min(len(pts), MAX_RANSAC_POINTS), replace=False)]
    n, d, _ = ransac_plane(sample, rng)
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
