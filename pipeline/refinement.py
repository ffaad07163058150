"""Local refinement of a scene estimate: a pattern search over each object's pose, one axis at a time.

After the filter, the most likely scene is polished: every object in turn is moved by
``+-step`` along world x, y, z and turned by ``+-step`` about world x, y, z (12 candidates
per object), each candidate is projected and scored like any particle, the best one is
kept when it improves the likelihood, and the steps are halved when none does.
"""

from __future__ import annotations

import numpy as np

from pipeline.poses import quat_multiply, quat_normalize, rotvec_to_quat


def local_moves(state: np.ndarray, step_pos_m: float, step_rot_rad: float) -> np.ndarray:
    """Candidate scenes (12 m, m, 7) around ``state`` (m, 7): one object moved or turned per candidate."""
    state = np.asarray(state, dtype=np.float64)
    m = len(state)
    out = np.repeat(state[None], 12 * m, axis=0)
    k = 0
    for j in range(m):
        for axis in range(3):
            for sign in (1.0, -1.0):
                out[k, j, axis] += sign * step_pos_m
                k += 1
                v = np.zeros(3)
                v[axis] = sign * step_rot_rad
                out[k, j, 3:7] = quat_normalize(quat_multiply(rotvec_to_quat(v), state[j, 3:7]))
                k += 1
    return out
