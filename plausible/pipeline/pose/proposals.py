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
  place is another deep optimum);
- *diffusion*: the annealed Gaussian of :mod:`plausible.pipeline.pose.diffusion`.

A placement may also come from the planar patches of the observed surface
(:mod:`plausible.pipeline.pose.segments`, ``segment_prob``): the object lying with one of its
faces on a patch of about that face's size, oriented by the patch's sides, preferring patches
the particle's other objects do not yet explain. Drawn per particle, these try different
assignments of models to what the depth shows.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import (
    matrix_to_quat,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    rotvec_to_quat,
)
from plausible.pipeline.pose import segments
from plausible.pipeline.pose.initialization import face_down_rotations, world_aabb_half_extents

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


def quarter_turn(q: np.ndarray, sign: float) -> np.ndarray:
    """``q`` (w, x, y, z) turned by ``sign`` x 90 degrees about the world vertical."""
    dq = np.array([np.cos(np.pi / 4), 0.0, 0.0, sign * np.sin(np.pi / 4)])
    return quat_normalize(quat_multiply(dq, q))


def place_object(
    points: np.ndarray,
    free: np.ndarray,
    half_extent: np.ndarray,
    others: np.ndarray,
    others_half: np.ndarray,
    rng: np.random.Generator,
    hidden_prob: float,
    xy_jitter_m: float = 0.01,
    clearance_m: float = 0.002,
    tilt_prob: float = 0.0,
    surface_prob: float = 0.0,
    camera_world: np.ndarray | None = None,
    patches: segments.FacePatches | None = None,
    matches: tuple[np.ndarray, np.ndarray] | None = None,
    segment_prob: float = 0.0,
    rests: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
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
    surface_prob : float
        Probability of a start aligned with the free points around the anchor
        (:func:`surface_aligned_pose`), when it is not a hidden placement.
    camera_world : (3,) float64, optional
        Camera centre, for the surface-aligned start.
    patches, matches, segment_prob :
        With ``segment_prob``, a placement on a matching planar patch (:func:`segment_pose`),
        when it is not a hidden placement and the object has matches.
    rests : ((n, 3, 3), (n,)) float64, optional
        The object's stable resting rotations and their probabilities (a shape that is not a
        box); None: its box's faces.

    Returns
    -------
    pose : (7,) float64
        Pose (x, y, z, qw, qx, qy, qz).
    hidden : bool
        True for a hidden-support placement: what it overlaps belongs on top of it (:func:`lift_onto`).
    """
    candidates = np.flatnonzero(free)
    hidden = len(candidates) == 0 or rng.random() < hidden_prob
    if not hidden and patches is not None and matches is not None and rng.random() < segment_prob:
        pose = segment_pose(patches, matches, half_extent, others, others_half, rng)
        if pose is not None:
            return pose, False
    q = random_resting_rotation(rng, 0.0 if hidden else tilt_prob, rests)
    aabb = world_aabb_half_extents(half_extent, quat_to_matrix(q))
    if hidden or len(candidates) == 0:
        candidates = np.arange(len(points))
    anchor = points[candidates[rng.integers(0, len(candidates))]]
    if hidden and len(others) and rng.random() < 0.5:
        # a hidden support most likely sits under the middle of what it supports
        anchor = np.array(others[rng.integers(0, len(others)), :3])
    if not hidden and rng.random() < surface_prob:
        pts = points[candidates]
        near = pts[np.linalg.norm(pts - anchor, axis=1) < np.max(half_extent)]
        pose = surface_aligned_pose(near, half_extent, camera_world, rng)
        if pose is not None:
            aabb_s = world_aabb_half_extents(half_extent, quat_to_matrix(pose[3:]))
            pose[2] = max(pose[2], aabb_s[2] + clearance_m)
            return _above_others(pose, half_extent, others, others_half, clearance_m), False
    centre = anchor.copy()
    centre[:2] += rng.normal(0.0, xy_jitter_m, 2)
    centre[2] = aabb[2] + clearance_m if hidden else max(anchor[2], aabb[2] + clearance_m)
    if hidden:  # it stays on the table; whatever it overlaps is lifted onto it (lift_onto)
        return np.concatenate([centre, q]), True
    return _above_others(np.concatenate([centre, q]), half_extent, others, others_half, clearance_m), False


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


def object_evidence(
    j: int,
    patches: segments.FacePatches | None,
    matches: list | None,
    segment_prob: float,
    rests: list | None,
) -> dict:
    """The keyword arguments of :func:`place_object` for object ``j`` of a scene, from the
    scene-wide evidence: the patches, object ``j``'s own matches and resting rotations."""
    return {
        "patches": patches,
        "matches": None if matches is None else matches[j],
        "segment_prob": segment_prob,
        "rests": None if rests is None else rests[j],
    }


def propose_scene(
    points: np.ndarray,
    half_extents: np.ndarray,
    rng: np.random.Generator,
    hidden_prob: float,
    explain_tol_m: float = 0.01,
    tilt_prob: float = 0.0,
    surface_prob: float = 0.0,
    camera_world: np.ndarray | None = None,
    patches: segments.FacePatches | None = None,
    matches: list | None = None,
    segment_prob: float = 0.0,
    rests: list | None = None,
) -> np.ndarray:
    """An initial scene hypothesis (m, 7): objects placed one by one, in random order, each on
    observed points the ones before it leave unexplained (``matches``: each object's patch
    matches, see :func:`place_object`)."""
    m = len(half_extents)
    states = np.zeros((m, 7))
    placed: list[int] = []
    for j in rng.permutation(m):
        free = ~explained(points, states[placed], half_extents[placed], explain_tol_m)
        states[j], hidden = place_object(
            points,
            free,
            half_extents[j],
            states[placed],
            half_extents[placed],
            rng,
            hidden_prob,
            tilt_prob=tilt_prob,
            surface_prob=surface_prob,
            camera_world=camera_world,
            **object_evidence(j, patches, matches, segment_prob, rests),
        )
        placed.append(int(j))
        if hidden:
            states[placed] = lift_onto(states[placed], half_extents[placed], len(placed) - 1)
    return states


def perturb_scene(
    state: np.ndarray,
    points: np.ndarray,
    half_extents: np.ndarray,
    rng: np.random.Generator,
    sigma_pos_m: float,
    sigma_rot_rad: float,
    move_fraction: float,
    jump_prob: float,
    flip_prob: float,
    hidden_prob: float,
    explain_tol_m: float = 0.01,
    turn_prob: float = 0.0,
    tilt_prob: float = 0.0,
    swap_prob: float = 0.0,
    surface_prob: float = 0.0,
    camera_world: np.ndarray | None = None,
    patches: segments.FacePatches | None = None,
    matches: list | None = None,
    segment_prob: float = 0.0,
    rests: list | None = None,
) -> np.ndarray:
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
            out[j], hidden = place_object(
                points,
                free,
                half_extents[j],
                out[others],
                half_extents[others],
                rng,
                hidden_prob,
                tilt_prob=tilt_prob,
                surface_prob=surface_prob,
                camera_world=camera_world,
                **object_evidence(j, patches, matches, segment_prob, rests),
            )
            if hidden:
                out = lift_onto(out, half_extents, j)
        elif u < jump_prob + flip_prob:
            out[j, 3:7] = random_resting_rotation(rng, tilt_prob, None if rests is None else rests[j])
            aabb = world_aabb_half_extents(half_extents[j], quat_to_matrix(out[j, 3:7]))
            out[j, 2] = max(out[j, 2], aabb[2] + 0.002)
        elif u < jump_prob + flip_prob + turn_prob:
            out[j, 3:7] = quarter_turn(out[j, 3:7], 1.0 if rng.random() < 0.5 else -1.0)
        else:
            out[j, :3] += rng.normal(0.0, sigma_pos_m, 3)
            dq = rotvec_to_quat(rng.normal(0.0, sigma_rot_rad, 3))
            out[j, 3:7] = quat_normalize(quat_multiply(dq, out[j, 3:7]))
    return out
