"""The flat-faced prior: the visible faces of a box (top and two sides) give the whole box; a
standing cylinder's, whose top is a disc, give none."""

import numpy as np

from plausible.pipeline.catalogue.box_prior import fit_box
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
