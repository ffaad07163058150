"""Symmetry planes from strokes (curved, straight, degenerate) and completion by reflection."""

import numpy as np
import pytest

from plausible.pipeline.catalogue import reflection
from plausible.pipeline.catalogue.config import ReflectionConfig
from plausible.pipeline.catalogue.free_space import in_free_space
from plausible.pipeline.geometry import camera

CFG = ReflectionConfig()


def _angle(a, b):
    return np.degrees(np.arccos(min(1.0, abs(float(a @ b)))))


def test_a_curved_stroke_gets_the_svd_plane():
    rng = np.random.default_rng(0)
    t = np.linspace(-1.2, 1.2, 80)
    # An arc of a 5 cm circle in the plane x = 0.02 (a sphere's great circle, say).
    pts = np.stack([np.full_like(t, 0.02), 0.05 * np.sin(t), 0.5 + 0.05 * np.cos(t)], axis=1)
    pts += rng.normal(0, 0.0005, pts.shape)
    pl = reflection.fit_symmetry_plane(pts, CFG)
    assert not pl.straight
    assert _angle(pl.normal, np.array([1.0, 0, 0])) < 2.0
    assert abs(pl.normal @ np.array([0.02, 0, 0.5]) + pl.d) < 0.001


def test_a_straight_stroke_takes_the_plane_that_contains_the_surface_normals():
    # A straight stroke across a box top (normal up = -y in this camera frame): the mirror
    # plane is vertical; the stroke alone would fit any plane through the line.
    rng = np.random.default_rng(1)
    t = np.linspace(-0.04, 0.04, 40)
    pts = np.stack([t, np.full_like(t, 0.1), np.full_like(t, 0.6)], axis=1) + rng.normal(0, 0.0005, (40, 3))
    normals = np.tile([0.0, -1.0, 0.0], (40, 1)) + rng.normal(0, 0.05, (40, 3))
    pl = reflection.fit_symmetry_plane(pts, CFG, surface_normals=normals)
    assert pl.straight
    assert _angle(pl.normal, np.array([0.0, 0, 1.0])) < 3.0  # plane spanned by the line (x) and up (y)
    # The same stroke across a front face (normal toward the camera, -z) gives the horizontal plane.
    pl2 = reflection.fit_symmetry_plane(pts, CFG, surface_normals=np.tile([0.0, 0.0, -1.0], (40, 1)))
    assert _angle(pl2.normal, np.array([0.0, 1.0, 0])) < 3.0


def test_a_straight_stroke_without_normals_takes_the_vertical_plane():
    t = np.linspace(-0.04, 0.04, 40)
    pts = np.stack([t, np.full_like(t, 0.1), np.full_like(t, 0.6)], axis=1)
    pl = reflection.fit_symmetry_plane(pts, CFG, up=np.array([0.0, -1.0, 0.0]))
    assert pl.straight and _angle(pl.normal, np.array([0.0, 0, 1.0])) < 1.0


def test_a_short_stroke_is_degenerate():
    pts = np.array([[0, 0, 0.5], [0.002, 0, 0.5], [0.004, 0.001, 0.5]])
    with pytest.raises(reflection.DegenerateStrokeError):
        reflection.fit_symmetry_plane(pts, CFG)
    with pytest.raises(reflection.DegenerateStrokeError):
        reflection.fit_symmetry_plane(pts[:2], CFG)


def test_reflecting_twice_is_the_identity():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(50, 3))
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    r = reflection.reflect(p, n, 0.3)
    assert np.allclose(reflection.reflect(r, n, 0.3), p)
    assert np.allclose(r @ n + 0.3, -(p @ n + 0.3))


def test_free_space_and_plane_rejection():
    intr = camera.Intrinsics(200.0, 200.0, 49.5, 49.5, 100, 100)
    depth = np.full((100, 100), 1.0)  # a wall at 1 m
    pts = np.array([[0.0, 0.0, 0.9], [0.0, 0.0, 1.005], [0.0, 0.0, 1.2], [5.0, 0.0, 1.0]])
    assert in_free_space(pts, depth, intr, 0.008).tolist() == [True, False, False, False]
    # A patch on the wall reflected through a plane behind it stays hidden; through a plane in
    # front of it, it lands in free space and the plane is rejected.
    patch = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 10), np.linspace(-0.05, 0.05, 10)), -1).reshape(-1, 2)
    patch = np.c_[patch, np.full(len(patch), 1.0)]
    behind = reflection.SymmetryPlane(np.array([0, 0, 1.0]), -1.05, False, 0.5, 0.001, 10)
    front = reflection.SymmetryPlane(np.array([0, 0, 1.0]), -0.95, False, 0.5, 0.001, 10)
    pts, src, stats = reflection.complete_by_symmetry(patch, [behind, front], depth, intr, CFG)
    assert stats[0].accepted and stats[0].added == len(patch)
    assert not stats[1].accepted and stats[1].free_space_fraction > 0.9
    assert np.allclose(np.sort(pts[src == 1][:, 2]), 1.1)


def _ball_scene(r=0.04, centre=(0.0, 0.0, 0.5), background=0.7):
    """Depth (ray-cast) of a ball before a wall, and the ball's observed points."""
    intr = camera.Intrinsics(600.0, 600.0, 99.5, 99.5, 200, 200)
    c = np.asarray(centre, np.float64)
    vv, uu = np.mgrid[0:200, 0:200]
    rays = np.stack([(uu - intr.cx) / intr.fx, (vv - intr.cy) / intr.fy, np.ones_like(uu, float)], axis=-1)
    a = (rays**2).sum(-1)
    b = -2 * rays @ c
    disc = b**2 - 4 * a * (c @ c - r**2)
    t = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
    depth = np.where(np.isfinite(t), t, background)  # z = t, as the rays have unit z
    seg = (rays * depth[..., None])[np.isfinite(t)]
    return depth, seg, intr, c


def test_the_true_plane_costs_least():
    from scipy.spatial import cKDTree

    depth, seg, intr, c = _ball_scene()
    tree = cKDTree(seg)
    cost = [
        reflection.symmetry_cost(seg, np.array([1.0, 0, 0]), -(c[0] + dx), tree, depth, intr, 0.008, 0.008, 0.25)
        for dx in (0.0, 0.004, 0.008, -0.008)
    ]
    assert cost[0] < 0.02 and cost[0] < min(cost[1:])
    assert cost[1] < cost[2]


def test_refinement_brings_a_shifted_and_tilted_plane_back():
    depth, seg, intr, c = _ball_scene()
    cfg = ReflectionConfig()
    # The stroke: the great circle in the plane x = 0, across the visible half, with noise.
    rng = np.random.default_rng(3)
    t = np.linspace(-1.3, 1.3, 60)
    stroke = c + 0.04 * np.stack([np.zeros_like(t), np.sin(t), -np.cos(t)], axis=1) + rng.normal(0, 0.001, (60, 3))
    tilt = np.radians(4.0)
    n0 = np.array([np.cos(tilt), np.sin(tilt), 0.0])
    start = reflection.SymmetryPlane(n0, float(-(n0 @ (c + [0.006, 0, 0]))), False, 0.5, 0.003, 60)
    pl = reflection.refine_symmetry_plane(start, seg, stroke, depth, intr, cfg)
    assert _angle(pl.normal, np.array([1.0, 0, 0])) < 2.0
    assert abs(pl.normal @ c + pl.d) < 0.002  # the plane goes through the centre again
    # A plane that is already right stays put.
    right = reflection.SymmetryPlane(np.array([1.0, 0, 0]), float(-c[0]), False, 0.5, 0.001, 60)
    pr = reflection.refine_symmetry_plane(right, seg, stroke, depth, intr, cfg)
    assert _angle(pr.normal, right.normal) < 1.0 and abs(pr.d - right.d) < 0.0015
