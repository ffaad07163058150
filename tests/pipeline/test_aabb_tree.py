"""AABB tree over segments: exact nearest distances and radius queries."""

import numpy as np
import pytest

from plausible.pipeline.geometry import aabb_tree


def _brute(q, a, b):
    d = np.stack(
        [
            aabb_tree.point_segment_distance(q, np.broadcast_to(a[i], q.shape), np.broadcast_to(b[i], q.shape))
            for i in range(len(a))
        ]
    )
    return d.min(axis=0), d.argmin(axis=0)


def test_query_matches_brute_force():
    rng = np.random.default_rng(1)
    polylines = [np.cumsum(rng.normal(0, 0.01, (60, 3)), axis=0) for _ in range(4)] + [rng.normal(0, 0.05, (1, 3))]
    a, b = aabb_tree.polyline_segments(polylines)
    tree = aabb_tree.build(a, b, leaf_size=4)
    q = rng.uniform(-0.15, 0.15, (3000, 3))
    d, seg = aabb_tree.query(tree, q)
    bd, _ = _brute(q, a, b)
    assert np.allclose(d, bd)
    assert np.allclose(aabb_tree.point_segment_distance(q, a[seg], b[seg]), d)


def test_radius_query_agrees_with_brute_force_and_leaves_far_points_unresolved():
    rng = np.random.default_rng(2)
    a, b = aabb_tree.polyline_segments([np.cumsum(rng.normal(0, 0.01, (100, 3)), axis=0)])
    tree = aabb_tree.build(a, b)
    q = rng.uniform(-0.1, 0.1, (2000, 3))
    bd, _ = _brute(q, a, b)
    assert np.array_equal(aabb_tree.within(tree, q, 0.01), bd <= 0.01)
    d, seg = aabb_tree.query(tree, q, max_distance=0.01)
    assert np.all(np.isinf(d[bd > 0.01])) and np.all(seg[bd > 0.01] == -1)


def test_point_segment_distance_handles_ends_and_zero_length():
    a = np.array([[0.0, 0, 0], [0, 0, 0]])
    b = np.array([[1.0, 0, 0], [0, 0, 0]])
    p = np.array([[2.0, 1, 0], [0, 3, 4]])
    assert np.allclose(aabb_tree.point_segment_distance(p, a, b), [np.sqrt(2), 5.0])


def test_build_rejects_no_segments():
    with pytest.raises(ValueError):
        aabb_tree.build(np.zeros((0, 3)), np.zeros((0, 3)))
