"""TSDF fusion of posed depth images (real open3d): the fused surface of a ball seen from three sides
lies on the ball, in the annotated camera's frame, and covers what the first view cannot see."""

import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.synth.views import look_at
from plausible.workers.fusion import above_table, fuse_views

CENTRE = np.array([0.0, 0.0, 0.06])  # a 6 cm ball resting on the table (world z = 0)
RADIUS = 0.06
INTR = camera.Intrinsics(300.0, 300.0, 79.5, 59.5, 160, 120)


def _ball_depth(T_world_cam: np.ndarray) -> np.ndarray:
    """(h, w) m: exact depth of the ball and the table seen by a camera at ``T_world_cam``."""
    u, v = np.meshgrid(np.arange(INTR.width), np.arange(INTR.height))
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u, float)], axis=-1)
    R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d_world = rays @ R.T  # per unit of camera z
    oc = eye - CENTRE
    a, b, c = (d_world**2).sum(-1), 2 * d_world @ oc, oc @ oc - RADIUS**2
    disc = b * b - 4 * a * c
    t_ball = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    t_table = np.where(d_world[..., 2] < 0, -eye[2] / np.minimum(d_world[..., 2], -1e-9), np.inf)
    t = np.minimum(t_ball, t_table)
    return np.where(np.isfinite(t) & (t < 3.0), t, 0.0).astype(np.float32)


def _views(n: int):
    out = []
    for k in range(n):
        az = 2 * np.pi * k / n
        eye = CENTRE + 0.5 * np.array([np.cos(az) * np.cos(0.6), np.sin(az) * np.cos(0.6), np.sin(0.6)])
        out.append(look_at(eye, CENTRE))
    return out


def test_the_fused_ball_lies_on_the_ball_and_covers_its_far_side():
    T_wc = _views(3)
    depths = [_ball_depth(T) for T in T_wc]
    surface = fuse_views(depths, [INTR] * 3, [np.linalg.inv(T) for T in T_wc], T_wc[0], voxel_m=0.003)
    assert surface.views == 3
    T_first_world = np.linalg.inv(T_wc[0])
    centre_cam = T_first_world[:3, :3] @ CENTRE + T_first_world[:3, 3]
    r = np.linalg.norm(surface.points_cam - centre_cam, axis=1)
    assert len(r) > 500 and np.quantile(np.abs(r - RADIUS), 0.95) < 0.004  # on the ball; the table is not fused
    far = (surface.points_cam - centre_cam) @ (centre_cam / np.linalg.norm(centre_cam)) > 0.5 * RADIUS
    assert far.sum() > 0.15 * len(r)  # the side the first camera cannot see


def test_readings_on_the_table_are_left_out():
    T = _views(1)[0]
    depth = _ball_depth(T)
    kept = above_table(depth, INTR, np.linalg.inv(T), 0.003)
    assert 0 < np.count_nonzero(kept) < 0.5 * np.count_nonzero(depth)
    assert kept.flags["C_CONTIGUOUS"] and kept.dtype == np.float32
