import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import geodesic_angle
from plausible.pipeline.synth import surroundings as su


def test_the_table_holds_the_objects_and_has_a_plausible_size():
    cfg = su.SurroundingsConfig()
    for seed in range(30):
        rng = np.random.default_rng(seed)
        footprint = rng.uniform(-0.15, 0.15, size=(20, 2)) + rng.uniform(-0.1, 0.1, 2)
        table = su.sample_table(rng, footprint, cfg)
        assert table.contains(footprint, cfg.table_margin_m - 1e-9).all()
        assert cfg.table_length_m[0] <= table.size_m[0] <= cfg.table_length_m[1]
        assert cfg.table_width_m[0] <= table.size_m[1] <= cfg.table_width_m[1]
    # the objects are not always in the middle: the table's centre wanders
    centres = [su.sample_table(np.random.default_rng(s), np.zeros((1, 2)), cfg).centre_xy_m for s in range(30)]
    assert np.ptp(np.array(centres), axis=0).max() > 0.2


def test_the_camera_looks_at_the_objects_from_the_asked_distance_and_elevation():
    cfg = su.CameraConfig()
    centre = np.array([0.05, -0.02, 0.03])
    for seed in range(30):
        T = su.sample_camera(np.random.default_rng(seed), centre, cfg)
        to_centre = centre - T[:3, 3]
        dist = np.linalg.norm(to_centre)
        elevation = np.degrees(np.arcsin(-to_centre[2] / dist))
        assert cfg.distance_m[0] - 1e-9 <= dist <= cfg.distance_m[1] + 1e-9
        assert cfg.elevation_deg[0] - 1e-6 <= elevation <= cfg.elevation_deg[1] + 1e-6
        off_axis = np.degrees(np.arccos(T[:3, 2] @ to_centre / dist))
        assert off_axis < 6.0  # the look-at point is jittered by a few cm only
        assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9) and np.linalg.det(T[:3, :3]) > 0


def test_the_floor_is_below_the_table_and_a_wall_stands_beyond_it():
    cfg = su.SurroundingsConfig(wall_probability=1.0, legs_probability=1.0)
    rng = np.random.default_rng(3)
    table = su.sample_table(rng, np.zeros((1, 2)), cfg)
    T_cam = su.sample_camera(rng, np.zeros(3))
    slabs = su.surroundings_slabs(rng, table, T_cam, cfg)
    kinds = [s.kind for s in slabs]
    assert kinds.count("leg") == 4 and "floor" in kinds and "wall" in kinds
    floor = slabs[kinds.index("floor")]
    floor_top = floor.T_world[2, 3] + floor.size_m[2] / 2
    assert -cfg.floor_drop_m[1] <= floor_top <= -cfg.floor_drop_m[0]
    top = slabs[kinds.index("table")]
    assert np.isclose(top.T_world[2, 3] + top.size_m[2] / 2, 0.0)  # the table top is z = 0
    wall = slabs[kinds.index("wall")]
    view = T_cam[:3, 2] * np.array([1, 1, 0])
    view /= np.linalg.norm(view)
    # the wall's near face is beyond every table corner, seen from the camera
    corners = table.centre_xy_m + (np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * table.size_m[:2] / 2) @ table.axes()
    assert (wall.T_world[:2, 3] @ view[:2]) - wall.size_m[0] / 2 > np.max(corners @ view[:2])
    for leg in (s for s in slabs if s.kind == "leg"):
        assert np.isclose(leg.T_world[2, 3] - leg.size_m[2] / 2, floor_top)  # legs stand on the floor
        assert table.contains(leg.T_world[None, :2, 3]).all()


def test_extrinsics_are_off_by_a_few_degrees_and_about_a_centimetre():
    err = su.ExtrinsicsError()
    T_true = su.sample_camera(np.random.default_rng(0), np.zeros(3))
    for seed in range(20):
        T_given, info = su.perturb_extrinsics(np.random.default_rng(seed), T_true, err)
        D = T_given @ np.linalg.inv(T_true)
        angle = np.degrees(geodesic_angle(D[:3, :3], np.eye(3)))
        assert np.isclose(angle, info["rotation_deg"], atol=1e-6)
        assert err.rotation_deg[0] - 1e-6 <= angle <= err.rotation_deg[1] + 1e-6
        assert err.translation_m[0] * 1000 - 1e-6 <= info["translation_mm"] <= err.translation_m[1] * 1000 + 1e-6
        assert info["table_tilt_deg"] <= angle + 1e-6
        # the true table's normal, in the given frame, is tilted by table_tilt_deg
        n_given = D[:3, :3] @ np.array([0.0, 0.0, 1.0])
        assert np.isclose(np.degrees(np.arccos(n_given[2])), info["table_tilt_deg"], atol=1e-6)


def test_a_view_keeps_the_objects_in_the_image_and_shows_the_floor():
    intr = camera.Intrinsics(572.4, 573.6, 319.5, 239.5, 640, 480)
    points = np.random.default_rng(0).uniform(-0.1, 0.1, size=(50, 3)) * [1, 1, 0.5] + [0, 0, 0.05]
    table = su.Table(np.array([0.8, 0.6, 0.03]), np.array([0.1, 0.0]), 0.3)
    for seed in range(10):
        T = su.sample_view(np.random.default_rng(seed), np.zeros(3), points, intr, table)
        assert su.points_in_view(T, intr, points, 4.0)
        assert su.floor_fraction(T, intr, table) >= 0.04
    # straight down from 0.5 m onto a 2 m table: no floor in view; a point behind the camera is out
    T_down = np.eye(4)
    T_down[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_down[2, 3] = 0.5
    big = su.Table(np.array([2.0, 2.0, 0.03]), np.zeros(2), 0.0)
    assert su.floor_fraction(T_down, intr, big) == 0.0
    assert not su.points_in_view(T_down, intr, np.array([[0.0, 0.0, 1.0]]), 0.0)
