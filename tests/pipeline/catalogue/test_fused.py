"""Growing the selected points over a fused surface: the selected object's pieces, not the table
nor a neighbour, and the selected points the fused surface lacks."""

import numpy as np

from plausible.pipeline.catalogue.fused import grow_segment

UP = (np.array([0.0, 0.0, 1.0]), 0.0)  # the table z = 0, in a frame with z up


def _sphere(centre, r, n, rng):
    p = rng.normal(size=(n, 3))
    return centre + r * p / np.linalg.norm(p, axis=1, keepdims=True)


def test_the_segment_grows_over_its_object_only():
    rng = np.random.default_rng(0)
    a = _sphere(np.array([0.0, 0.0, 0.05]), 0.05, 20000, rng)
    b = _sphere(np.array([0.15, 0.0, 0.05]), 0.05, 20000, rng)  # 5 cm away
    table = np.c_[rng.uniform(-0.2, 0.3, (20000, 2)), np.zeros(20000)]
    fused = np.concatenate([a, b, table])
    front = a[a[:, 0] < -0.03]  # what one view selected
    extra = np.array([[0.0, 0.0, 0.2]])  # a selected point the fusion lacks
    seg = np.concatenate([front, extra])
    out, obj = grow_segment(seg, fused, UP, 0.006, 0.008, 0.3, 0.002)
    from scipy.spatial import cKDTree

    far = a[(a[:, 0] > 0.0) & (a[:, 2] > 0.012)]  # above the table clearance
    assert np.max(cKDTree(out).query(far)[0]) < 0.004  # the far side of a, covered
    assert np.all(np.linalg.norm(out[:, :2] - [0.15, 0.0], axis=1) > 0.04)  # nothing of b
    assert out[:, 2].min() > 0.006 and np.any(np.all(np.isclose(out, extra), axis=1))
    assert np.allclose(out[: len(seg)], seg)  # the selected points stay as they were
    assert np.all(np.abs(np.linalg.norm(obj - [0.0, 0.0, 0.05], axis=1) - 0.05) < 0.003)  # the fused object: a


def test_without_fused_points_near_it_the_segment_is_unchanged():
    seg = np.array([[0.0, 0.0, 0.1], [0.001, 0.0, 0.1]])
    out, obj = grow_segment(seg, np.array([[1.0, 1.0, 1.0]]), UP, 0.006, 0.008, 0.3, 0.002)
    assert np.allclose(out, seg) and len(obj) == 0
