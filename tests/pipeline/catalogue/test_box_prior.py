"""The flat-faced priors: the visible faces of a box (top and two sides) give the whole box; a
standing cylinder's, whose top is a disc, give none; a triangular prism seen corner-on gives the whole
prism, its far corner too; a cup seen into, or a cone, gives no prism."""

import numpy as np

from plausible.pipeline.catalogue.box_prior import fit_box, fit_prism
from plausible.pipeline.geometry.mesh import is_watertight, signed_volume

PLANE = (np.array([0.0, 0.0, 1.0]), 0.0)  # the table z = 0, z up
ARGS = (0.01, 0.85, 0.008, 0.85)


def _rotz(a):
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _visible_box(size, yaw, rng, noise=0.002):
    """Points (k, 3) on the top and the two -x, -y side faces of a box resting on z = 0."""
    a, b, h = size
    top = np.c_[rng.uniform(-a / 2, a / 2, 3000), rng.uniform(-b / 2, b / 2, 3000), np.full(3000, h)]
    s1 = np.c_[np.full(1500, -a / 2), rng.uniform(-b / 2, b / 2, 1500), rng.uniform(0.005, h, 1500)]
    s2 = np.c_[rng.uniform(-a / 2, a / 2, 1500), np.full(1500, -b / 2), rng.uniform(0.005, h, 1500)]
    p = np.concatenate([top, s1, s2]) @ _rotz(yaw).T + [0.3, -0.1, 0.0]
    return p + rng.normal(0, noise, p.shape)


def test_a_box_seen_from_one_side_is_the_whole_box():
    rng = np.random.default_rng(1)
    box = fit_box(_visible_box((0.2, 0.12, 0.08), 0.4, rng), PLANE, *ARGS)
    assert box is not None
    assert np.allclose(sorted(2 * box.half_extents), [0.08, 0.12, 0.2], atol=0.006)
    assert np.allclose(box.centre, [0.3, -0.1, 0.04], atol=0.005)
    v, f = box.mesh()
    assert is_watertight(f) and abs(signed_volume(v, f) - 0.2 * 0.12 * 0.08) < 2e-4  # outward faces
    far_corner = np.array([0.1, 0.06, 0.0]) @ _rotz(0.4).T + [0.3, -0.1, 0.0]  # never seen
    assert box.surface_distance(far_corner[None])[0] < 0.006


def test_a_standing_cylinder_is_no_box():
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 2 * np.pi, 4000)
    r = 0.05 * np.sqrt(rng.uniform(0, 1, 4000))
    top = np.c_[r * np.cos(t), r * np.sin(t), np.full(4000, 0.1)]
    side_t = rng.uniform(np.pi / 2, 3 * np.pi / 2, 3000)
    side = np.c_[0.05 * np.cos(side_t), 0.05 * np.sin(side_t), rng.uniform(0.005, 0.1, 3000)]
    assert fit_box(np.concatenate([top, side]), PLANE, *ARGS) is None


def _visible_triangular_prism(rng, noise=0.002):
    """Points on the top and the two near faces of a triangular prism standing on z = 0, seen corner-on
    (its near corner toward -x): the far corner (1, 0) * r is hidden."""
    r, h = 0.08, 0.12
    corners = r * np.array([[np.cos(a), np.sin(a)] for a in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)])
    w = rng.dirichlet(np.ones(3), 3000)
    top = np.c_[w @ corners, np.full(3000, h)]
    faces = []
    for i, j in ((1, 2),):  # the face between the two corners nearest the camera (-x)
        t = rng.uniform(0, 1, 3000)[:, None]
        faces.append(np.c_[corners[i] + t * (corners[j] - corners[i]), rng.uniform(0.005, h, 3000)])
    p = np.concatenate([top] + faces)
    return p + rng.normal(0, noise, p.shape), corners, h


def test_a_triangular_prism_seen_corner_on_is_the_whole_prism():
    rng = np.random.default_rng(3)
    pts, corners, h = _visible_triangular_prism(rng)
    prism = fit_prism(pts, PLANE, *ARGS)
    assert prism is not None and abs(prism.height - h) < 0.004
    far = np.array([[*corners[0], 0.0], [*corners[0], h]])  # the hidden edge's ends
    assert prism.surface_distance(far).max() < 0.006
    v, f = prism.mesh()
    area = 0.5 * abs(np.cross(corners[1] - corners[0], corners[2] - corners[0]))
    assert is_watertight(f) and abs(signed_volume(v, f) - area * h) < 0.1 * area * h  # outward faces


def test_a_cup_seen_into_or_a_cone_is_no_prism():
    rng = np.random.default_rng(4)
    t = rng.uniform(0, 2 * np.pi, 6000)
    rim = np.c_[0.05 * np.cos(t[:1000]), 0.05 * np.sin(t[:1000]), np.full(1000, 0.1)]
    r = 0.045 * np.sqrt(rng.uniform(0, 1, 2000))
    floor = np.c_[r * np.cos(t[1000:3000]), r * np.sin(t[1000:3000]), np.full(2000, 0.005)]  # seen through the opening
    wall = np.c_[0.045 * np.cos(t[3000:]), 0.045 * np.sin(t[3000:]), rng.uniform(0.005, 0.1, 3000)]
    assert fit_prism(np.concatenate([rim, floor, wall]), PLANE, *ARGS) is None
    z = rng.uniform(0, 0.1, 4000)
    cone = np.c_[(0.1 - z) * 0.5 * np.cos(t[:4000]), (0.1 - z) * 0.5 * np.sin(t[:4000]), z]
    assert fit_prism(cone, PLANE, *ARGS) is None
