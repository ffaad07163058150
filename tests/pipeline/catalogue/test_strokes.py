"""Lifting strokes onto an organised cloud: snapping across depth edges, smoothing, resampling."""

import numpy as np
import pytest

from plausible.pipeline.catalogue import strokes
from plausible.pipeline.catalogue.config import StrokeConfig
from plausible.pipeline.geometry import camera

INTR = camera.Intrinsics(500.0, 500.0, 79.5, 59.5, 160, 120)


def _scene(box_depth=0.9, table_depth=1.0):
    """A fronto-parallel 'table' at 1 m (the support plane, height 0) and a box face 0.1 m above
    it (closer to the camera) over pixels u in [60, 100), v in [40, 80)."""
    depth = np.full((120, 160), table_depth)
    depth[40:80, 60:100] = box_depth
    cloud = camera.organized_cloud(depth, INTR)
    n, d = np.array([0.0, 0.0, -1.0]), table_depth  # height = table_depth - z, toward the camera
    return depth, cloud, strokes.support_heights(cloud, n, d)


def test_support_heights_of_the_table_and_the_box():
    _, cloud, h = _scene()
    assert h[10, 10] == pytest.approx(0.0)
    assert h[50, 70] == pytest.approx(0.1)


def test_inside_image_rounds_to_the_nearest_pixel():
    uv = np.array([[0.0, 0.0], [159.4, 119.4], [159.6, 10.0], [-0.6, 5.0], [np.nan, 3.0]])
    assert strokes.inside_image(uv, 160, 120).tolist() == [True, True, False, False, False]


def test_stable_depth_flags_flying_pixels_not_slanted_surfaces():
    v, u = np.mgrid[0:50, 0:50]
    depth = 0.5 + 0.004 * u  # steep but smooth: 4 mm per pixel
    depth[25, 25] = 0.9  # a flying pixel
    stable = strokes.stable_depth(depth, 0.01)
    assert stable[10, 10] and stable[30, 40]
    assert not stable[25, 25]


def test_points_traced_outside_the_silhouette_snap_onto_the_object():
    _, cloud, h = _scene()
    # An outline 4 px outside the box's left edge, on the table.
    uv = np.stack([np.full(20, 55.5), np.linspace(45, 75, 20)], axis=1)
    snapped, pts, ok = strokes.snap_stroke(uv, cloud, h, StrokeConfig(snap_radius_px=7))
    assert ok.all()
    assert np.all(snapped[:, 0] >= 60)  # on the box
    assert np.allclose(pts[:, 2], 0.9)


def test_points_too_far_from_the_object_find_no_depth():
    _, cloud, h = _scene()
    uv = np.array([[20.0, 20.0], [25.0, 20.0]])  # on the table, far from the box
    _, pts, ok = strokes.snap_stroke(uv, cloud, h, StrokeConfig(snap_radius_px=7))
    assert not ok.any() and np.isnan(pts).all()


def test_a_point_that_snaps_onto_a_nearer_neighbour_is_moved_back_by_the_running_median():
    depth, _, _ = _scene()
    depth[40:80, 101:110] = 0.6  # another object, 30 cm nearer, right of the box
    cloud = camera.organized_cloud(depth, INTR)
    h = strokes.support_heights(cloud, np.array([0.0, 0.0, -1.0]), 1.0)
    uv = np.stack([np.linspace(62, 98, 19), np.full(19, 60.0)], axis=1)
    uv[-1] = [98.5, 60.0]  # 2.5 px from the neighbour: the foreground rule alone would pick it
    _, pts, ok = strokes.snap_stroke(uv, cloud, h, StrokeConfig(snap_radius_px=4, depth_outlier_m=0.05))
    assert ok.all()
    assert np.allclose(pts[:, 2], 0.9)


def test_smoothing_reduces_jitter_about_a_line():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 0.2, 200)
    line = np.stack([t, np.zeros_like(t), np.full_like(t, 0.5)], axis=1)
    noisy = line + rng.normal(0, 0.001, line.shape)
    smooth = strokes.smooth_polyline(noisy, 0.004)
    err = lambda p: np.sqrt(np.mean(p[20:-20, 1] ** 2 + (p[20:-20, 2] - 0.5) ** 2))
    assert err(smooth) < 0.4 * err(noisy)


def test_resampling_gives_equal_steps_and_keeps_the_ends():
    p = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.01, 0.03, 0], [0.01, 0.03, 0]])
    r = strokes.resample_polyline(p, 0.002)
    steps = np.linalg.norm(np.diff(r, axis=0), axis=1)
    assert np.allclose(r[0], p[0]) and np.allclose(r[-1], p[-1])
    assert steps.max() - steps.min() < 1e-9 and steps.max() <= 0.002 + 1e-12
    assert strokes.resample_polyline(p[:1], 0.002).shape == (1, 3)


def test_split_at_gaps():
    p = np.array([[0, 0, 0], [0.01, 0, 0], [0.2, 0, 0], [0.21, 0, 0], [0.22, 0, 0]], float)
    pieces = strokes.split_at_gaps(p, 0.03)
    assert [len(x) for x in pieces] == [2, 3]


def test_lift_stroke_gives_smooth_resampled_pieces_on_the_object():
    _, cloud, h = _scene()
    uv = np.stack([np.linspace(62, 98, 60), np.full(60, 60.0)], axis=1)
    ls = strokes.lift_stroke("geometric", uv, cloud, h, StrokeConfig())
    assert len(ls.pieces) == 1 and ls.valid.all()
    pts = ls.points
    assert np.allclose(pts[:, 2], 0.9, atol=1e-6)
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).max() <= StrokeConfig().spacing_m + 1e-9
