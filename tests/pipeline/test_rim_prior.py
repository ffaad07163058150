"""The silhouette-rim prior: the rim of a ball seen by a camera, and the back it guesses."""

import numpy as np

from pipeline import camera, rim_prior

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
