"""Free-space tests against an observed depth image."""

import numpy as np

from plausible.pipeline.catalogue.free_space import above_seen_table, in_free_space, on_observed_surface
from plausible.pipeline.geometry import camera

INTR = camera.Intrinsics(500.0, 500.0, 49.5, 49.5, 100, 100)


def test_points_in_front_of_on_and_behind_the_observed_surface():
    depth = np.full((100, 100), 0.5)
    depth[:, :10] = 0.0  # no reading there
    p = np.array(
        [[0.0, 0.0, 0.45], [0.0, 0.0, 0.503], [0.0, 0.0, 0.6], [-0.045, 0.0, 0.5], [0.0, 0.0, -0.5], [1.0, 0, 0.5]]
    )
    assert in_free_space(p, depth, INTR, 0.008).tolist() == [True, False, False, False, False, False]
    assert on_observed_surface(p, depth, INTR, 0.006).tolist() == [False, True, False, False, False, False]


def test_above_a_table_the_camera_saw_everything_is_free_however_close_to_it():
    # A table tilted toward the camera (a plane through (0, 0, 0.5) with normal (0, -0.6, -0.8)),
    # and a block on it over the left half of the image: there the reading is the block's top.
    n = np.array([0.0, -0.6, -0.8])
    d = -(n @ [0, 0, 0.5])
    vv, uu = np.mgrid[0:100, 0:100]
    ray = np.stack([(uu - INTR.cx) / INTR.fx, (vv - INTR.cy) / INTR.fy, np.ones((100, 100))], -1)
    depth = -d / (ray @ n)  # the table along each pixel's ray
    depth[:, :50] -= 0.03
    ray_r, ray_l = ray[49, 75], ray[49, 25]
    z_r, z_l = depth[49, 75], depth[49, 25] + 0.03
    p = np.array(
        [
            ray_r * (z_r - 0.002),  # just above the seen table, within the margin in_free_space leaves
            ray_r * (z_r + 0.004),  # below the table
            ray_l * (z_l - 0.002),  # as close above the table, but the camera saw the block there
        ]
    )
    assert (p @ n + d)[[0, 2]].min() > 0 and (p @ n + d)[1] < 0
    assert above_seen_table(p, depth, INTR, (n, d), 0.003).tolist() == [True, False, False]
    assert not in_free_space(p, depth, INTR, 0.008).any()
