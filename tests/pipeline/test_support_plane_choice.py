"""The support plane is the one under the objects, not the largest: a floor beyond the table, a wall."""

import numpy as np

from plausible.pipeline import support_plane
from plausible.pipeline.geometry.transforms import rpy_to_matrix


def _scene(rng, floor_points=30000, wall=False):
    """World: a floor at z = -0.75, a 1.2 x 0.8 m table top at z = 0 with two boxes on it, seen by a
    camera 1.2 m away at 50 deg elevation. Returns camera-frame points and T_cam_world."""
    floor = np.c_[rng.uniform(-3, 3, floor_points), rng.uniform(-1, 4, floor_points), np.full(floor_points, -0.75)]
    floor = floor[~((np.abs(floor[:, 0]) < 0.6) & (np.abs(floor[:, 1]) < 0.4))]  # hidden by the table
    table = np.c_[rng.uniform(-0.6, 0.6, 8000), rng.uniform(-0.4, 0.4, 8000), np.zeros(8000)]
    boxes = []
    for c, h in (((0.1, 0.0), 0.08), ((-0.2, 0.1), 0.05)):
        top = np.c_[rng.uniform(-0.05, 0.05, 1500) + c[0], rng.uniform(-0.04, 0.04, 1500) + c[1], np.full(1500, h)]
        side = np.c_[rng.uniform(-0.05, 0.05, 1500) + c[0], np.full(1500, c[1] - 0.04), rng.uniform(0, h, 1500)]
        boxes += [top, side]
    parts = [floor, table, *boxes]
    if wall:
        parts.append(np.c_[rng.uniform(-3, 3, 20000), np.full(20000, 4.0), rng.uniform(-0.75, 1.5, 20000)])
    world = np.concatenate(parts)
    R_wc = rpy_to_matrix(np.array([-np.pi / 2 - np.radians(50), 0.0, 0.0]))  # camera looks down at 50 deg
    eye = np.array([0.0, -1.2 * np.cos(np.radians(50)), 1.2 * np.sin(np.radians(50))])
    cam = (world - eye) @ R_wc  # R_wc^T (x - eye)
    return cam[cam[:, 2] > 0.1], R_wc, eye


def _height_of_table(n, d, R_wc, eye):
    # the world origin (on the table) in camera coordinates, and its distance to the plane
    origin_cam = (np.zeros(3) - eye) @ R_wc
    return float(origin_cam @ n + d)


def test_the_floor_is_larger_but_the_table_is_chosen():
    rng = np.random.default_rng(0)
    pts, R_wc, eye = _scene(rng)
    n_dom, d_dom, _ = support_plane.ransac_plane(pts, np.random.default_rng(1))
    assert abs(abs(_height_of_table(n_dom, d_dom, R_wc, eye)) - 0.75) < 0.02  # the largest plane is the floor
    n, d = support_plane.support_plane(pts, np.random.default_rng(1))
    assert abs(_height_of_table(n, d, R_wc, eye)) < 0.01
    assert np.degrees(np.arccos(abs(n @ R_wc.T @ [0, 0, 1]))) < 1.0


def test_a_wall_facing_the_camera_is_not_a_support():
    rng = np.random.default_rng(2)
    pts, R_wc, eye = _scene(rng, floor_points=5000, wall=True)
    n, d = support_plane.support_plane(pts, np.random.default_rng(3))
    assert abs(_height_of_table(n, d, R_wc, eye)) < 0.01


def _plane_depth(intr, T_cam_world):
    """Depth (h, w) of the world plane z = 0 seen with ``T_cam_world``."""
    from plausible.pipeline.geometry import raycast

    return raycast.table_depth(raycast.RayGrid.of(intr), T_cam_world, 2.0).astype(np.float32)


def test_a_given_frame_off_the_observed_table_is_moved_onto_it():
    from plausible.pipeline.geometry.camera import Intrinsics
    from plausible.pipeline.geometry.transforms import invert_transform, make_transform
    from plausible.pipeline.synth.views import look_at

    intr = Intrinsics(300.0, 300.0, 159.5, 119.5, 320, 240)
    T_world_cam = look_at(np.array([0.0, -0.7, 0.8]), np.zeros(3))
    depth = _plane_depth(intr, invert_transform(T_world_cam))
    rng = np.random.default_rng(0)
    assert support_plane.refine_world_frame(depth, intr, T_world_cam, rng) is None  # exact: it stands
    # the given frame 3 deg and 1 cm off the table
    off = make_transform(rpy_to_matrix(np.radians([3.0, 0.0, 0.0])), np.array([0.0, 0.0, 0.01]))
    T_given = off @ T_world_cam
    T_new, angle, offset = support_plane.refine_world_frame(depth, intr, T_given, rng)
    assert abs(angle - 3.0) < 0.2 and 0.005 < abs(offset) < 0.02
    n_true = invert_transform(T_world_cam)[:3, 2]
    n_new = invert_transform(T_new)[:3, 2]
    assert np.degrees(np.arccos(np.clip(n_true @ n_new, -1, 1))) < 0.1
    origin = invert_transform(T_new)[:3, 3]  # the new world origin lies on the observed table
    assert abs(n_true @ origin + (-n_true @ invert_transform(T_world_cam)[:3, 3])) < 1e-3
    far = make_transform(rpy_to_matrix(np.radians([20.0, 0.0, 0.0])), np.zeros(3)) @ T_world_cam
    assert support_plane.refine_world_frame(depth, intr, far, rng) is None  # too far off: not the table


def test_a_far_noisy_floor_turned_table_and_flying_pixels_do_not_win():
    """The failures of real captures: a floor 2.5 m away, noisy enough to be found as several thin
    slabs; a wall whose foot stands on it; the table turned in the image; mixed depths along its edge."""
    rng = np.random.default_rng(4)
    pts_world = []
    n_f = 40000
    floor = np.c_[rng.uniform(-3, 3, n_f), rng.uniform(-1, 4, n_f), rng.normal(-0.75, 0.012, n_f)]
    c, s = np.cos(0.6), np.sin(0.6)
    local = floor[:, :2] @ np.array([[c, s], [-s, c]])
    floor = floor[~((np.abs(local[:, 0]) < 0.45) & (np.abs(local[:, 1]) < 0.3))]
    table_local = np.c_[rng.uniform(-0.45, 0.45, 6000), rng.uniform(-0.3, 0.3, 6000)]
    table = np.c_[table_local @ np.array([[c, -s], [s, c]]).T, rng.normal(0, 0.002, 6000)]
    edge = table[np.abs(np.abs(table_local[:, 1]) - 0.3) < 0.01][:300]
    flying = edge - np.c_[np.zeros((len(edge), 2)), rng.uniform(0.02, 0.3, len(edge))]
    box = np.c_[rng.uniform(-0.06, 0.06, 1500), rng.uniform(-0.04, 0.04, 1500), np.full(1500, 0.06)]
    wall = np.c_[rng.uniform(-3, 3, 15000), np.full(15000, 4.0), rng.uniform(-0.75, 1.5, 15000)]
    pts_world = np.concatenate([floor, table, flying, box, wall])
    R_wc = rpy_to_matrix(np.array([-np.pi / 2 - np.radians(40), 0.0, 0.0]))
    eye = np.array([0.0, -1.3 * np.cos(np.radians(40)), 1.3 * np.sin(np.radians(40))])
    cam = (pts_world - eye) @ R_wc
    cam = cam[cam[:, 2] > 0.1]
    n, d = support_plane.support_plane(cam, np.random.default_rng(5))
    assert abs(_height_of_table(n, d, R_wc, eye)) < 0.01
