"""Swaps of two objects' places (pipeline/pose/swaps.py)."""

import numpy as np

from plausible.pipeline.pose import swaps

STATE = np.array([[0.0, 0.0, 0.05, 1, 0, 0, 0], [0.2, 0.1, 0.02, 1, 0, 0, 0], [0.4, 0.0, 0.03, 1, 0, 0, 0]], float)
HALF = np.array([[0.05, 0.04, 0.05], [0.03, 0.03, 0.02], [0.02, 0.02, 0.03]])


def test_a_random_swap_exchanges_two_places_and_starts_both_above_them():
    out = swaps.random_swap(STATE, HALF, np.random.default_rng(0))
    moved = np.flatnonzero(np.any(out[:, :2] != STATE[:, :2], axis=1))
    assert len(moved) == 2
    a, b = moved
    assert np.array_equal(out[[a, b], :2], STATE[[b, a], :2])
    assert np.allclose(out[[a, b], 2], max(STATE[a, 2], STATE[b, 2]) + HALF[[a, b], 2])


def test_pair_swaps_are_every_pair_raised_by_the_height_difference():
    out = swaps.pair_swaps(STATE)
    assert len(out) == 3
    assert np.array_equal(out[0][[0, 1], :2], STATE[[1, 0], :2]) and np.array_equal(out[0][2], STATE[2])
    assert np.allclose(out[0][[0, 1], 2], STATE[[0, 1], 2] + 0.03 + swaps.SWAP_LIFT_M)
