"""Bodies of revolution: the axis found from the visible side, the hidden side revolved, and the shapes refused."""

import numpy as np
import pytest

from plausible.pipeline.catalogue import mls, revolution

UP = np.array([0.0, -1.0, 0.0])  # camera frame: y down, so the table's normal is -y
KW = dict(max_rms=0.0025, max_rms_ratio=0.03, min_inliers=0.85, min_arc_rad=np.deg2rad(70.0), max_radius_m=0.25)


def _visible(points: np.ndarray, normals: np.ndarray, noise_m: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """The points whose normal faces the camera (at the origin), with depth noise along the rays."""
    front = np.einsum("ij,ij->i", normals, -points) > 0.05 * np.linalg.norm(points, axis=1)
    p = points[front]
    p = p * (1.0 + rng.normal(0.0, noise_m, (len(p), 1)) / p[:, 2:3])
    return p, mls.estimate_normals(p, 16, viewpoint=np.zeros(3))


def _cylinder(centre, radius, height, rng, n=6000):
    """Side points and outward normals of a standing cylinder (axis along UP) whose base centre is ``centre``."""
    t, h = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, height, n)
    e1, e2 = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    radial = np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
    return centre + radius * radial + h[:, None] * UP, radial


def _box(centre, size, rng, n=6000):
    """Surface points and normals of an axis-aligned box (camera frame)."""
    half = np.asarray(size) / 2.0
    pts, nrm = [], []
    for ax in range(3):
        for s in (-1, 1):
            q = rng.uniform(-half, half, (n // 6, 3))
            q[:, ax] = s * half[ax]
            pts.append(centre + q)
            nn = np.zeros((n // 6, 3))
            nn[:, ax] = s
            nrm.append(nn)
    return np.concatenate(pts), np.concatenate(nrm)


def _tilted_view(points, normals, elevation_deg=45.0):
    """The scene seen from above: points and normals turned about the camera's x axis."""
    a = np.deg2rad(elevation_deg)
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    return points @ R.T, normals @ R.T, R


def test_a_standing_cylinder_is_found_and_its_hidden_side_revolved():
    rng = np.random.default_rng(0)
    pts, nrm = _cylinder(np.array([0.0, 0.0, 0.0]), 0.05, 0.12, rng)
    pts, nrm, R = _tilted_view(pts, nrm)
    pts = pts + np.array([0.0, 0.05, 0.9])
    seen, seen_n = _visible(pts, nrm, 0.0008, rng)
    up = R @ UP
    fits = revolution.accepted_fits(seen, up, 0.004, 0.0015, KW, seen_n)
    assert fits  # the best first
    fit = fits[0]
    assert abs(abs(fit.axis @ up) - 1.0) < 0.01  # standing
    assert fit.mean_radius_m == pytest.approx(0.05, abs=0.002)
    ring = revolution.revolve(fit, 0.002)
    # the revolved points lie on the true cylinder, the hidden back included
    centre_axis = R @ np.zeros(3) + np.array([0.0, 0.05, 0.9])
    rel = ring - centre_axis
    radial = rel - np.outer(rel @ up, up)
    assert np.max(np.abs(np.linalg.norm(radial, axis=1) - 0.05)) < 0.004
    to_camera = -centre_axis - np.outer(-centre_axis @ up, up)[0]
    back = radial @ to_camera < 0  # on the far side of the axis
    assert back.sum() > 0.3 * len(ring)


def test_the_profile_is_continued_to_the_table_and_a_ball_closes():
    rng = np.random.default_rng(1)
    c, r = np.array([0.0, 0.0, 1.0]), 0.04
    d = rng.normal(size=(8000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    seen, seen_n = _visible(c + r * d, d, 0.0005, rng)
    seen, seen_n = seen[(seen - c) @ UP > -0.02], seen_n[(seen - c) @ UP > -0.02]  # the underside is hidden
    fit = revolution.fit_revolution(seen, UP, 0.004, 0.0015, seen_n)
    table = (UP, -(UP @ (c - r * UP)))  # the plane tangent below the ball
    longer = revolution.extend_to(fit, revolution.height_at_plane(fit, table), 0.004)
    assert longer.heights.min() < fit.heights.min() - 0.01
    ring = revolution.revolve(longer, 0.002)
    assert np.max(np.abs(np.linalg.norm(ring - c, axis=1) - r)) < 0.003  # a ball, not a cylinder
    assert revolution.height_at_plane(fit, (np.array([1.0, 0, 0]), 0.0)) != revolution.height_at_plane(fit, table)
    assert np.isnan(revolution.height_at_plane(fit, (np.array([1.0, 0, 0]), 0.0)))  # an axis along the plane


def test_boxes_are_not_bodies_of_revolution():
    rng = np.random.default_rng(2)
    pts, nrm = _box(np.zeros(3), (0.12, 0.06, 0.09), rng)
    pts, nrm, R = _tilted_view(pts, nrm, 40.0)
    seen, seen_n = _visible(pts + np.array([0.02, 0.0, 0.9]), nrm, 0.0008, rng)
    assert revolution.accepted_fits(seen, R @ UP, 0.004, 0.0015, KW, seen_n) == []


def test_a_cups_handle_and_inner_wall_are_outliers_of_its_body():
    rng = np.random.default_rng(3)
    body, body_n = _cylinder(np.zeros(3), 0.04, 0.09, rng)
    inner, inner_n = _cylinder(np.zeros(3) + 0.01 * UP, 0.034, 0.08, rng, 3000)
    inner_n = -inner_n  # the inner wall faces the axis
    t = rng.uniform(0, np.pi, 800)
    handle = np.stack([0.04 + 0.025 * np.sin(t), -(0.045 + 0.03 * np.cos(t)), rng.uniform(-0.005, 0.005, 800)], 1)
    pts = np.concatenate([body, inner, handle])
    nrm = np.concatenate([body_n, inner_n, np.tile([1.0, 0, 0], (800, 1))])
    pts, nrm, R = _tilted_view(pts, nrm, 55.0)
    seen, seen_n = _visible(pts + np.array([0.0, 0.03, 0.8]), nrm, 0.0006, rng)
    fits = revolution.accepted_fits(seen, R @ UP, 0.004, 0.0015, KW, seen_n)
    assert fits  # the best first
    fit = fits[0]
    assert fit.mean_radius_m == pytest.approx(0.04, abs=0.003)  # the outer wall's radius, not the inner one's


def test_end_discs_close_the_profile():
    rng = np.random.default_rng(4)
    pts, nrm = _cylinder(np.array([0.0, 0.0, 1.0]), 0.03, 0.1, rng)
    seen, seen_n = _visible(pts, nrm, 0.0005, rng)
    fit = revolution.fit_revolution(seen, UP, 0.004, 0.0015, seen_n)
    top = revolution.end_disc(fit, 0.002, top=True)
    bottom = revolution.end_disc(fit, 0.002, top=False, height_m=float(fit.heights.min()) - 0.01)
    assert np.allclose(top @ fit.axis, fit.heights.max())
    assert np.allclose(bottom @ fit.axis, fit.heights.min() - 0.01)
    rel = top - fit.origin
    assert np.max(np.linalg.norm(rel - np.outer(rel @ fit.axis, fit.axis), axis=1)) <= fit.radii.max() + 1e-9


def _bottle_fit():
    """A bottle's profile about a standing axis (camera frame, UP): a 4 cm body, a shoulder, a 1.2 cm neck."""
    heights = np.arange(0.002, 0.2, 0.004)
    radii = np.interp(heights, [0.0, 0.12, 0.15, 0.2], [0.04, 0.04, 0.012, 0.012])
    return revolution.RevolutionFit(UP, np.array([0.0, 0.0, 0.8]), heights, radii, 0.001, 0.95, 2.0, True)


def test_inside_the_solid_of_revolution_is_under_its_profile():
    fit = _bottle_fit()
    o = fit.origin
    pts = np.array([o + 0.05 * UP, o + 0.05 * UP + [0.035, 0, 0], o + 0.17 * UP + [0.02, 0, 0], o + 0.25 * UP])
    assert revolution.inside(fit, pts).tolist() == [True, True, False, False]  # the neck is thin; above the top
    assert revolution.inside(fit, pts[2:3], margin_m=0.01).tolist() == [True]


def test_an_open_shell_of_a_body_of_revolution_closes_to_its_solid_not_its_hull():
    from plausible.pipeline.catalogue import meshing
    from plausible.pipeline.catalogue.config import MeshConfig
    from plausible.pipeline.geometry import mesh

    fit = _bottle_fit()
    seen = revolution.revolve(fit, 0.003)  # its circles, no end discs: an open shell (a tube)
    v, f, method = meshing.closed_mesh(seen, MeshConfig(), solid_of=lambda q: revolution.inside(fit, q))
    true = np.pi * (0.04**2 * 0.12 + 0.012**2 * 0.05) + np.pi * 0.03 / 3 * (0.04**2 + 0.04 * 0.012 + 0.012**2)
    assert method == "revolved" and mesh.is_watertight(f)
    revolved = mesh.signed_volume(v, f)
    hull = meshing.closed_mesh(seen, MeshConfig())
    filled = mesh.signed_volume(hull[0], hull[1])
    assert hull[2] == "carved_hull" and abs(revolved - true) < 0.5 * abs(filled - true)  # the hull fills the shoulder
