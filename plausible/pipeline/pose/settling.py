"""The free fall of a physical projection, done analytically before the simulation.

A hypothesis' objects often start above whatever will hold them up: a particle placed at
observed points on a hidden face, a box diffused upward, the peer benchmark's boxes released
5-40 cm above the table. Simulating that fall costs steps and gives nothing but the height at
first contact, so each object is lowered straight down until its bounding box meets the table
(z = 0) or the bounding box of an object beneath it. Lowering stops at the bounding boxes,
never inside a shape, so no interpenetration is created; what remains (the last millimetres,
the tipping onto a face, the contacts between objects) is left to the simulation.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rotation_between

DEFAULT_CLEARANCE_M = 0.0005  # objects are lowered to this far above what they will land on


def world_bounds(states: np.ndarray, points_model: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned world bounds of posed objects.

    Parameters
    ----------
    states : (m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    points_model : list of (k_i, 3) float64
        Each object's extreme points in its model frame (a box's 8 corners, a hull's vertices), m.

    Returns
    -------
    lo, hi : (m, 3) float64, m
    """
    lo, hi = np.empty((len(states), 3)), np.empty((len(states), 3))
    for i, (s, pts) in enumerate(zip(states, points_model)):
        w = pts @ quat_to_matrix(s[3:7]).T + s[:3]
        lo[i], hi[i] = w.min(axis=0), w.max(axis=0)
    return lo, hi


def drop_to_support(
    states: np.ndarray, points_model: list[np.ndarray], clearance_m: float = DEFAULT_CLEARANCE_M
) -> np.ndarray:
    """Lower each object straight down to just above the table or the objects beneath it.

    Objects are taken from the lowest up. An object is lowered only when everything whose
    footprint (xy bounds) overlaps its own lies entirely below or entirely above it; it stops
    ``clearance_m`` above the highest top below it, or above the table. An object already
    touching or penetrating what is beneath it, or with a neighbour level with it in its
    column, is left where it is; one above it comes down after it.

    Parameters
    ----------
    states : (m, 7) float64
        World poses.
    points_model : list of (k_i, 3) float64
        Each object's extreme points in its model frame (m).
    clearance_m : float

    Returns
    -------
    (m, 7) float64
        The poses with lowered positions (orientations unchanged).
    """
    out = np.array(states, dtype=np.float64, copy=True)
    lo, hi = world_bounds(out, points_model)
    for i in np.argsort(lo[:, 2], kind="stable"):
        others = np.arange(len(out)) != i
        overlap = others & np.all(lo[:, :2] < hi[i, :2], axis=1) & np.all(hi[:, :2] > lo[i, :2], axis=1)
        below = overlap & (hi[:, 2] <= lo[i, 2])
        above = overlap & (lo[:, 2] >= hi[i, 2])
        if np.any(overlap & ~below & ~above):
            continue  # something in its column is level with it: leave it to the simulation
        floor = max(0.0, float(hi[below, 2].max())) if below.any() else 0.0
        fall = lo[i, 2] - (floor + clearance_m)
        if fall > 0:
            out[i, 2] -= fall
            lo[i, 2] -= fall
            hi[i, 2] -= fall
    return out


def resting_face(R_world_obj: np.ndarray, half_extents: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Where a box standing on a corner rolls to, quasi-statically (infinitely damped, no slip).

    Its centre of mass descends along the gradient flow of its height over the table, which for
    a box of half sizes ``h`` is ``sum_k h_k |u_k|`` (``u``: world down in the box frame). The
    flow keeps the order of the ratios ``|u_k| / h_k``: the box first rolls about its lowest
    corner until the axis of the smallest ratio is horizontal (an edge on the table), then about
    that edge until the axis of the largest ratio points down (a face on the table).

    Parameters
    ----------
    R_world_obj : (3, 3) float64
    half_extents : (3,) float64, m

    Returns
    -------
    signs : (3,) float64
        The corner that touches the table, ``signs * half_extents`` in the box frame.
    order : list of int
        The axes by increasing ratio: the first becomes horizontal, the last points down.
    """
    u = R_world_obj.T @ np.array([0.0, 0.0, -1.0])
    signs = np.where(u >= 0, 1.0, -1.0)
    order = [int(k) for k in np.argsort(np.abs(u) / np.asarray(half_extents, np.float64), kind="stable")]
    return signs, order


def topple_box(state: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """A box's pose (7,) after rolling quasi-statically from its lowest corner onto a face.

    The box pivots about the corner that touches the table (:func:`resting_face`) until an edge
    lies on it, then about that edge until a face does; the corner stays where it was.

    Parameters
    ----------
    state : (7,) float64
        World pose; the box's lowest corner on (or just above) the table.
    half_extents : (3,) float64, m
    """
    h = np.asarray(half_extents, np.float64)
    R, t = quat_to_matrix(state[3:7]), np.asarray(state[:3], np.float64)
    signs, (k_edge, k_mid, k_face) = resting_face(R, h)
    pivot = R @ (signs * h) + t
    u = np.abs(R.T @ np.array([0.0, 0.0, -1.0]))
    u_edge = (u - (u[k_edge] / h[k_edge]) * h) * signs  # down in the box frame once on the edge
    u_edge[k_edge] = 0.0
    for target in (u_edge, signs * np.eye(3)[k_face]):
        if np.linalg.norm(target) < 1e-12:
            continue
        Q = rotation_between(R @ target, np.array([0.0, 0.0, -1.0]))  # onto world down
        R, t = Q @ R, pivot + Q @ (t - pivot)
    q = matrix_to_quat(R)
    return np.concatenate([t, q])


def topple_isolated_boxes(
    states: np.ndarray, points_model: list[np.ndarray], half_extents: list, clearance_m: float = DEFAULT_CLEARANCE_M
) -> np.ndarray:
    """Roll every box that stands alone on the table onto a face (:func:`topple_box`).

    A box stands alone when it touches the table (its lowest point within ``2 clearance_m``)
    and its footprint, before and after rolling, overlaps no other object's. The others, and
    every object that is not a box, are left to the simulation.

    Parameters
    ----------
    states : (m, 7) float64
        World poses, after :func:`drop_to_support`.
    points_model : list of (k_i, 3) float64
        Each object's extreme points in its model frame, m.
    half_extents : list of (3,) float64 or None
        Each box's half sizes (m); None for an object that is not a box.
    clearance_m : float

    Returns
    -------
    (m, 7) float64
    """
    out = np.array(states, dtype=np.float64, copy=True)
    lo, hi = world_bounds(out, points_model)
    for i, h in enumerate(half_extents):
        if h is None or lo[i, 2] > 2.0 * clearance_m:
            continue
        rolled = topple_box(out[i], h)
        r_lo, r_hi = world_bounds(rolled[None], [points_model[i]])
        f_lo, f_hi = np.minimum(lo[i], r_lo[0]), np.maximum(hi[i], r_hi[0])  # both footprints
        others = np.arange(len(out)) != i
        if np.any(others & np.all(lo[:, :2] < f_hi[:2], axis=1) & np.all(hi[:, :2] > f_lo[:2], axis=1)):
            continue
        out[i], lo[i], hi[i] = rolled, r_lo[0], r_hi[0]
    return out


HELD_CONTACT_M = 0.005  # an object this near a moved one, and standing higher, rests on or leans against it


def held_objects(
    states: np.ndarray, base: np.ndarray, points_model: list[np.ndarray], contact_m: float = HELD_CONTACT_M
) -> np.ndarray:
    """Which objects a projection of ``states`` may hold still: the ones ``base`` (a projected
    scene, at rest) already has exactly where ``states`` has them, and that rest neither on nor
    against an object that moved.

    An object moved is one whose row differs from ``base``'s. An unmoved object depends on a
    moved one when their bounding boxes (at the base pose or the new one), grown by
    ``contact_m``, overlap and its bottom is more than ``contact_m`` above the moved one's: it
    may lose its support or be lifted. Dependence is followed up (what rests on a dependent
    depends too).

    Parameters
    ----------
    states, base : (m, 7) float64
        World poses of the candidate scene and of the scene it was drawn from.
    points_model : list of (k_i, 3) float64
        Each object's extreme points in its model frame (m).

    Returns
    -------
    (m,) bool
        True for an object the simulation may keep static.
    """
    states, base = np.asarray(states, dtype=np.float64), np.asarray(base, dtype=np.float64)
    moving = np.any(states != base, axis=1)
    if moving.all() or not moving.any():
        return ~moving
    lo_b, hi_b = world_bounds(base, points_model)
    lo_n, hi_n = world_bounds(states, points_model)

    def near(k: int, lo: np.ndarray, hi: np.ndarray) -> bool:
        return bool(np.all(lo_b[k] < hi + contact_m) and np.all(hi_b[k] > lo - contact_m))

    changed = True
    while changed:
        changed = False
        for k in np.flatnonzero(~moving):
            for j in np.flatnonzero(moving):
                higher = lo_b[k, 2] > min(lo_b[j, 2], lo_n[j, 2]) + contact_m
                if higher and (near(k, lo_b[j], hi_b[j]) or near(k, lo_n[j], hi_n[j])):
                    moving[k], changed = True, True
                    break
    return ~moving
