"""Data-driven proposals: where an object of a scene hypothesis may be, given the observed points.

Three kinds of move build and perturb particles (all per particle, with that particle's
generator):

- *placement*: put an object at an observed point that the particle's other objects do not
  yet explain, resting on a random face with a random yaw, or with a face on the plane of the
  free points around it (``surface_prob``); or, with ``hidden_prob`` or when every point is
  explained, on the table *beneath* an observed point or another object, as a hidden support;
- *flip*: keep the position, draw a new resting face and yaw;
- *quarter turn*: keep the position, turn by +-90 degrees about the vertical (a box whose
  sides are swapped is a deep local optimum that small rotations do not leave);
- *swap*: exchange the horizontal positions of two objects (two boxes each in the other's
  place is another deep optimum; :mod:`plausible.pipeline.pose.swaps`);
- *diffusion*: the annealed Gaussian of :mod:`plausible.pipeline.pose.diffusion`.

A placement may also come from the planar patches of the observed surface
(:mod:`plausible.pipeline.pose.segments`, ``segment_prob``): the object lying with one of its
faces on a patch of about that face's size, oriented by the patch's sides, preferring patches
the particle's other objects do not yet explain. Drawn per particle, these try different
assignments of models to what the depth shows.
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
from plausible.pipeline.pose import segments, swaps
from plausible.pipeline.pose.config import ProposalConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.initialization import world_aabb_half_extents

_FACES = box_faces.face_down_rotations(("-z", "+z", "+x", "-x", "-y", "+y"))  # the order of the draws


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


def random_resting_rotation(
    rng: np.random.Generator, tilt_prob: float = 0.0, rests: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Quaternion (4,) of a random resting rotation with a uniform yaw: face-down for a box, or
    one of ``rests`` (the model's stable poses: (n, 3, 3) rotations and (n,) probabilities) for
    any other shape; with ``tilt_prob``, tilted 15-60 degrees about a random horizontal axis (an
    object leaning on another)."""
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    if rests is None:
        q = matrix_to_quat(Rz @ _FACES[rng.integers(0, 6)])
    else:
        R, p = rests
        q = matrix_to_quat(Rz @ R[rng.choice(len(R), p=np.asarray(p, float) / np.sum(p))])
    if rng.random() < tilt_prob:
        a = rng.uniform(0.0, 2.0 * np.pi)
        tilt = rotvec_to_quat(np.array([np.cos(a), np.sin(a), 0.0]) * np.deg2rad(rng.uniform(15.0, 60.0)))
        q = quat_normalize(quat_multiply(tilt, q))
    return q


def surface_aligned_pose(
    neighbours: np.ndarray, half_extent: np.ndarray, camera_world: np.ndarray | None, rng: np.random.Generator
) -> np.ndarray | None:
    """A pose (7,) whose face lies on the plane fitted to observed points, or None if they are too few.

    The plane's normal (the least-variance direction, turned toward the camera or up) becomes
    one body axis, drawn with probability proportional to the area of the faces it is normal
    to; the longer remaining axis follows the points' main direction; the centre sits half a
    size behind the points' centroid.

    Parameters
    ----------
    neighbours : (k, 3) float64
        Observed points around an anchor (world, m).
    half_extent : (3,) float64
    camera_world : (3,) float64 or None
        Camera centre (the visible face's normal points toward it); None: the normal points up.
    """
    if len(neighbours) < 8:
        return None
    c = neighbours.mean(axis=0)
    _, sv, vt = np.linalg.svd(neighbours - c, full_matrices=False)
    if sv[1] < 1e-6:
        return None
    n, e1 = vt[2], vt[0]
    toward = (camera_world - c) if camera_world is not None else np.array([0.0, 0.0, 1.0])
    if n @ toward < 0:
        n = -n
    h = np.asarray(half_extent, dtype=np.float64)
    areas = np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]])
    a = int(rng.choice(3, p=areas / areas.sum()))
    rest = [i for i in range(3) if i != a]
    longer, shorter = (rest[0], rest[1]) if h[rest[0]] >= h[rest[1]] else (rest[1], rest[0])
    R = np.zeros((3, 3))
    R[:, a] = n
    R[:, longer] = e1
    R[:, shorter] = np.cross(n, e1)
    if np.linalg.det(R) < 0:
        R[:, shorter] *= -1.0
    centre = c - n * h[a]
    return np.concatenate([centre, matrix_to_quat(R)])


def turn_about_vertical(q: np.ndarray, angle_rad: float) -> np.ndarray:
    """``q`` (w, x, y, z) turned by ``angle_rad`` about the world vertical."""
    half = 0.5 * angle_rad
    dq = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    return quat_normalize(quat_multiply(dq, q))


def quarter_turn(q: np.ndarray, sign: float) -> np.ndarray:
    """``q`` (w, x, y, z) turned by ``sign`` x 90 degrees about the world vertical."""
    return turn_about_vertical(q, sign * np.pi / 2)


XY_JITTER_M = 0.01  # a placement's centre is drawn this far (sigma) around its anchor point
CLEARANCE_M = 0.002  # placements start this far above the table or the objects under them


def place_object(
    evidence: SceneEvidence,
    j: int,
    scene: np.ndarray,
    others: list[int],
    free: np.ndarray,
    rng: np.random.Generator,
    config: ProposalConfig,
) -> tuple[np.ndarray, bool]:
    """A placement move for object ``j`` of a scene.

    In turn: a hidden-support placement (``config.hidden_prob``, or when no point is free), else
    one on a matching planar patch (``config.segment_prob``, :func:`segment_pose`); a random
    resting rotation (tilted with ``config.tilt_prob``) and an anchor point; a start aligned with
    the free points around the anchor (``config.surface_prob``, :func:`surface_aligned_pose`); else
    the rotation at the anchor.

    Parameters
    ----------
    evidence : SceneEvidence
        The observed points, the objects' half extents, camera, patches and resting rotations.
    j : int
        The object to place.
    scene : (m, 7) float64
        The particle's poses (x, y, z, qw, qx, qy, qz); only the rows ``others`` are read.
    others : list of int
        The particle's other objects (to avoid starting inside them).
    free : (k,) bool
        The observed points no other object of the particle explains.
    rng : numpy.random.Generator
    config : ProposalConfig
        ``hidden_prob``, ``segment_prob``, ``tilt_prob`` and ``surface_prob``.

    Returns
    -------
    pose : (7,) float64
        Pose (x, y, z, qw, qx, qy, qz).
    hidden : bool
        True for a hidden-support placement: what it overlaps belongs on top of it (:func:`lift_onto`).
    """
    near = (scene[others], evidence.half_extents[others])
    half = evidence.half_extents[j]
    candidates = np.flatnonzero(free)
    hidden = len(candidates) == 0 or rng.random() < config.hidden_prob
    if not hidden:
        pose = _on_a_patch(evidence, j, near, rng, config.segment_prob)
        if pose is not None:
            return pose, False
    q = random_resting_rotation(rng, 0.0 if hidden else config.tilt_prob, evidence.rests_of(j))
    if hidden:
        candidates = np.arange(len(evidence.points))
    anchor = _anchor(evidence.points, candidates, near[0], hidden, rng)
    if not hidden and rng.random() < config.surface_prob:
        pose = _on_the_surface(evidence.points[candidates], anchor, half, evidence.camera_world, rng)
        if pose is not None:
            return _above_others(pose, half, *near, CLEARANCE_M), False
    centre = anchor.copy()
    centre[:2] += rng.normal(0.0, XY_JITTER_M, 2)
    aabb = world_aabb_half_extents(half, quat_to_matrix(q))
    centre[2] = aabb[2] + CLEARANCE_M if hidden else max(anchor[2], aabb[2] + CLEARANCE_M)
    if hidden:  # it stays on the table; whatever it overlaps is lifted onto it (lift_onto)
        return np.concatenate([centre, q]), True
    return _above_others(np.concatenate([centre, q]), half, *near, CLEARANCE_M), False


def _on_a_patch(
    evidence: SceneEvidence, j: int, near: tuple[np.ndarray, np.ndarray], rng: np.random.Generator, segment_prob: float
) -> np.ndarray | None:
    """With ``segment_prob``, object ``j`` on one of its matching planar patches (:func:`segment_pose`);
    None without patches (no draw then), when the draw says no, or when nothing matches."""
    matches = evidence.matches_of(j)
    if evidence.patches is None or matches is None or not rng.random() < segment_prob:
        return None
    return segment_pose(evidence.patches, matches, evidence.half_extents[j], *near, rng)


def _anchor(
    points: np.ndarray, candidates: np.ndarray, others: np.ndarray, hidden: bool, rng: np.random.Generator
) -> np.ndarray:
    """(3,) the point a placement starts from: a random one of ``candidates``, or for a hidden
    support, half the time the centre of one of the ``others`` (j, 7) (it most likely sits under
    the middle of what it supports)."""
    anchor = points[candidates[rng.integers(0, len(candidates))]]
    if hidden and len(others) and rng.random() < 0.5:
        anchor = np.array(others[rng.integers(0, len(others)), :3])
    return anchor


def _on_the_surface(
    points: np.ndarray, anchor: np.ndarray, half_extent: np.ndarray, camera_world, rng: np.random.Generator
) -> np.ndarray | None:
    """A pose (7,) with a face on the plane of the ``points`` (k, 3) within the object's largest half
    extent of ``anchor`` (:func:`surface_aligned_pose`), clear of the table; None when too few."""
    near = points[np.linalg.norm(points - anchor, axis=1) < np.max(half_extent)]
    pose = surface_aligned_pose(near, half_extent, camera_world, rng)
    if pose is not None:
        aabb = world_aabb_half_extents(half_extent, quat_to_matrix(pose[3:]))
        pose[2] = max(pose[2], aabb[2] + CLEARANCE_M)
    return pose


def free_match_weights(
    patches: segments.FacePatches, matches: tuple[np.ndarray, np.ndarray], others: np.ndarray, others_half: np.ndarray
) -> np.ndarray:
    """(q,) the likelihoods of an object's (patch, face) matches, 20 times lower for the patches
    whose centre the other objects ``others`` (j, 7) with ``others_half`` (j, 3) already explain."""
    pairs, weights = matches
    w = np.array(weights, dtype=np.float64)
    for s, h in zip(others, others_half):
        w[box_distances(patches.centres[pairs[:, 0]], s, h) < 0.01] *= 0.05
    return w


def segment_pose(
    patches: segments.FacePatches,
    matches: tuple[np.ndarray, np.ndarray],
    half_extent: np.ndarray,
    others: np.ndarray,
    others_half: np.ndarray,
    rng: np.random.Generator,
    clearance_m: float = 0.002,
) -> np.ndarray | None:
    """A placement on an observed planar patch matching one of the object's faces, or None.

    Parameters
    ----------
    patches : segments.FacePatches
    matches : ((q, 2) int64, (q,) float64)
        This object's (patch, face) pairs and their likelihoods (:func:`segments.face_matches`).
    half_extent : (3,) float64
    others : (j, 7) float64, others_half : (j, 3) float64
        The particle's other objects: a patch they already cover is 20 times less likely.
    """
    pairs, _ = matches
    if len(pairs) == 0:
        return None
    w = free_match_weights(patches, matches, others, others_half)
    k = int(rng.choice(len(pairs), p=w / w.sum()))
    faces = segments.box_faces(half_extent)
    pose = segments.face_placement(patches, int(pairs[k, 0]), faces[pairs[k, 1]], half_extent, rng)
    aabb = world_aabb_half_extents(half_extent, quat_to_matrix(pose[3:]))
    pose[2] = max(pose[2], aabb[2] + clearance_m)
    return _above_others(pose, half_extent, others, others_half, clearance_m)


def _above_others(
    pose: np.ndarray, half_extent: np.ndarray, others: np.ndarray, others_half: np.ndarray, clearance_m: float
) -> np.ndarray:
    """Start above any box it would overlap, so the projection does not begin interpenetrated."""
    pose = pose.copy()
    aabb = world_aabb_half_extents(half_extent, quat_to_matrix(pose[3:7]))
    for s, h in zip(others, others_half):
        oa = world_aabb_half_extents(h, quat_to_matrix(s[3:7]))
        if np.all(np.abs(pose[:3] - s[:3]) < aabb + oa):
            pose[2] = s[2] + oa[2] + aabb[2] + clearance_m
    return pose


LIFT_DEPTH_M = 0.01  # lift_over: a box this deep in another starts on top of it


def lift_over(
    scene: np.ndarray, half_extents: np.ndarray, j: int, others: list[int], clearance_m: float = CLEARANCE_M
) -> np.ndarray:
    """A copy of ``scene`` (m, 7) with object ``j`` started on top of each of ``others`` its box is more
    than :data:`LIFT_DEPTH_M` deep in (:func:`plausible.pipeline.geometry.box_overlap.penetration_depth`;
    a box that only touches or grazes a neighbour stays where it is, and the projection separates
    them; ``half_extents`` (m, 3))."""
    from plausible.pipeline.geometry.box_overlap import penetration_depth

    out = np.array(scene, dtype=np.float64, copy=True)
    for i in others:
        if penetration_depth(out[j], half_extents[j], out[i], half_extents[i]) > LIFT_DEPTH_M:
            oa = world_aabb_half_extents(half_extents[i], quat_to_matrix(out[i, 3:7]))
            aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
            out[j, 2] = out[i, 2] + oa[2] + aabb[2] + clearance_m
    return out


def lift_onto(states: np.ndarray, half_extents: np.ndarray, j: int, clearance_m: float = 0.002) -> np.ndarray:
    """Lift every object whose box overlaps object ``j``'s to rest above it (the scene (m, 7), copied)."""
    out = np.array(states, dtype=np.float64, copy=True)
    aj = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
    for i in range(len(out)):
        if i == j:
            continue
        ai = world_aabb_half_extents(half_extents[i], quat_to_matrix(out[i, 3:7]))
        if np.all(np.abs(out[i, :3] - out[j, :3]) < ai + aj):
            out[i, 2] = out[j, 2] + aj[2] + ai[2] + clearance_m
    return out


def propose_scene(evidence: SceneEvidence, rng: np.random.Generator, config: ProposalConfig) -> np.ndarray:
    """An initial scene hypothesis (m, 7): objects placed one by one, in random order, each on
    observed points the ones before it leave unexplained (``config.explain_tol_m``), by
    :func:`place_object`."""
    half = evidence.half_extents
    states = np.zeros((len(half), 7))
    placed: list[int] = []
    for j in rng.permutation(len(half)):
        free = ~explained(evidence.points, states[placed], half[placed], config.explain_tol_m)
        states[j], hidden = place_object(evidence, j, states, placed, free, rng, config)
        placed.append(int(j))
        if hidden:
            states[placed] = lift_onto(states[placed], half[placed], len(placed) - 1)
    return states


def perturb_scene(
    state: np.ndarray,
    evidence: SceneEvidence,
    rng: np.random.Generator,
    config: ProposalConfig,
    sigma_pos_m: float,
    sigma_rot_rad: float,
) -> np.ndarray:
    """Move a scene hypothesis (m, 7): with ``config.swap_prob`` two objects swap places
    (:func:`plausible.pipeline.pose.swaps.random_swap`);
    otherwise each object moves with ``config.move_fraction`` (at least one does) by
    :func:`move_object`, the diffusion with these sigmas (m, rad)."""
    state = np.asarray(state, dtype=np.float64)
    m = len(state)
    if m >= 2 and rng.random() < config.swap_prob:
        return swaps.random_swap(state, evidence.half_extents, rng)
    move = rng.random(m) < config.move_fraction
    if not move.any():
        move[rng.integers(0, m)] = True
    out = state.copy()
    for j in np.flatnonzero(move):
        out = move_object(out, j, evidence, rng, config, (sigma_pos_m, sigma_rot_rad))
    return out


def move_object(
    scene: np.ndarray,
    j: int,
    evidence: SceneEvidence,
    rng: np.random.Generator,
    config: ProposalConfig,
    sigmas: tuple[float, float],
) -> np.ndarray:
    """The scene (m, 7) with object ``j`` re-placed (``config.jump_prob``, :func:`place_object`),
    flipped onto another resting rotation (``flip_prob``), turned a quarter about the vertical
    (``turn_prob``) or diffused by ``sigmas`` (m, rad); ``scene`` itself is changed but for a
    re-placement of a hidden support, which returns a lifted copy."""
    u = rng.random()
    if u < config.jump_prob:
        others = [i for i in range(len(scene)) if i != j]
        free = ~explained(evidence.points, scene[others], evidence.half_extents[others], config.explain_tol_m)
        scene[j], hidden = place_object(evidence, j, scene, others, free, rng, config)
        return lift_onto(scene, evidence.half_extents, j) if hidden else scene
    if u < config.jump_prob + config.flip_prob:
        scene[j, 3:7] = random_resting_rotation(rng, config.tilt_prob, evidence.rests_of(j))
        aabb = world_aabb_half_extents(evidence.half_extents[j], quat_to_matrix(scene[j, 3:7]))
        scene[j, 2] = max(scene[j, 2], aabb[2] + CLEARANCE_M)
    elif u < config.jump_prob + config.flip_prob + config.turn_prob:
        scene[j, 3:7] = quarter_turn(scene[j, 3:7], 1.0 if rng.random() < 0.5 else -1.0)
    else:
        scene[j, :3] += rng.normal(0.0, sigmas[0], 3)
        dq = rotvec_to_quat(rng.normal(0.0, sigmas[1], 3))
        scene[j, 3:7] = quat_normalize(quat_multiply(dq, scene[j, 3:7]))
    return scene
