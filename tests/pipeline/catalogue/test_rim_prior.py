"""The silhouette-rim prior: the rim of a ball seen by a camera, and the back it guesses."""

import numpy as np
import pytest
from scipy import ndimage

from plausible.pipeline.catalogue import rim_prior
from plausible.pipeline.geometry import camera

INTR = camera.Intrinsics(600.0, 600.0, 99.5, 99.5, 200, 200)


def _visible_ball(r=0.04, z=0.5, n=40000, seed=0):
    x = np.random.default_rng(seed).normal(size=(n, 3))
    p = r * x / np.linalg.norm(x, axis=1, keepdims=True) + [0, 0, z]
    c = np.array([0, 0, z])
    return p[np.einsum("ij,ij->i", p - c, p) < 0], c  # surface facing the camera


def test_the_rim_is_the_silhouette_and_its_plane_faces_the_camera():
    front, c = _visible_ball()
    rim = rim_prior.rim_points(front, INTR)
    assert 0 < len(rim) < 0.3 * len(front)
    n, d = rim_prior.rim_plane(rim)
    assert n[2] < -0.99  # toward the camera
    assert abs(n @ c + d) < 0.008  # near the ball's centre, not at the band in front of the contour


def test_the_back_guess_fills_the_hidden_half_of_a_ball():
    front, c = _visible_ball()
    depth = np.zeros((200, 200))  # nothing observed: no free space to carve
    guess = rim_prior.back_guess(front, front, depth, INTR, (np.array([0, -1.0, 0]), 1.0), 0.004, 0.008)
    assert len(guess) > 0.5 * len(front)
    assert np.all(guess[:, 2] > 0.49)  # behind the visible half
    assert np.median(np.abs(np.linalg.norm(guess - c, axis=1) - 0.04)) < 0.005


def test_inflating_a_balls_silhouette_gives_its_thickness():
    r, z = 0.04, 0.5
    front, c = _visible_ball(r, z)
    maps = rim_prior.inflation_maps(front, INTR)
    assert maps.region.sum() > 0.9 * np.pi * (INTR.fx * r / z) ** 2
    centre = np.round(camera.project(c[None], INTR)[0]).astype(int) - [maps.u0, maps.v0]
    assert maps.thickness_m[centre[1], centre[0]] == pytest.approx(2 * r, rel=0.1)
    # Front plus thickness lies on the hidden half of the ball, pixel by pixel.
    vv, uu = np.nonzero(maps.region)
    inner = ndimage.binary_erosion(maps.region, iterations=4)[vv, uu]
    zb = (maps.front_m + maps.thickness_m)[vv, uu][inner]
    rays = np.c_[
        (uu[inner] + maps.u0 - INTR.cx) / INTR.fx, (vv[inner] + maps.v0 - INTR.cy) / INTR.fy, np.ones(inner.sum())
    ]
    back = rays * zb[:, None]
    assert np.median(np.abs(np.linalg.norm(back - c, axis=1) - r)) < 0.004


def test_inflation_keeps_apart_what_the_silhouette_keeps_apart():
    a, ca = _visible_ball(0.03, 0.5)
    b = a + [0.1, 0, 0]
    maps = rim_prior.inflation_maps(np.vstack([a, b]), INTR)
    mid = np.round(camera.project(np.array([[0.05, 0.0, 0.5]]), INTR)[0]).astype(int) - [maps.u0, maps.v0]
    assert not maps.region[mid[1], mid[0]]
    centre = np.round(camera.project(ca[None], INTR)[0]).astype(int) - [maps.u0, maps.v0]
    assert maps.thickness_m[centre[1], centre[0]] == pytest.approx(0.06, rel=0.1)  # each ball its own width


def test_an_arm_is_as_thick_as_it_is_wide_not_as_the_body_it_joins():
    body, c = _visible_ball(0.04, 0.5)
    rng = np.random.default_rng(1)
    arm = np.c_[rng.uniform(0.035, 0.09, 3000), rng.uniform(-0.006, 0.006, 3000), np.full(3000, 0.49)]
    maps = rim_prior.inflation_maps(np.vstack([body, arm]), INTR)
    tip = np.round(camera.project(np.array([[0.07, 0.0, 0.49]]), INTR)[0]).astype(int) - [maps.u0, maps.v0]
    assert maps.thickness_m[tip[1], tip[0]] < 0.02  # about its width (12 mm), far below the body's 8 cm


def test_a_sparse_segment_still_fills_its_region():
    from plausible.pipeline.geometry.voxel_grid import voxel_downsample

    close = camera.Intrinsics(900.0, 900.0, 99.5, 99.5, 200, 200)
    front, c = _visible_ball(0.04, 0.3)
    sparse, _ = voxel_downsample(front, 0.002)  # 6 px apart at 0.3 m
    maps = rim_prior.inflation_maps(sparse, close, 0.002)
    assert maps.region.sum() > 0.85 * np.pi * (close.fx * 0.04 / 0.3) ** 2
    centre = np.round(camera.project(c[None], close)[0]).astype(int) - [maps.u0, maps.v0]
    assert maps.thickness_m[centre[1], centre[0]] == pytest.approx(0.08, rel=0.1)


def test_a_basin_enclosed_by_a_rim_is_a_pit_and_a_valley_to_the_edge_is_not():
    region = np.ones((40, 60), bool)
    depth = np.full((40, 60), 0.50)
    depth[10:30, 5:25] = 0.54  # a basin, nearer surface all round
    depth[15:25, 35:60] = 0.54  # a valley that runs out of the region
    depth[12:28, 30:34] = 0.60  # ... and the slot beside it, open at neither end: a pit
    pits = rim_prior.depth_pits(depth, region, 0.003)
    assert pits[10:30, 5:25].all() and pits[12:28, 30:34].all()
    assert not pits[15:25, 35:60].any()
    assert pits.sum() == 20 * 20 + 16 * 4
    assert not rim_prior.depth_pits(depth, region, 0.05)[10:30, 5:25].any()  # shallower than asked


def test_a_ray_enters_a_cubes_hull_at_its_near_face_and_misses_beside_it():
    g = np.stack(np.meshgrid(*[[-0.02, 0.02]] * 3, indexing="ij"), -1).reshape(-1, 3) + [0, 0, 0.5]
    uv = camera.project(np.array([[0, 0, 0.5], [0.01, -0.01, 0.5], [0.05, 0, 0.5]]), INTR)
    z = rim_prior.hull_entry_depth(g, uv, INTR)
    assert z[:2] == pytest.approx([0.48, 0.48], abs=1e-9)
    assert np.isnan(z[2])
    assert np.isnan(rim_prior.hull_entry_depth(g[:3], uv, INTR)).all()  # three points span no volume


def _cup_seen_from_above(r=0.03, top=0.45, floor=0.5, n=40000, seed=0):
    """Front surface of an open cup, axis along the optical axis: its rim (a thin ring) and its floor."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    ring = np.sqrt(rng.uniform((r - 0.003) ** 2, r**2, n // 4))
    inner = (r - 0.003) * np.sqrt(rng.uniform(0, 1, n))
    rim = np.c_[ring * np.cos(a[: n // 4]), ring * np.sin(a[: n // 4]), np.full(n // 4, top)]
    bottom = np.c_[inner * np.cos(a), inner * np.sin(a), np.full(n, floor)]
    return np.vstack([rim, bottom])


def test_a_cups_inside_is_inflated_from_its_opening_not_its_floor():
    cup = _cup_seen_from_above()
    on = rim_prior.inflation_maps(cup, INTR, 0.0, 0.003)
    off = rim_prior.inflation_maps(cup, INTR)
    centre = np.round(camera.project(np.array([[0, 0, 0.5]]), INTR)[0]).astype(int) - [on.u0, on.v0]
    assert on.cavity[centre[1], centre[0]] and not off.cavity.any()
    back_on = (on.front_m + on.thickness_m)[centre[1], centre[0]]
    back_off = (off.front_m + off.thickness_m)[centre[1], centre[0]]
    # Without: the floor pushed back by the cup's width (6 cm, more in pixels at that depth);
    # with: the opening is, so the back is the cavity's depth (5 cm) nearer.
    assert back_off > 0.55
    assert back_off - back_on == pytest.approx(0.05, abs=0.01)
    assert (on.thickness_m >= 0).all()


def test_a_ball_has_no_cavity():
    front, _ = _visible_ball()
    assert not rim_prior.inflation_maps(front, INTR, 0.0, 0.003).cavity.any()


def _bowl_seen_at_a_slant(seed=0):
    """A bowl's inside (a spherical cap, 8 cm across, 3 cm deep, on a table 0.6 m below the camera, z up the
    table's normal toward the camera) seen from above at a slant: its far inner wall is deeper than its rim."""
    rng = np.random.default_rng(seed)
    a, rr = rng.uniform(0, 2 * np.pi, 40000), 0.04 * np.sqrt(rng.uniform(0, 1, 40000))
    height = 0.005 + 0.025 * (rr / 0.04) ** 2  # the floor 5 mm above the table, the rim at 3 cm
    rim_a = rng.uniform(0, 2 * np.pi, 8000)
    local = np.r_[
        np.c_[rr * np.cos(a), rr * np.sin(a), height],
        np.c_[0.041 * np.cos(rim_a), 0.041 * np.sin(rim_a), np.full(8000, 0.03)],
    ]
    tilt = np.deg2rad(35.0)  # the camera looks down at 55 deg: turn the table about x
    R = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    up = R @ np.array([0.0, 0.0, -1.0])  # camera frame: the table's normal toward the camera
    origin = np.array([0.0, 0.0, 0.6])
    pts = origin + (local * [1, 1, -1]) @ R.T
    return pts, (up, -float(up @ origin))


def test_a_bowl_seen_at_a_slant_is_a_pit_of_the_height_and_a_thin_walled_vessel():
    pts, support = _bowl_seen_at_a_slant()
    by_depth = rim_prior.inflation_maps(pts, INTR, 0.0, 0.003)
    by_height = rim_prior.inflation_maps(pts, INTR, 0.0, 0.003, support)
    assert by_height.cavity.sum() > 0.5 * by_height.region.sum() > by_depth.cavity.sum()
    vessel = rim_prior.inflation_maps(pts, INTR, 0.0, 0.003, support, vessel=(0.25, 0.008))
    assert vessel.thickness_m.max() <= 0.008 < by_height.thickness_m.max()
