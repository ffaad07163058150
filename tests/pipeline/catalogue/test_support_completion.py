"""Contact footprint on the support plane."""

import numpy as np

from plausible.pipeline.catalogue import mls, support_completion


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


def _in_l(x, y):
    """An L-shaped block's outline: a bar along x and one along y, meeting at (-0.04, -0.04)."""
    return ((np.abs(x) <= 0.04) & (y >= -0.04) & (y <= -0.02)) | ((x >= -0.04) & (x <= -0.02) & (np.abs(y) <= 0.04))


def test_the_table_seen_between_an_objects_parts_is_not_under_it():
    from plausible.pipeline.geometry import camera

    intr = camera.Intrinsics(600.0, 600.0, 99.5, 99.5, 200, 200)
    # Camera looking straight down at a table 0.5 m away; an L-shaped block 5 cm tall on it.
    vv, uu = np.mgrid[0:200, 0:200]
    rx, ry = (uu - intr.cx) / intr.fx, (vv - intr.cy) / intr.fy
    depth = np.where(_in_l(rx * 0.45, ry * 0.45), 0.45, 0.5)
    g = np.stack(np.meshgrid(np.arange(-0.04, 0.0401, 0.002), np.arange(-0.04, 0.0401, 0.002)), -1).reshape(-1, 2)
    top = np.c_[g[_in_l(g[:, 0], g[:, 1])], np.full(_in_l(g[:, 0], g[:, 1]).sum(), 0.45)]
    foot = np.c_[g, np.full(len(g), 0.5)]  # the hull of the L's footprint: the whole square
    wall_foot = np.array([[-0.02, 0.02, 0.497]])  # the inner wall's foot, seen from above its edge
    kept = support_completion.drop_seen_table(foot, np.vstack([top, wall_foot]), depth, intr, 0.004, 0.006)
    hidden = _in_l(kept[:, 0] * 0.9, kept[:, 1] * 0.9)  # the block is in the way: the ray meets its top first
    assert hidden.sum() == _in_l(g[:, 0] * 0.9, g[:, 1] * 0.9).sum() > 600  # everything the block hides stays
    off = kept[~hidden]
    assert 0 < len(off) < 20 and np.all(np.linalg.norm(off - wall_foot, axis=1) <= 0.006)  # and the wall's foot
    assert len(support_completion.drop_seen_table(foot, top, np.zeros((200, 200)), intr, 0.004, 0.006)) == len(foot)
