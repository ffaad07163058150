"""Initial particles: objects resting face-down at observed points above the support plane."""

from __future__ import annotations

import numpy as np

from pipeline.poses import matrix_to_quat

# The six rotations that put each body axis (+-x, +-y, +-z) up: a box resting on a face.
_FACE_UP = np.array([
    np.eye(3),
    [[1, 0, 0], [0, -1, 0], [0, 0, -1]],
    [[0, 0, 1], [0, 1, 0], [-1, 0, 0]],
    [[0, 0, -1], [0, 1, 0], [1, 0, 0]],
    [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
    [[1, 0, 0], [0, 0, 1], [0, -1, 0]],
], dtype=np.float64)


def face_down_rotations() -> np.ndarray:
    """(6, 3, 3) rotations resting a body on each of its six axis-aligned faces."""
    return _FACE_UP.copy()


def _yaw_matrix(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def world_aabb_half_extents(half_extents: np.ndarray, R_world_obj: np.ndarray) -> np.ndarray:
    """Half extents (..., 3) of the world-axis-aligned box around rotated boxes.

    Parameters
    ----------
    half_extents : (..., 3) float64
    R_world_obj : (..., 3, 3) float64
    """
    return np.einsum("...ij,...j->...i", np.abs(R_world_obj), half_extents)


def sample_initial_particles(
    observed_points_world: np.ndarray,
    half_extents: np.ndarray,
    n: int,
    rng: np.random.Generator,
    xy_jitter_m: float = 0.01,
    clearance_m: float = 0.002,
) -> np.ndarray:
    """Scene hypotheses spread over the observed region above the support plane.

    Each object is centred at a random observed point (plus horizontal jitter), never below
    the table, rests on one of its faces with a uniform yaw; an object whose
    box would overlap one already placed in the particle is lifted above it, so the physical
    projection starts from a state without inter-penetration.

    Parameters
    ----------
    observed_points_world : (k, 3) float64
        Observed points above the support plane (world frame, m), k >= 1.
    half_extents : (m, 3) float64
        Half sizes of each object's bounding box (m).
    n : int
        Number of particles.
    rng : numpy.random.Generator

    Returns
    -------
    (n, m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    """
    pts = np.asarray(observed_points_world, dtype=np.float64)
    if len(pts) == 0:
        raise ValueError("no observed points above the support plane to place objects at")
    half = np.asarray(half_extents, dtype=np.float64)
    m = len(half)
    faces = _FACE_UP[rng.integers(0, 6, size=(n, m))]
    R = _yaw_matrix(rng.uniform(0, 2 * np.pi, size=(n, m))) @ faces
    aabb = world_aabb_half_extents(np.broadcast_to(half, (n, m, 3)), R)
    anchors = pts[rng.integers(0, len(pts), size=(n, m))]
    centre = anchors.copy()
    centre[..., :2] += rng.normal(0.0, xy_jitter_m, (n, m, 2))
    # centred at the observed point's height, but never below the table
    centre[..., 2] = np.maximum(anchors[..., 2], aabb[..., 2]) + clearance_m
    for j in range(1, m):
        for i in range(j):
            overlap = np.all(np.abs(centre[:, j, :2] - centre[:, i, :2]) < aabb[:, j, :2] + aabb[:, i, :2], axis=1)
            low = centre[:, j, 2] - aabb[:, j, 2] < centre[:, i, 2] + aabb[:, i, 2]
            lift = overlap & low
            centre[lift, j, 2] = centre[lift, i, 2] + aabb[lift, i, 2] + aabb[lift, j, 2] + clearance_m
    out = np.empty((n, m, 7))
    out[..., :3] = centre
    out[..., 3:] = matrix_to_quat(R)
    return out


def points_above_plane(points_world: np.ndarray, min_height_m: float) -> np.ndarray:
    """The points (k, 3) higher than ``min_height_m`` above the world plane z = 0."""
    pts = np.asarray(points_world, dtype=np.float64)
    return pts[pts[:, 2] > min_height_m]

