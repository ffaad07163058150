"""Moving least squares: smoothing onto the surface, outlier removal, normals."""

import numpy as np

from plausible.pipeline.catalogue import mls
from plausible.pipeline.catalogue.config import MLSConfig


def _noisy_sphere(n, sigma, rng):
    x = rng.normal(size=(n, 3))
    return 0.05 * x / np.linalg.norm(x, axis=1, keepdims=True) * (1 + rng.normal(0, sigma / 0.05, (n, 1)))


def test_projection_moves_points_onto_the_surface():
    rng = np.random.default_rng(0)
    pts = _noisy_sphere(6000, 0.001, rng)
    out, keep, normals = mls.mls_project(pts, MLSConfig())
    err_in = np.abs(np.linalg.norm(pts, axis=1) - 0.05)
    err_out = np.abs(np.linalg.norm(out, axis=1) - 0.05)
    assert keep.mean() > 0.95
    assert err_out.mean() < 0.5 * err_in[keep].mean()
    radial = out / np.linalg.norm(out, axis=1, keepdims=True)
    assert np.median(np.abs(np.einsum("ij,ij->i", normals, radial))) > 0.98


def test_isolated_and_off_surface_points_are_dropped():
    rng = np.random.default_rng(1)
    pts = _noisy_sphere(4000, 0.0003, rng)
    outliers = np.array([[0.0, 0.0, 0.2], [0.0, 0.0, 0.058]])  # far away; 8 mm off the surface
    out, keep, _ = mls.mls_project(np.vstack([pts, outliers]), MLSConfig())
    assert not keep[-2:].any()
    assert mls.statistical_inliers(np.vstack([pts, outliers]), 12, 2.5)[-2] == False  # noqa: E712


def test_estimated_normals_face_the_viewpoint():
    rng = np.random.default_rng(2)
    xy = rng.uniform(-0.05, 0.05, (500, 2))
    plane = np.c_[xy, np.full(500, 0.5)]
    n = mls.estimate_normals(plane, 12, viewpoint=np.zeros(3))
    assert np.allclose(n, [0, 0, -1], atol=1e-6)
