"""Swaps: two objects of a scene hypothesis put in each other's horizontal place.

Two boxes each in the other's place is a deep local optimum that small moves do not leave (a
box's size matched to the wrong depth blob), so both searches swap: the particle filter one
random pair at a time (:func:`random_swap`, a move of :func:`plausible.pipeline.pose.proposals.perturb_scene`),
the refinement's global round every pair (:func:`pair_swaps`). Scenes are (m, 7) world-frame
poses (x, y, z m, quaternion w, x, y, z); a swapped object is started above where it lands and
the physical projection settles it.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix
from plausible.pipeline.pose.initialization import world_aabb_half_extents

SWAP_LIFT_M = 0.002  # a refinement swap raises both objects by their height difference and this


def swapped(state: np.ndarray, a: int, b: int) -> np.ndarray:
    """A copy of ``state`` (m, 7) with objects ``a`` and ``b`` at each other's (x, y); heights kept."""
    out = np.array(state, dtype=np.float64, copy=True)
    out[[a, b], :2] = state[[b, a], :2]
    return out


def random_swap(state: np.ndarray, half_extents: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """:func:`swapped` for two random objects, each started above whatever is there: at the higher
    of their two heights plus its own half height (``half_extents`` (m, 3), m)."""
    a, b = rng.choice(len(state), size=2, replace=False)
    out = swapped(state, a, b)
    for j in (a, b):
        aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
        out[j, 2] = max(state[a, 2], state[b, 2]) + aabb[2]
    return out


def pair_swaps(state: np.ndarray) -> list[np.ndarray]:
    """Per pair of objects (a < b), :func:`swapped`, each raised by their height difference and
    :data:`SWAP_LIFT_M`."""
    out = []
    for a in range(len(state)):
        for b in range(a + 1, len(state)):
            cand = swapped(state, a, b)
            cand[[a, b], 2] = state[[a, b], 2] + abs(state[a, 2] - state[b, 2]) + SWAP_LIFT_M
            out.append(cand)
    return out
