"""Contact footprint on the support plane."""

import numpy as np

from pipeline import mls, support_completion


def _box_walls(rng):
    # The four walls of a 10 x 6 x 5 cm box standing on z = 0 (no top, no bottom).
    pts = []
    for z in np.arange(0.0, 0.05, 0.002):
        for x in np.arange(-0.05, 0.05, 0.002):
            pts += [[x, -0.03, z], [x, 0.03, z]]
        for y in np.arange(-0.03, 0.03, 0.002):
            pts += [[-0.05, y, z], [0.05, y, z]]
    return np.array(pts) + rng.normal(0, 0.0003, (len(pts), 3))


def test_walls_standing_on_the_table_give_their_footprint():
    rng = np.random.default_rng(0)
    walls = _box_walls(rng)
    walls = walls[walls[:, 2] > 0.006]  # the lowest band is removed with the table
    nrm = mls.estimate_normals(walls, 16)
    foot = support_completion.contact_footprint(walls, np.array([0, 0, 1.0]), 0.0, 0.012, 0.003, 20, nrm, 0.35)
    assert len(foot) > 400
    assert np.allclose(foot[:, 2], 0.0)
    assert np.all(np.abs(foot[:, 0]) <= 0.0505) and np.all(np.abs(foot[:, 1]) <= 0.0305)
    assert foot[:, 0].max() - foot[:, 0].min() > 0.09


def test_a_ball_touching_at_a_point_gets_no_footprint():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20000, 3))
    ball = 0.04 * x / np.linalg.norm(x, axis=1, keepdims=True) + [0, 0, 0.04]
    ball = ball[ball[:, 2] > 0.006]
    nrm = mls.estimate_normals(ball, 16)
    foot = support_completion.contact_footprint(ball, np.array([0, 0, 1.0]), 0.0, 0.012, 0.003, 20, nrm, 0.35)
    assert len(foot) == 0
    # Without the wall test the low ring of the ball would spread a wrong disc on the table.
    assert len(support_completion.contact_footprint(ball, np.array([0, 0, 1.0]), 0.0, 0.012, 0.003, 20)) > 50


def test_a_ball_seen_only_above_its_equator_rests_on_the_table_below_it():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(20000, 3))
    ball = 0.04 * x / np.linalg.norm(x, axis=1, keepdims=True) + [0.1, -0.2, 0.04]
    upper = ball[ball[:, 2] > 0.03]  # what a camera looking down sees (plus reflections)
    rest = support_completion.resting_point(upper, np.array([0, 0, 1.0]), 0.0, 0.012)
    assert rest.shape == (1, 3)
    assert np.allclose(rest[0], [0.1, -0.2, 0.0], atol=0.003)
    # A cloud that comes down to the table needs no resting point.
    assert len(support_completion.resting_point(ball, np.array([0, 0, 1.0]), 0.0, 0.012)) == 0
