"""Parking: how a scene of ``m`` objects holds objects that are not in it.

An object that is away (taken off the table in a sequence, :mod:`plausible.pipeline.pose.tracking`)
or not placed yet (a partial scene of the support tree, :mod:`plausible.pipeline.pose.support_tree`)
keeps its row of the (m, 7) state but is *parked*: far outside every camera's view on the table
plane (:func:`parked_pose`), where physics and rendering leave it alone and the likelihood does
not see it. World frame, metres; states (x, y, z, qw, qx, qy, qz).
"""

from __future__ import annotations

import numpy as np

PARK_RADIUS_M = 50.0  # an object farther than this from the world origin is parked (not in the scene)
PARK_SPACING_M = 10.0  # parked objects stand this far apart, beyond PARK_RADIUS_M


def parked_pose(j: int, half_extents: np.ndarray) -> np.ndarray:
    """(7,) the pose where object ``j`` waits while it is away: upright on the table plane, 2 PARK_RADIUS_M
    plus ``j`` PARK_SPACING_M from the origin (world frame, m; ``half_extents`` (3,) m its box's half sizes)."""
    return np.array([2 * PARK_RADIUS_M + PARK_SPACING_M * j, 0.0, float(half_extents[2]), 1.0, 0.0, 0.0, 0.0])


def is_parked(states: np.ndarray) -> np.ndarray:
    """(m,) bool: which objects of ``states`` (m, 7) are parked (away)."""
    s = np.asarray(states, np.float64)
    return np.linalg.norm(s[..., :2], axis=-1) > PARK_RADIUS_M


def park(state: np.ndarray, j: int, half_extents: np.ndarray) -> np.ndarray:
    """A copy of ``state`` (m, 7) with object ``j`` parked (``half_extents`` (m, 3))."""
    out = np.array(state, dtype=np.float64)
    out[j] = parked_pose(j, half_extents[j])
    return out
