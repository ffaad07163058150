"""Data-driven proposals: where an object of a scene hypothesis may be, given the observed points.

Three kinds of move build and perturb particles (all per particle, with that particle's
generator):

- *placement*: put an object at an observed point that the particle's other objects do not
  yet explain, resting on a random face with a random yaw; or, with ``hidden_prob`` or when
  every point is explained, on the table *beneath* an observed point, as a hidden support;
- *flip*: keep the position, draw a new resting face and yaw;
- *quarter turn*: keep the position, turn by +-90 degrees about the vertical (a box whose
  sides are swapped is a deep local optimum that small rotations do not leave);
- *swap*: exchange the horizontal positions of two objects (two boxes each in the other's
  place is another deep optimum);
- *diffusion*: the annealed Gaussian of :mod:`pipeline.diffusion`.
"""

from __future__ import annotations

import numpy as np

from pipeline.initialization import face_down_rotations, world_aabb_half_extents
from pipeline.poses import matrix_to_quat, quat_multiply, quat_normalize, quat_to_matrix, rotvec_to_quat

_FACES = face_down_rotations()


def box_distances(points: np.ndarray, state: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) from points to a posed solid box (0 inside).

    Parameters
    ----------
    points : (k, 3) float64
        World points.
    state : (7,) float64
        Box pose (x, y, z, qw, qx, qy, qz).
    half_extents : (3,) float64

    Returns
    -------
    (k,) float64
    """
    R = quat_to_matrix(state[3:7])
    local = (np.asarray(points) - state[:3]) @ R
    outside = np.maximum(np.abs(local) - half_extents, 0.0)
    return np.linalg.norm(outside, axis=1)


def explained(points: np.ndarray, states: np.ndarray, half_extents: np.ndarray, tol_m: float) -> np.ndarray:
    """Which points (k,) bool lie within ``tol_m`` of any of the posed boxes ``states`` (j, 7)."""
    mask = np.zeros(len(points), bool)
    for s, h in zip(states, half_extents):
        mask |= box_distances(points, s, h) < tol_m
    return mask


def random_resting_rotation(rng: np.random.Generator, tilt_prob: float = 0.0) -> np.ndarray:
    """Quaternion (4,) of a random face-down rotation with a uniform yaw; with ``tilt_prob``,
    tilted 15-60 degrees about a random horizontal axis (an object leaning on another)."""
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    q = matrix_to_quat(Rz @ _FACES[rng.integers(0, 6)])
    if rng.random() < tilt_prob:
        a = rng.uniform(0.0, 2.0 * np.pi)
        tilt = rotvec_to_quat(np.array([np.cos(a), np.sin(a), 0.0]) * np.deg2rad(rng.uniform(15.0, 60.0)))
        q = quat_normalize(quat_multiply(tilt, q))
    return q


def place_object(points: np.ndarray, free: np.ndarray, half_extent: np.ndarray, others: np.ndarray,
                 others_half: np.ndarray, rng: np.random.Generator, hidden_prob: float,
                 xy_jitter_m: float = 0.01, clearance_m: float = 0.002, tilt_prob: float = 0.0) -> np.ndarray:
    """A placement move for one object.

    Parameters
    ----------
    points : (k, 3) float64
        Observed points above the support plane (world, m).
    free : (k,) bool
        The points no other object of the particle explains.
    half_extent : (3,) float64
        The object's half sizes.
    others : (j, 7) float64, others_half : (j, 3) float64
        The particle's other objects (to avoid starting inside them).
    rng : numpy.random.Generator
    hidden_prob : float
        Probability of a hidden-support placement (on the table beneath an observed point).
    tilt_prob : float
        Probability of a tilted start (see :func:`random_resting_rotation`).

    Returns
    -------
    (7,) float64
        Pose (x, y, z, qw, qx, qy, qz).
    """
    candidates = np.flatnonzero(free)
    hidden = len(candidates) == 0 or rng.random() < hidden_prob
    q = random_resting_rotation(rng, 0.0 if hidden else tilt_prob)
    aabb = world_aabb_half_extents(half_extent, quat_to_matrix(q))
    if hidden or len(candidates) == 0:
        candidates = np.arange(len(points))
    anchor = points[candidates[rng.integers(0, len(candidates))]]
    if hidden and len(others) and rng.random() < 0.5:
        # a hidden support most likely sits under the middle of what it supports
        anchor = np.array(others[rng.integers(0, len(others)), :3])
    centre = anchor.copy()
    centre[:2] += rng.normal(0.0, xy_jitter_m, 2)
    centre[2] = aabb[2] + clearance_m if hidden else max(anchor[2], aabb[2] + clearance_m)
    # Start above any box it would overlap, so the projection does not begin interpenetrated.
    for s, h in zip(others, others_half):
        oa = world_aabb_half_extents(h, quat_to_matrix(s[3:7]))
        if np.all(np.abs(centre - s[:3]) < aabb + oa):
            centre[2] = s[2] + oa[2] + aabb[2] + clearance_m
    return np.concatenate([centre, q])


def propose_scene(points: np.ndarray, half_extents: np.ndarray, rng: np.random.Generator, hidden_prob: float,
                  explain_tol_m: float = 0.01, tilt_prob: float = 0.0) -> np.ndarray:
    """An initial scene hypothesis (m, 7): objects placed one by one, in random order, each on
    observed points the ones before it leave unexplained."""
    m = len(half_extents)
    states = np.zeros((m, 7))
    placed: list[int] = []
    for j in rng.permutation(m):
        free = ~explained(points, states[placed], half_extents[placed], explain_tol_m)
        states[j] = place_object(points, free, half_extents[j], states[placed], half_extents[placed], rng, hidden_prob,
                                 tilt_prob=tilt_prob)
        placed.append(int(j))
    return states


def perturb_scene(state: np.ndarray, points: np.ndarray, half_extents: np.ndarray, rng: np.random.Generator,
                  sigma_pos_m: float, sigma_rot_rad: float, move_fraction: float, jump_prob: float,
                  flip_prob: float, hidden_prob: float, explain_tol_m: float = 0.01,
                  turn_prob: float = 0.0, tilt_prob: float = 0.0, swap_prob: float = 0.0) -> np.ndarray:
    """Move a scene hypothesis (m, 7): with ``swap_prob`` two objects swap places; otherwise
    each object moves with ``move_fraction`` (at least one does): it is re-placed
    (``jump_prob``), flipped (``flip_prob``), turned a quarter about the vertical
    (``turn_prob``) or diffused."""
    state = np.asarray(state, dtype=np.float64)
    m = len(state)
    out = state.copy()
    if m >= 2 and rng.random() < swap_prob:
        a, b = rng.choice(m, size=2, replace=False)
        out[[a, b], :2] = state[[b, a], :2]
        for j in (a, b):  # start above whatever is there; the projection settles it
            aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
            out[j, 2] = max(state[a, 2], state[b, 2]) + aabb[2]
        return out
    move = rng.random(m) < move_fraction
    if not move.any():
        move[rng.integers(0, m)] = True
    for j in np.flatnonzero(move):
        u = rng.random()
        if u < jump_prob:
            others = [i for i in range(m) if i != j]
            free = ~explained(points, out[others], half_extents[others], explain_tol_m)
            out[j] = place_object(points, free, half_extents[j], out[others], half_extents[others], rng, hidden_prob,
                                  tilt_prob=tilt_prob)
        elif u < jump_prob + flip_prob:
            out[j, 3:7] = random_resting_rotation(rng, tilt_prob)
            aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
            out[j, 2] = max(out[j, 2], aabb[2] + 0.002)
        elif u < jump_prob + flip_prob + turn_prob:
            sign = 1.0 if rng.random() < 0.5 else -1.0
            dq = np.array([np.cos(np.pi / 4), 0.0, 0.0, sign * np.sin(np.pi / 4)])
            out[j, 3:7] = quat_normalize(quat_multiply(dq, out[j, 3:7]))
        else:
            out[j, :3] += rng.normal(0.0, sigma_pos_m, 3)
            dq = rotvec_to_quat(rng.normal(0.0, sigma_rot_rad, 3))
            out[j, 3:7] = quat_normalize(quat_multiply(dq, out[j, 3:7]))
    return out
