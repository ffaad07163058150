"""Explained share: points on an estimated box's surface are explained, points deep inside or away are not."""

import numpy as np

from plausible.pipeline.pose import explanation

STATE = np.array([[0.0, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0]])
HALF = np.array([[0.1, 0.05, 0.05]])


def test_surface_distance_inside_and_outside():
    pts = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.05], [0.0, 0.0, 0.13], [0.1, 0.05, 0.1]])
    d = explanation.box_surface_distance(pts, STATE[0], HALF[0])
    assert np.allclose(d, [0.0, 0.05, 0.03, 0.0])


def test_share_counts_points_within_the_tolerance():
    rng = np.random.default_rng(0)
    top = np.column_stack([rng.uniform(-0.1, 0.1, 60), rng.uniform(-0.05, 0.05, 60), np.full(60, 0.105)])
    away = np.column_stack([rng.uniform(0.3, 0.4, 40), np.zeros(40), np.full(40, 0.05)])
    share = explanation.explained_share(np.vstack([top, away]), STATE, HALF)
    assert np.isclose(share, 0.6)
    assert np.isnan(explanation.explained_share(np.zeros((0, 3)), STATE, HALF))


def test_cylinder_surface_distance():
    state = np.array([0.0, 0.0, 0.06, 1.0, 0.0, 0.0, 0.0])
    pts = np.array([[0.04, 0.0, 0.06], [0.0, 0.0, 0.12], [0.0, 0.0, 0.06], [0.07, 0.0, 0.06]])
    d = explanation.cylinder_surface_distance(pts, state, 0.04, 0.06, 2)
    assert np.allclose(d, [0.0, 0.0, 0.04, 0.03])
