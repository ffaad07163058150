import numpy as np
import pytest

from plausible.pipeline.geometry import raycast
from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.geometry.transforms import make_transform, rpy_to_matrix

INTR = Intrinsics(100.0, 100.0, 31.5, 23.5, 64, 48)


def test_a_box_face_on_has_the_depth_of_its_front_face_and_its_exact_outline():
    rays = raycast.RayGrid.of(INTR)
    T = make_transform(np.eye(3), np.array([0.0, 0.0, 1.0]))
    depth = raycast.boxes_depth(np.zeros((48, 64)), rays, T[None], np.array([[0.1, 0.05, 0.02]]))
    hit = depth > 0
    assert np.allclose(depth[hit], 0.98, atol=1e-6)
    # the front face spans |X| <= 0.1, |Y| <= 0.05 at z = 0.98: u within 31.5 +- 10.2 px
    u = np.flatnonzero(hit.any(axis=0))
    v = np.flatnonzero(hit.any(axis=1))
    assert (u.min(), u.max()) == (22, 41) and (v.min(), v.max()) == (19, 28)


def test_nearer_boxes_hide_farther_ones_and_the_table_is_a_plane():
    rays = raycast.RayGrid.of(INTR)
    T_cam_world = make_transform(rpy_to_matrix(np.array([np.pi, 0.0, 0.0])), np.array([0.0, 0.0, 1.0]))
    table = raycast.table_depth(rays, T_cam_world, 2.0)  # camera 1 m above the table, looking down
    assert np.allclose(table, 1.0)
    near = make_transform(np.eye(3), np.array([0.0, 0.0, 0.5]))
    far = make_transform(rpy_to_matrix(np.array([0.3, 0.2, 0.1])), np.array([0.0, 0.0, 0.8]))
    depth = raycast.boxes_depth(table, rays, np.stack([far, near]), np.array([[0.05] * 3, [0.02] * 3]))
    assert depth[23, 31] == pytest.approx(0.48) and depth.min() == pytest.approx(0.48)
    assert np.isclose(depth, 1.0).sum() > 0.5 * depth.size  # the rest is table
    behind = make_transform(np.eye(3), np.array([0.0, 0.0, -0.5]))
    assert np.array_equal(raycast.boxes_depth(table, rays, behind[None], np.array([[0.05] * 3])), table)


def test_cylinder_ray_cast_matches_the_analytic_top_and_silhouette():
    import numpy as np

    from plausible.pipeline.geometry import camera, raycast

    intr = camera.Intrinsics.from_K(np.array([[500.0, 0, 99.5], [0, 500.0, 99.5], [0, 0, 1]]), 200, 200)
    rays = raycast.RayGrid.of(intr)
    T = np.eye(4)
    T[2, 3] = 1.0  # 1 m in front of the camera, axis along the optical axis (z)
    depth = raycast.shapes_depth(np.zeros((200, 200)), rays, T[None], [("cylinder", 0.05, 0.1, 2)])
    assert np.isclose(depth[100, 100], 0.9, atol=1e-6)  # the near cap
    hit = depth > 0
    # the cap's image is a disc of radius f r / z = 500 * 0.05 / 0.9 px
    r_px = np.sqrt(hit.sum() / np.pi)
    assert abs(r_px - 500 * 0.05 / 0.9) < 0.5
    # turned so the axis is vertical in the image: the side faces the camera at 0.95 m
    T2 = T.copy()
    T2[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    side = raycast.shapes_depth(np.zeros((200, 200)), rays, T2[None], [("cylinder", 0.05, 0.1, 2)])
    assert np.isclose(side[100, 100], 0.95, atol=1e-6)
    assert side[100, 100 + 20] > side[100, 100]  # the side curves away
