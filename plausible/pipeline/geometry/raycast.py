"""Exact depth images of boxes on a table by ray casting: one ray through each pixel centre.

The particle likelihood needs the depth of a scene of boxes many thousand times per image. A
box is six planes, so its depth is the slab intersection of each pixel's ray with it, and the
table is a plane; nothing is rasterised and nothing is approximated. Depth is the camera-frame
``z`` of the first hit (planar depth, as a depth sensor and an OpenGL z-buffer report it), at
the pixel centres of FORMATS.md (``u = fx X / Z + cx``, the top-left pixel's centre is (0, 0)).
Only the rays inside each box's projected bounding rectangle are cast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import checks
from plausible.pipeline.geometry.camera import Intrinsics

# (8, 3) signs of a box's corners, x slowest, z fastest: corner k is CORNER_SIGNS[k] * half extents
CORNER_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
TABLE_HALF_SIZE_M = 2.0  # the table that is rendered: a 4 m square, its top face at world z = 0


@dataclass(frozen=True)
class RayGrid:
    """The rays of an image: direction of each pixel centre with ``z = 1``, camera frame.

    Attributes
    ----------
    intrinsics : Intrinsics
    x, y : (w,) and (h,) float64
        ``(u - cx) / fx`` of each column and ``(v - cy) / fy`` of each row: the ray of pixel
        ``(u, v)`` is ``(x[u], y[v], 1)``, so a hit at ray parameter ``t`` has depth ``t``.
    """

    intrinsics: Intrinsics
    x: np.ndarray
    y: np.ndarray

    @classmethod
    def of(cls, intr: Intrinsics) -> RayGrid:
        """The rays through every pixel centre of an image with intrinsics ``intr``."""
        x = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
        y = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
        return cls(intr, x, y)

    @property
    def directions(self) -> np.ndarray:
        """(h, w, 3) float64 ray directions, ``z = 1``."""
        d = np.empty((len(self.y), len(self.x), 3))
        d[..., 0], d[..., 1], d[..., 2] = self.x[None, :], self.y[:, None], 1.0
        return d


def table_depth(rays: RayGrid, T_cam_world: np.ndarray, half_size_m: float) -> np.ndarray:
    """Depth (h, w) float64 m of the table top (the world plane z = 0, a square of side
    ``2 * half_size_m`` centred on the world origin); 0 where a ray misses it.

    Parameters
    ----------
    rays : RayGrid
    T_cam_world : (4, 4) float64
        World-to-camera transform.
    half_size_m : float
    """
    T_world_cam = np.linalg.inv(checks.pose("T_cam_world", T_cam_world))
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d_world = rays.directions @ R.T  # (h, w, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[2] / d_world[..., 2]
    hit = c[None, None, :2] + t[..., None] * d_world[..., :2]
    ok = (t > 0) & np.all(np.abs(hit) <= half_size_m, axis=-1)
    return np.where(ok, t, 0.0)


def pixel_window(corners_cam: np.ndarray, intr: Intrinsics) -> tuple[int, int, int, int] | None:
    """Pixel window (u0, v0, u1, v1), exclusive ends, that a box's corners (8, 3) project into;
    the whole image when a corner is behind the camera, None when the box cannot be seen."""
    z = corners_cam[:, 2]
    if np.all(z <= 0):
        return None
    if np.any(z <= 1e-6):
        return 0, 0, intr.width, intr.height
    u = intr.fx * corners_cam[:, 0] / z + intr.cx
    v = intr.fy * corners_cam[:, 1] / z + intr.cy
    u0, u1 = max(int(np.floor(u.min())), 0), min(int(np.ceil(u.max())) + 1, intr.width)
    v0, v1 = max(int(np.floor(v.min())), 0), min(int(np.ceil(v.max())) + 1, intr.height)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, v0, u1, v1


def box_slabs(
    rays: RayGrid, T_cam_obj: np.ndarray, half_extents: np.ndarray
) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray] | None:
    """Where the rays of a box's pixel window enter and leave it (slab intersection).

    Parameters
    ----------
    rays : RayGrid
    T_cam_obj : (4, 4) float64
        Box-to-camera transform; the box is centred on its frame's origin.
    half_extents : (3,) float64, m

    Returns
    -------
    ((u0, v0, u1, v1), t_near, t_far) or None
        The pixel window (:func:`pixel_window`, exclusive ends) and (v1 - v0, u1 - u0) float64
        ray parameters (= depths, m) of entry and exit: a ray hits the box where
        ``t_far >= t_near``; None when the box cannot be seen.
    """
    T_cam_obj = checks.pose("T_cam_obj", T_cam_obj)
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    h = checks.vector("half_extents", half_extents)
    win = pixel_window((CORNER_SIGNS * h) @ R.T + t, rays.intrinsics)
    if win is None:
        return None
    u0, v0, u1, v1 = win
    # Ray directions in the box frame, one contiguous row per axis: R^T (x, y, 1).
    x, y = rays.x[u0:u1][None, :], rays.y[v0:v1][:, None]
    o = -(R.T @ t)  # camera centre in the box frame
    t_near = t_far = None
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            inv = 1.0 / (R[0, k] * x + R[1, k] * y + R[2, k])
            a, b = (-h[k] - o[k]) * inv, (h[k] - o[k]) * inv
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            t_near = lo if t_near is None else np.maximum(t_near, lo)
            t_far = hi if t_far is None else np.minimum(t_far, hi)
    return win, t_near, t_far


def add_box(depth_m: np.ndarray, rays: RayGrid, T_cam_obj: np.ndarray, half_extents: np.ndarray) -> None:
    """Draw one box into ``depth_m`` (h, w) float, in place: each pixel keeps the nearer of its
    depth and the box's (0 = nothing yet).

    Parameters
    ----------
    depth_m : (h, w) float32 or float64, m
    rays : RayGrid
    T_cam_obj : (4, 4) float64
        Box-to-camera transform; the box is centred on its frame's origin.
    half_extents : (3,) float64, m
    """
    slabs = box_slabs(rays, T_cam_obj, half_extents)
    if slabs is None:
        return
    (u0, v0, u1, v1), t_near, t_far = slabs
    hit = (t_far >= t_near) & (t_near > 0)
    window = depth_m[v0:v1, u0:u1]
    nearer = hit & ((window <= 0) | (window > t_near))
    window[nearer] = t_near[nearer]


def add_cylinder(
    depth_m: np.ndarray, rays: RayGrid, T_cam_obj: np.ndarray, radius_m: float, half_height_m: float, axis: int
) -> None:
    """Draw one solid cylinder into ``depth_m`` (h, w) float, in place (the nearer depth wins).

    Parameters
    ----------
    depth_m : (h, w) float32 or float64, m
    rays : RayGrid
    T_cam_obj : (4, 4) float64
        Cylinder-to-camera transform; the cylinder is centred on its frame's origin ...
    radius_m, half_height_m : float
    axis : int
        ... with its axis along this axis of its frame (0, 1 or 2).
    """
    T_cam_obj = checks.pose("T_cam_obj", T_cam_obj)
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    h = np.full(3, float(radius_m))
    h[axis] = half_height_m
    win = pixel_window((CORNER_SIGNS * h) @ R.T + t, rays.intrinsics)
    if win is None:
        return
    u0, v0, u1, v1 = win
    x, y = rays.x[u0:u1][None, :], rays.y[v0:v1][:, None]
    o = -(R.T @ t)
    d = [R[0, k] * x + R[1, k] * y + R[2, k] for k in range(3)]  # ray directions, object frame
    p, q = [k for k in range(3) if k != axis]
    a = d[p] * d[p] + d[q] * d[q]
    b = o[p] * d[p] + o[q] * d[q]
    c = o[p] ** 2 + o[q] ** 2 - radius_m**2
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
        side_ok = (disc >= 0) & (a > 0) & (np.abs(o[axis] + t_side * d[axis]) <= half_height_m) & (t_side > 0)
        best = np.where(side_ok, t_side, np.inf)
        for cap in (-half_height_m, half_height_m):
            t_cap = (cap - o[axis]) / d[axis]
            rp, rq = o[p] + t_cap * d[p], o[q] + t_cap * d[q]
            cap_ok = (t_cap > 0) & (rp * rp + rq * rq <= radius_m**2)
            best = np.where(cap_ok & (t_cap < best), t_cap, best)
    hit = np.isfinite(best)
    window = depth_m[v0:v1, u0:u1]
    nearer = hit & ((window <= 0) | (window > best))
    window[nearer] = best[nearer]


def shapes_depth(background_m: np.ndarray, rays: RayGrid, T_cam_obj: np.ndarray, shapes: list) -> np.ndarray:
    """Depth (h, w) float32 m of boxes and cylinders in front of a background.

    Parameters
    ----------
    background_m : (h, w) float, m, 0 = nothing
    rays : RayGrid
    T_cam_obj : (m, 4, 4) float64
    shapes : list of m tuples
        ``("box", half_extents (3,))`` or ``("cylinder", radius, half_height, axis)``, m.
    """
    T_cam_obj = _one_pose_each(T_cam_obj, len(shapes), "shapes")
    depth = np.array(background_m, dtype=np.float32, copy=True)
    for T, shape in zip(T_cam_obj, shapes):
        if shape[0] == "box":
            add_box(depth, rays, T, shape[1])
        else:
            add_cylinder(depth, rays, T, *shape[1:])
    return depth


def boxes_depth(background_m: np.ndarray, rays: RayGrid, T_cam_obj: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Depth (h, w) float32 m of boxes in front of a background (e.g. :func:`table_depth`).

    Parameters
    ----------
    background_m : (h, w) float, m, 0 = nothing
    rays : RayGrid
    T_cam_obj : (m, 4, 4) float64
        Box-to-camera transforms.
    half_extents : (m, 3) float64, m
    """
    half_extents = checks.array("half_extents", half_extents, (None, 3), "half extents")
    T_cam_obj = _one_pose_each(T_cam_obj, len(half_extents), "half_extents")
    depth = np.array(background_m, dtype=np.float32, copy=True)
    for T, h in zip(T_cam_obj, half_extents):
        add_box(depth, rays, T, h)
    return depth


def _one_pose_each(T_cam_obj: np.ndarray, m: int, of: str) -> np.ndarray:
    """``T_cam_obj`` checked to be (m, 4, 4): one pose per entry of ``of``."""
    T_cam_obj = checks.poses("T_cam_obj", T_cam_obj)
    if len(T_cam_obj) != m:
        raise ValueError(f"T_cam_obj: {len(T_cam_obj)} poses for {m} {of}")
    return T_cam_obj
