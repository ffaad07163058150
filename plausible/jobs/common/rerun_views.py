"""Rerun helpers both recordings use (the pose job's and the catalogue's): the 3D view's eye, the 2D
views' bounds, the cloud's pixels, the camera and the label colour."""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from plausible.pipeline.geometry import camera

MAX_CLOUD_POINTS = 60000


LABEL_COLOR = [255, 230, 230]  # the estimate's labels: light text on the viewer's dark label boxes


def eye_on(
    points_world: np.ndarray, camera_world: np.ndarray, turn_rad: float = 0.35, max_elevation_rad: float = 0.75
) -> rrb.EyeControls3D | None:
    """An orbit eye that frames ``points_world`` (k, 3): looking at their bounding box's centre
    from about the camera's side (turned by ``turn_rad`` about the vertical, and no higher than
    ``max_elevation_rad`` above the table), close enough for them to fill most of the view."""
    pts = np.asarray(points_world, np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return None
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    target = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.04)
    d = np.asarray(camera_world, np.float64) - target
    if np.linalg.norm(d) < 1e-6:
        d = np.array([1.0, 0.0, 1.0])
    c, s = np.cos(turn_rad), np.sin(turn_rad)
    horizontal = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = np.array([c, s])
    # from above, but no steeper than max_elevation_rad, so the objects' sides show
    elevation = min(np.arctan2(d[2], np.linalg.norm(d[:2])), max_elevation_rad)
    horizontal /= np.linalg.norm(horizontal)
    d = np.array([*(np.cos(elevation) * horizontal), np.sin(elevation)])
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital, position=target + 2.6 * radius * d, look_target=target, eye_up=[0.0, 0.0, 1.0]
    )


def image_bounds(uv: np.ndarray, intr: camera.Intrinsics, pad: float = 0.35) -> tuple | None:
    """2D-view bounds ``(u0, u1, v0, v1)`` around pixels ``uv`` (k, 2), padded by ``pad`` of their
    extent (at least 40 px) and kept inside the image."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if len(uv) == 0:
        return None
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    m = np.maximum(pad * (hi - lo), 40.0)
    lo = np.maximum(lo - m, -0.5)
    hi = np.minimum(hi + m, [intr.width - 0.5, intr.height - 0.5])
    if np.any(hi <= lo):
        return None
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def cloud_pixels(valid: np.ndarray, bounds: tuple | None, max_points: int = MAX_CLOUD_POINTS) -> np.ndarray:
    """Flat indices of the valid pixels (h, w) the 3D cloud shows: on a regular grid, finer
    inside the objects' window ``bounds`` (``(u0, u1, v0, v1)``) than outside it."""
    h, w = valid.shape
    inside = np.zeros_like(valid)
    if bounds is not None:
        u0, u1, v0, v1 = bounds
        inside[max(int(v0), 0) : int(v1) + 1, max(int(u0), 0) : int(u1) + 1] = True
    v, u = np.mgrid[0:h, 0:w]
    n_in = max(int(np.count_nonzero(valid & inside)), 1)
    s_in = max(1, int(np.ceil(np.sqrt(n_in / (0.6 * max_points)))))
    s_out = max(s_in, int(np.ceil(np.sqrt(max(int(np.count_nonzero(valid & ~inside)), 1) / (0.4 * max_points)))))
    keep = valid & np.where(inside, (u % s_in == 0) & (v % s_in == 0), (u % s_out == 0) & (v % s_out == 0))
    return np.flatnonzero(keep.reshape(-1))


def log_camera(
    rec, camera_path: str, pinhole_path: str, T_world_cam: np.ndarray, intr, plane_distance_m: float
) -> None:
    """Log the camera once (static): its pose at ``camera_path`` and its pinhole (OpenCV axes, the
    image plane drawn ``plane_distance_m`` in front) at ``pinhole_path`` (the same path or a child)."""
    T = np.asarray(T_world_cam)
    rec.log(camera_path, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
    rec.log(
        pinhole_path,
        rr.Pinhole(
            image_from_camera=intr.K,
            resolution=[intr.width, intr.height],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=plane_distance_m,
        ),
        static=True,
    )
