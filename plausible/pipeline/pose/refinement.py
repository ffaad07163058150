"""Refinement of a scene estimate: a pattern search over each object's pose, with object-wise
re-placements.

The moves of the pattern search (:class:`plausible.pipeline.pose.search.PatternSearch`) that
polishes the most likely scene after the filter: every object in turn moved by ``+-step`` along
world x, y, z and turned by ``+-step`` about world x, y, z (:func:`local_moves`, 12 candidates
per object), and every few rounds its global moves (:func:`global_moves`): each object re-placed
elsewhere (the filter's placement move, with the other objects kept), turned a quarter, tipped,
and pairs of objects swapped and exchanged: the estimate is most often wrong in one object only.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry import box_faces
from plausible.pipeline.geometry.transforms import (
    matrix_to_quat,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    rotvec_to_quat,
)
from plausible.pipeline.pose import swaps
from plausible.pipeline.pose.config import ProposalConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.initialization import world_aabb_half_extents


def local_moves(state: np.ndarray, step_pos_m: float, step_rot_rad: float, objects=None) -> np.ndarray:
    """Candidate scenes (12 k, m, 7) around ``state`` (m, 7): one object moved or turned per
    candidate, for each of ``objects`` (k indices; default all m, in order)."""
    state = np.asarray(state, dtype=np.float64)
    objects = range(len(state)) if objects is None else objects
    out = np.repeat(state[None], 12 * len(objects), axis=0)
    k = 0
    for j in objects:
        for axis in range(3):
            for sign in (1.0, -1.0):
                out[k, j, axis] += sign * step_pos_m
                k += 1
                v = np.zeros(3)
                v[axis] = sign * step_rot_rad
                out[k, j, 3:7] = quat_normalize(quat_multiply(rotvec_to_quat(v), state[j, 3:7]))
                k += 1
    return out


def global_moves(
    state: np.ndarray, evidence: SceneEvidence, rng: np.random.Generator, config: ProposalConfig, placements: int
) -> np.ndarray:
    """Candidate scenes (k, m, 7): per object, ``placements`` re-placements (the
    filter's placement move, :func:`plausible.pipeline.pose.proposals.place_object`), two quarter
    turns and, with patches, its best patch placements; per pair of objects, a swap of their
    horizontal positions, and the exchange of their places (:func:`exchanges`, with cycles of three
    in scenes of at most :data:`CYCLES_UP_TO` objects); per ordered pair, a hidden support
    (:func:`hidden_supports`)."""
    state = np.asarray(state, dtype=np.float64)
    out = []
    for j in range(len(state)):
        out += object_moves(state, j, evidence, rng, config, placements)
    out += swaps.pair_swaps(state)
    out += exchanges(state, evidence)
    out += hidden_supports(state, evidence, rng)
    return np.array(out)


def object_moves(
    state: np.ndarray,
    j: int,
    evidence: SceneEvidence,
    rng: np.random.Generator,
    config: ProposalConfig,
    placements: int,
) -> list[np.ndarray]:
    """Scenes with object ``j`` alone moved: re-placed ``placements`` times (``config``'s draws), turned
    a quarter either way, a box tipped onto each neighbouring face (:func:`tip_overs`), and on its
    best-matching patches (with patches)."""
    from plausible.pipeline.pose import proposals

    half = evidence.half_extents
    others = [i for i in range(len(state)) if i != j]
    free = ~proposals.explained(evidence.points, state[others], half[others], config.explain_tol_m)
    out = []
    for _ in range(placements):
        cand = state.copy()
        cand[j], hidden = proposals.place_object(evidence, j, state, others, free, rng, config)
        out.append(proposals.lift_onto(cand, half, j) if hidden else cand)
    for sign in (1.0, -1.0):
        cand = state.copy()
        cand[j, 3:7] = proposals.quarter_turn(state[j, 3:7], sign)
        out.append(cand)
    if evidence.rests_of(j) is None:  # a box or a cylinder: tipped onto its neighbouring faces
        out += tip_overs(state, j, half[j])
    if evidence.patches is not None and evidence.matches is not None:
        out += patch_candidates(state, j, half, evidence.patches, evidence.matches[j], rng)
    return out


def hidden_supports(state: np.ndarray, evidence: SceneEvidence, rng: np.random.Generator) -> list[np.ndarray]:
    """Per ordered pair (j, k) of objects, the scene with object ``j`` on the table under the
    middle of object ``k`` (in a random resting rotation), ``k`` laid flat on it."""
    from plausible.pipeline.pose import proposals

    half = evidence.half_extents
    out = []
    for j in range(len(state)):
        for k in range(len(state)):
            if j == k:
                continue
            cand = state.copy()
            q = proposals.random_resting_rotation(rng, 0.0, evidence.rests_of(j))
            aabb = world_aabb_half_extents(half[j], quat_to_matrix(q))
            cand[j, :2] = state[k, :2] + rng.normal(0.0, 0.005, 2)
            cand[j, 2] = aabb[2] + 0.002
            cand[j, 3:7] = q
            cand[k, 3:7] = rest_flat(state[k, 3:7])
            ak = world_aabb_half_extents(half[k], quat_to_matrix(cand[k, 3:7]))
            cand[k, 2] = cand[j, 2] + aabb[2] + ak[2] + 0.002
            out.append(cand)
    return out


CYCLES_UP_TO = 6  # exchanges of places also go round cycles of three objects in scenes this small


BOX_ROTATIONS = box_faces.axis_rotations()


def take_place(state_a: np.ndarray, half_a: np.ndarray, state_b: np.ndarray, half_b: np.ndarray) -> np.ndarray:
    """Object a's pose (7,) in object b's place: at b's centre in x and y, its bottom at b's bottom,
    turned by the box rotation (:data:`BOX_ROTATIONS`) of b's frame that lays a's sides nearest
    b's sides along b's own axes (its long side along b's long side, the face down that gives
    b's height)."""
    R_b = quat_to_matrix(state_b[3:7])
    along_b = np.abs(BOX_ROTATIONS) @ half_a  # (24, 3) a's half sizes along b's axes
    k = int(np.argmin(np.abs(along_b - half_b).sum(axis=1)))
    R = R_b @ BOX_ROTATIONS[k]
    out = np.array(state_b, dtype=np.float64)
    out[2] = state_b[2] - world_aabb_half_extents(half_b, R_b)[2] + world_aabb_half_extents(half_a, R)[2] + 0.001
    out[3:7] = quat_normalize(matrix_to_quat(R))
    return out


def exchanges(state: np.ndarray, evidence: SceneEvidence) -> list[np.ndarray]:
    """Scenes with objects' places exchanged: per pair (a, b), a in b's place and b in a's
    (:func:`take_place`: each turned to fit the other's footprint); in scenes of at most
    :data:`CYCLES_UP_TO` objects also per cycle of three, both ways round. A wrong assignment of
    models to the boxes the depth shows is fixed by one such move, where swapping positions
    alone keeps the wrong orientations and scores worse."""
    import itertools

    half = evidence.half_extents
    m = len(state)
    groups = [list(p) for p in itertools.combinations(range(m), 2)]
    if m <= CYCLES_UP_TO:
        for a, b, c in itertools.combinations(range(m), 3):
            groups += [[a, b, c], [a, c, b]]
    return [exchange(state, half, g) for g in groups]


def exchange(state: np.ndarray, half_extents: np.ndarray, group: list[int]) -> np.ndarray:
    """The scene (m, 7) with the objects of ``group`` going round: each takes the place of the
    next one (the last the first's), turned to fit its footprint (:func:`take_place`)."""
    cand = np.array(state, dtype=np.float64, copy=True)
    for i, j in zip(group, group[1:] + group[:1]):  # i takes j's place
        cand[i] = take_place(state[i], half_extents[i], state[j], half_extents[j])
    return cand


def tip_overs(state: np.ndarray, j: int, half_j: np.ndarray) -> list[np.ndarray]:
    """Scenes with object ``j`` tipped a quarter turn about world x and about world y, both ways,
    its bottom kept where it was: onto the faces next to the one it stands on."""
    R = quat_to_matrix(state[j, 3:7])
    bottom = state[j, 2] - world_aabb_half_extents(half_j, R)[2]
    out = []
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        for sign in (1.0, -1.0):
            cand = state.copy()
            q = quat_normalize(quat_multiply(rotvec_to_quat(sign * 0.5 * np.pi * axis), state[j, 3:7]))
            cand[j, 3:7] = q
            cand[j, 2] = bottom + world_aabb_half_extents(half_j, quat_to_matrix(q))[2] + 0.001
            out.append(cand)
    return out


PATCH_CANDIDATES = 4  # per object, the best-matching (patch, face) placements tried in each global round


def patch_candidates(
    state: np.ndarray, j: int, half_extents: np.ndarray, patches, matches: tuple, rng: np.random.Generator
) -> list[np.ndarray]:
    """Scenes with object ``j`` on each of its ``PATCH_CANDIDATES`` best-matching free patches
    (:mod:`plausible.pipeline.pose.segments`): the assignments and the turns about a face normal
    (a near-square box's two in-plane orders are two faces) the random moves rarely try."""
    from plausible.pipeline.pose import proposals, segments

    pairs, _ = matches
    if len(pairs) == 0:
        return []
    others = [i for i in range(len(state)) if i != j]
    w = proposals.free_match_weights(patches, matches, state[others], half_extents[others])
    faces = segments.box_faces(half_extents[j])
    out = []
    for k in np.argsort(-w)[:PATCH_CANDIDATES]:
        cand = state.copy()
        cand[j] = segments.face_placement(patches, int(pairs[k, 0]), faces[pairs[k, 1]], half_extents[j], rng)
        aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(cand[j, 3:7]))
        cand[j, 2] = max(cand[j, 2], aabb[2] + 0.002)
        out.append(cand)
    return out


def rest_flat(q: np.ndarray) -> np.ndarray:
    """The face-down rotation (4,) nearest ``q`` (w, x, y, z): the body axis closest to vertical
    made exactly vertical, by the smallest turn."""
    R = quat_to_matrix(q)
    a = int(np.argmax(np.abs(R[2, :])))
    up = R[:, a] * np.sign(R[2, a])
    axis = np.cross(up, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(axis), up[2]
    if s < 1e-12:
        return np.asarray(q, dtype=np.float64)
    turn = rotvec_to_quat(axis / s * np.arctan2(s, c))
    return quat_normalize(quat_multiply(turn, q))
