import numpy as np

from plausible.pipeline import support_plane
from plausible.pipeline.geometry.transforms import transform_points


def test_ransac_recovers_plane_despite_outliers():
    rng = np.random.default_rng(0)
    n_true = np.array([0.0, -0.6, -0.8])
    d_true = 0.9
    # points on the plane n.x + d = 0 seen by a camera at the origin
    a = rng.uniform(-0.5, 0.5, (800, 2))
    basis = np.linalg.svd(n_true[None])[2][1:]
    pts = a @ basis - n_true * d_true + rng.normal(0, 0.002, (800, 3))
    outliers = rng.uniform(-0.5, 0.5, (200, 3)) + [0, 0, 0.5]
    n, d, inl = support_plane.ransac_plane(np.r_[pts, outliers], rng)
    if d < 0:
        n, d = -n, -d
    assert np.allclose(n, n_true, atol=0.01) and abs(d - d_true) < 0.005
    assert inl[:800].mean() > 0.95


def test_world_from_plane_puts_plane_at_z0_and_camera_above():
    n, d = np.array([0.0, -0.6, -0.8]), 0.9
    T_cam_world = support_plane.world_from_plane(n, d)
    R = T_cam_world[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1)
    T_world_cam = np.linalg.inv(T_cam_world)
    assert T_world_cam[2, 3] > 0  # camera above the table
    plane_pt = -n * d
    assert abs(transform_points(T_world_cam, plane_pt[None])[0, 2]) < 1e-12
