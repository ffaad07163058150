"""Free-space tests against an observed depth image."""

import numpy as np

from pipeline import camera
from pipeline.free_space import in_free_space, on_observed_surface

INTR = camera.Intrinsics(500.0, 500.0, 49.5, 49.5, 100, 100)


def test_points_in_front_of_on_and_behind_the_observed_surface():
    depth = np.full((100, 100), 0.5)
    depth[:, :10] = 0.0  # no reading there
    p = np.array([[0.0, 0.0, 0.45], [0.0, 0.0, 0.503], [0.0, 0.0, 0.6], [-0.045, 0.0, 0.5], [0.0, 0.0, -0.5], [1.0, 0, 0.5]])
    assert in_free_space(p, depth, INTR, 0.008).tolist() == [True, False, False, False, False, False]
    assert on_observed_surface(p, depth, INTR, 0.006).tolist() == [False, True, False, False, False, False]
