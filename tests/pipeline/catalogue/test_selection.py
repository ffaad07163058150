"""Hull and stroke-distance selection, support-plane removal, cluster cleaning."""

import numpy as np
import pytest

from plausible.pipeline.catalogue import selection
from plausible.pipeline.geometry import aabb_tree

CUBE = np.array([[x, y, z] for x in (0, 0.1) for y in (0, 0.1) for z in (0.5, 0.6)], float)


def test_degenerate_stroke_points_raise():
    with pytest.raises(selection.DegenerateHullError):
        selection.convex_hull(CUBE[:3], 0.001)
    line = np.stack([np.linspace(0, 0.1, 20), np.zeros(20), np.full(20, 0.5)], axis=1)
    with pytest.raises(selection.DegenerateHullError, match="flat"):
        selection.convex_hull(line, 0.001)
    plane = np.random.default_rng(0).uniform(0, 0.1, (50, 3)) * [1, 1, 0] + [0, 0, 0.5]
    with pytest.raises(selection.DegenerateHullError):
        selection.convex_hull(plane, 0.001)


def test_inside_hull_with_tolerance():
    hull = selection.convex_hull(CUBE, 0.001)
    assert hull.volume == pytest.approx(1e-3)
    p = np.array([[0.05, 0.05, 0.55], [0.102, 0.05, 0.55], [0.12, 0.05, 0.55]])
    assert selection.inside_hull(hull, p, 0.0).tolist() == [True, False, False]
    assert selection.inside_hull(hull, p, 0.005).tolist() == [True, True, False]


def test_select_points_takes_the_hull_and_the_stroke_neighbourhood():
    hull = selection.convex_hull(CUBE, 0.001)
    stroke = np.array([[0.2, 0.0, 0.5], [0.3, 0.0, 0.5]])
    tree = aabb_tree.build(*aabb_tree.polyline_segments([stroke]))
    p = np.array([[0.05, 0.05, 0.55], [0.25, 0.004, 0.5], [0.25, 0.02, 0.5]])
    assert selection.select_points(p, tree, hull, 0.01, 0.0).tolist() == [True, True, False]


def test_extension_toward_the_camera_moves_copies_along_the_rays():
    p = np.array([[0.0, 0.0, 1.0], [0.3, 0.4, 0.0]])
    e = selection.extend_along_rays(p, 0.2)
    assert e.shape == (4, 3)
    assert np.allclose(e[2], [0, 0, 0.8])
    assert np.allclose(np.cross(e[3], p[1]), 0) and np.linalg.norm(e[3]) == pytest.approx(0.3)


def test_above_plane_and_local_refit():
    rng = np.random.default_rng(0)
    n_true = np.array([0.05, 0.0, 1.0]) / np.linalg.norm([0.05, 0.0, 1.0])
    xy = rng.uniform(-0.2, 0.2, (3000, 2))
    table = np.c_[xy, np.zeros(3000)]
    table -= (table @ n_true - 0.0)[:, None] * n_true  # onto the tilted plane through 0
    n, d = selection.refine_plane(table, np.array([0, 0, 1.0]), 0.0, band_m=0.02)
    assert np.degrees(np.arccos(n @ n_true)) < 0.1
    pts = np.array([[0, 0, 0.003], [0, 0, 0.02]])
    assert selection.above_plane(pts, n, d, 0.006).tolist() == [False, True]


def test_small_clusters_are_dropped():
    rng = np.random.default_rng(0)
    big = rng.uniform(0, 0.05, (4000, 3))
    stray = rng.uniform(0, 0.004, (10, 3)) + 0.2
    keep = selection.keep_large_components(np.vstack([big, stray]), 0.007, 0.15)
    assert keep[:4000].all() and not keep[4000:].any()


def test_extension_away_from_the_camera_adds_a_third_copy():
    p = np.array([[0.0, 0.0, 1.0], [0.3, 0.4, 0.0]])
    e = selection.extend_along_rays(p, 0.2, 0.1)
    assert e.shape == (6, 3)
    assert np.allclose(e[4], [0, 0, 1.1])
    assert np.linalg.norm(e[5]) == pytest.approx(0.6) and np.allclose(np.cross(e[5], p[1]), 0)


def _circle(turns, r=50.0, n=200, c=(100.0, 80.0)):
    t = np.linspace(0, 2 * np.pi * turns, n)
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


def test_an_outline_closes_on_itself_and_a_scribble_does_not():
    assert selection.closed_outline(_circle(1.0))
    assert selection.closed_outline(_circle(1.1))  # traced a little past its start
    assert selection.closed_outline(_circle(0.92))  # stopped a little short of it
    assert not selection.closed_outline(_circle(0.5))  # an arc
    assert not selection.closed_outline(np.c_[np.linspace(0, 100, 50), np.linspace(0, 30, 50)])


def test_inside_polygon_counts_an_overlapping_outline_once():
    q = np.array([[100.0, 80.0], [140.0, 80.0], [100.0, 135.0], [160.0, 80.0], [0.0, 0.0]])
    for turns in (1.0, 1.1):
        assert selection.inside_polygon(q, _circle(turns)).tolist() == [True, True, False, False, False]


def test_a_small_cluster_inside_the_outline_is_kept():
    rng = np.random.default_rng(0)
    body = rng.uniform(0, 0.05, (4000, 3))
    handle = rng.uniform(0, 0.01, (60, 3)) + [0.07, 0, 0]  # cut off from the body by a depth step
    pts = np.vstack([body, handle])
    assert not selection.keep_large_components(pts, 0.007, 0.15)[4000:].any()
    protected = np.r_[np.ones(4000, bool), np.ones(60, bool)]
    assert selection.keep_large_components(pts, 0.007, 0.15, protected).all()
    # A few stray readings inside the outline are still dropped.
    stray = np.vstack([pts, rng.uniform(0, 0.002, (4, 3)) + [0, 0.09, 0]])
    assert not selection.keep_large_components(stray, 0.007, 0.15, np.ones(len(stray), bool))[-4:].any()
    # A piece mostly outside the outline (a neighbour seen past its edge) is still dropped.
    protected[4000:4045] = False
    assert not selection.keep_large_components(pts, 0.007, 0.15, protected)[4000:].any()


def test_a_cluster_far_from_the_object_is_dropped_however_large_or_protected():
    rng = np.random.default_rng(1)
    body = rng.uniform(0, 0.05, (4000, 3))
    near = rng.uniform(0, 0.01, (60, 3)) + [0.065, 0, 0]  # 1.5 cm off the body: a handle
    far = rng.uniform(0, 0.01, (60, 3)) + [0.0, 0.0, 0.15]  # 10 cm behind it: a reading of something else
    big = rng.uniform(0, 0.03, (1500, 3)) + [0.0, 0.12, 0.0]  # a neighbour's large piece, 7 cm away
    pts = np.vstack([body, near, far, big])
    keep = selection.keep_large_components(
        pts, 0.007, 0.15, np.r_[np.ones(4120, bool), np.zeros(1500, bool)], max_gap_m=0.03
    )
    assert keep[:4060].all() and not keep[4060:].any()
    without = selection.keep_large_components(pts, 0.007, 0.15, np.r_[np.ones(4120, bool), np.zeros(1500, bool)])
    assert without.all()
