"""The support tree: a search over which object stands where, built from the support up.

Local moves (the sweeps, exchanges and tip-overs) fix an estimate wrong in one object or two.
When three or four boxes are permuted together, or a top box sits on the wrong base, no chain of
single-object moves that each improve the score reaches the truth. The support tree searches the
assignments themselves, as PERCH and PhysimGlobalPose do: a scene is built one object at a time,

- the root is the empty scene: every object parked (:mod:`plausible.pipeline.pose.parking`);
- a child places one more object (any of those not placed yet) where the evidence says it could
  stand given the objects already placed: on its best-matching planar patches that they leave
  free, at its fitted hypotheses, and by the filter's placement move on the observed points they
  leave unexplained (:func:`child_scenes`). A placement over a placed object starts above it, so
  the objects on the table come first and what stands on them after, and a hidden-support
  placement lifts what it ends up under;
- each child is scored by the likelihood of the whole image as placed (a top box may come before
  what holds it up), the complete scenes of the last level physically projected
  (``SupportTreeConfig.project_partial``: every child projected, its parent's objects held): the
  parked objects draw nothing, so the pixels of the objects still to place cost the outlier's rate
  in every child of a level alike, and children of one level compare by how well they explain what
  they cover;
- each level keeps the ``SupportTreeConfig.beam`` best distinct children (:func:`distinct_best`:
  the same objects at the same places, reached in another order, are one), none more than
  ``SupportTreeConfig.margin`` below the level's best.

After the last level the beam holds complete scenes: the best one is the search's estimate when
it beats what came before, and all of them are the starts (``StagedSearch.starts``) the filter
takes into its initial particles: the filter, the pattern search and the sweeps then refine
inside an assignment.

Frames: world z up, the support plane at z = 0; states (m, 7) are (x, y, z, qw, qx, qy, qz), m.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.geometry.box_overlap import box_corners
from plausible.pipeline.geometry.transforms import quat_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import proposals, refinement
from plausible.pipeline.pose.config import ProposalConfig, SupportTreeConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.hypotheses import Hypotheses
from plausible.pipeline.pose.parking import is_parked, parked_pose
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.seeding import Stream


def empty_scene(half_extents: np.ndarray) -> np.ndarray:
    """(m, 7) the tree's root: every object parked (``half_extents`` (m, 3), m)."""
    return np.stack([parked_pose(j, h) for j, h in enumerate(np.asarray(half_extents, np.float64))])


def same_placement(a: np.ndarray, b: np.ndarray, half_extents: np.ndarray, tol_m: float) -> bool:
    """Whether partial scenes ``a`` and ``b`` (m, 7) place the same boxes at the same places: the same
    objects parked, and for each placed object of ``a`` one of ``b``'s placed objects of the same size
    whose box corners are within ``tol_m`` of its own (each corner to the nearest; a box turned onto
    one of its symmetries is the same box). Objects of one size are interchangeable."""
    pa, pb = ~is_parked(a), ~is_parked(b)
    if pa.sum() != pb.sum():
        return False
    used = np.zeros(len(b), bool)
    for i in np.flatnonzero(pa):
        ca = box_corners(a[i], half_extents[i])
        match = None
        for k in np.flatnonzero(pb & ~used):
            if not np.allclose(np.sort(half_extents[k]), np.sort(half_extents[i]), atol=1e-3):
                continue
            cb = box_corners(b[k], half_extents[k])
            if np.linalg.norm(ca[:, None] - cb[None], axis=2).min(axis=1).max() < tol_m:
                match = k
                break
        if match is None:
            return False
        used[match] = True
    return True


def distinct_best(
    states: np.ndarray, loglik: np.ndarray, half_extents: np.ndarray, keep: int, tol_m: float, margin: float
) -> np.ndarray:
    """Indices of the ``keep`` best-scoring scenes of ``states`` (n, m, 7) that are not the same
    placement (:func:`same_placement`) as a better one kept, none more than ``margin`` below the best."""
    out: list[int] = []
    order = np.argsort(-np.asarray(loglik), kind="stable")
    if not len(order) or not np.isfinite(loglik[order[0]]):
        return np.zeros(0, dtype=int)
    floor = loglik[order[0]] - margin
    for k in order:
        if len(out) >= keep or not np.isfinite(loglik[k]) or loglik[k] < floor:
            break
        if not any(same_placement(states[k], states[i], half_extents, tol_m) for i in out):
            out.append(int(k))
    return np.array(out, dtype=int)


SUPPORT_GAP_M = 0.015  # a placed object whose bottom is this far above the table needs a support ...
SUPPORT_FIT = (0.012, 0.15)  # ... which an object fills when its height is within the larger of this (m) and
#                              this share of the gap
FILL_TOL_M = 0.008  # a gap under a floating object can still be filled by a parked object at most this taller


def _yaw(R: np.ndarray) -> float:
    """The turn (rad) about the vertical of the body axis nearest horizontal."""
    a = int(np.argmin(np.abs(R[2, :])))
    return float(np.arctan2(R[1, a], R[0, a]))


def box_surface(half_extent: np.ndarray, spacing_m: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """A grid of points (n, 3) over a box's six faces, about ``spacing_m`` apart, and their outward
    normals (n, 3) (box frame, m; ``half_extent`` (3,))."""
    pts, nrm = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        gu = np.linspace(-half_extent[u], half_extent[u], max(2, int(np.ceil(2 * half_extent[u] / spacing_m)) + 1))
        gv = np.linspace(-half_extent[v], half_extent[v], max(2, int(np.ceil(2 * half_extent[v] / spacing_m)) + 1))
        U, V = np.meshgrid(gu, gv, indexing="ij")
        for sign in (1.0, -1.0):
            p = np.zeros((U.size, 3))
            p[:, u], p[:, v], p[:, axis] = U.ravel(), V.ravel(), sign * half_extent[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    return np.concatenate(pts), np.concatenate(nrm)


def fitted_on_table(
    points: np.ndarray, half_extent: np.ndarray, rotations: np.ndarray, centre_xy: np.ndarray, camera_world
) -> list[np.ndarray]:
    """Poses (7,) of a box resting on the table in each of ``rotations`` (r, 3, 3), started at
    ``centre_xy`` (2,), each moved in (x, y, yaw) so its camera-facing surface meets ``points`` (k, 3)
    (:func:`plausible.pipeline.pose.hypotheses.planar_icp`; world frame, m)."""
    from scipy.spatial import cKDTree

    from plausible.pipeline.geometry.transforms import matrix_to_quat
    from plausible.pipeline.pose import hypotheses
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    if len(points) < 8 or len(rotations) == 0 or camera_world is None:
        return []
    surface, normals = box_surface(half_extent)
    model = hypotheses.ModelSamples(surface, normals, np.asarray(rotations))
    z = np.array([world_aabb_half_extents(half_extent, R)[2] for R in rotations])
    t = np.column_stack([np.repeat(centre_xy[None], len(rotations), axis=0), z])
    R, t = hypotheses.planar_icp(
        cKDTree(points), points, rotations, t, model, np.asarray(camera_world), hypotheses.HypothesisConfig()
    )
    return [np.concatenate([t_k, matrix_to_quat(R_k)]) for R_k, t_k in zip(R, t)]


def rest_rotations(evidence: SceneEvidence, j: int) -> np.ndarray:
    """(r, 3, 3) the rotations object ``j`` rests in: a box's six faces down, or its stable rests."""
    from plausible.pipeline.geometry import box_faces

    rests = evidence.rests_of(j)
    return box_faces.face_down_rotations() if rests is None else np.asarray(rests[0], np.float64)


def fits_gap(height_m: float, gap_m: float) -> bool:
    """Whether an object standing ``height_m`` tall fills a gap of ``gap_m`` (within :data:`SUPPORT_FIT`)."""
    return abs(height_m - gap_m) <= max(SUPPORT_FIT[0], SUPPORT_FIT[1] * gap_m)


def support_placements(
    scene: np.ndarray, j: int, evidence: SceneEvidence, free: np.ndarray, placed: list[int]
) -> list[np.ndarray]:
    """Poses (7,) that put object ``j`` on the table under each placed object whose bottom floats more
    than :data:`SUPPORT_GAP_M` above it, resting on a face (a box) or a stable rotation whose height
    fills the gap (:data:`SUPPORT_FIT`), turned as the floating object is and a quarter more, centred
    under it and under the free points below its bottom near it: the hidden support a partial scene
    placed as seen asks for (``free`` (k,) bool: the observed points no placed object explains)."""
    from plausible.pipeline.geometry.transforms import matrix_to_quat
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    half = evidence.half_extents
    rotations = rest_rotations(evidence, j)
    out = []
    for k in placed:
        Rk = quat_to_matrix(scene[k, 3:7])
        gap = scene[k, 2] - world_aabb_half_extents(half[k], Rk)[2]
        if gap < SUPPORT_GAP_M:
            continue
        centres = [scene[k, :2]]
        near = (
            free
            & (evidence.points[:, 2] < gap)
            & (
                np.linalg.norm(evidence.points[:, :2] - scene[k, :2], axis=1)
                < np.linalg.norm(half[k]) + np.linalg.norm(half[j])
            )
        )
        if np.count_nonzero(near) >= 8:
            centres.append(evidence.points[near, :2].mean(axis=0))
        fits = [R for R in rotations if fits_gap(2.0 * world_aabb_half_extents(half[j], R)[2], gap)]
        starts = [
            rpy_to_matrix(np.array([0.0, 0.0, _yaw(Rk) + turn])) @ R
            for R in fits
            for turn in (0.0, 0.25 * np.pi, 0.5 * np.pi, 0.75 * np.pi)
        ]
        for c in centres:
            for R in starts[::2]:  # as the floating object is turned, and a quarter more
                height = 2.0 * world_aabb_half_extents(half[j], R)[2]
                out.append(np.concatenate([[c[0], c[1], 0.5 * height], matrix_to_quat(R)]))
        if np.count_nonzero(near) >= 8 and starts:  # and fitted to the free points under it
            out += fitted_on_table(evidence.points[near], half[j], np.array(starts), centres[-1], evidence.camera_world)
    return out


def child_scenes(
    scene: np.ndarray,
    j: int,
    evidence: SceneEvidence,
    rng: np.random.Generator,
    proposal_config: ProposalConfig,
    placements: int,
    hyps: Hypotheses | None = None,
) -> list[np.ndarray]:
    """The partial scenes (each (m, 7)) that place object ``j`` of ``scene`` (parked there) given its
    placed objects: on its best-matching free patches (:func:`plausible.pipeline.pose.refinement.patch_candidates`),
    at each of its fitted hypotheses no placed object stands at, under each placed object that floats
    (:func:`support_placements`: a hidden support), and by ``placements`` placement moves
    (:func:`plausible.pipeline.pose.proposals.place_object`) on the points the placed objects leave
    unexplained; a hidden-support placement lifts what it ends up under (:func:`proposals.lift_onto`).
    A box is laid flat on its nearest face; a child with two boxes deep in each other, or one no
    completion could hold up (:func:`unsupportable`), is left out."""
    half = evidence.half_extents
    placed = [int(i) for i in np.flatnonzero(~is_parked(scene)) if i != j]
    out = []
    if evidence.patches is not None and evidence.matches is not None:
        out += refinement.patch_candidates(scene, j, half, evidence.patches, evidence.matches[j], rng)
        out = [proposals.lift_over(c, half, j, placed) for c in out]
    if hyps is not None:
        for x in hyps.states[j]:
            if all(np.linalg.norm(x[:2] - scene[i, :2]) > 0.03 for i in placed):
                cand = scene.copy()
                cand[j] = x
                out.append(proposals.lift_over(cand, half, j, placed))
    free = ~proposals.explained(evidence.points, scene[placed], half[placed], proposal_config.explain_tol_m)
    for pose in support_placements(scene, j, evidence, free, placed):
        cand = scene.copy()
        cand[j] = pose
        out.append(cand)
    for _ in range(placements):
        cand = scene.copy()
        cand[j], hidden = proposals.place_object(evidence, j, scene, placed, free, rng, proposal_config)
        out.append(proposals.lift_onto(cand, half, j) if hidden else cand)
    if evidence.rests_of(j) is None:
        out = [_laid_flat(c, j, half[j]) for c in out]
    return [c for c in out if not _interpenetrating(c, scene, half) and not unsupportable(c, evidence)]


def _laid_flat(scene: np.ndarray, j: int, half_j: np.ndarray) -> np.ndarray:
    """``scene`` with box ``j`` turned onto its nearest face (:func:`plausible.pipeline.pose.refinement.rest_flat`),
    its bottom kept (on the table when it was within :data:`SUPPORT_GAP_M` of it): a partial scene is
    scored as placed, and a tilted box stands only against what is not placed yet."""
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    out = scene.copy()
    bottom = scene[j, 2] - world_aabb_half_extents(half_j, quat_to_matrix(scene[j, 3:7]))[2]
    out[j, 3:7] = refinement.rest_flat(scene[j, 3:7])
    z = world_aabb_half_extents(half_j, quat_to_matrix(out[j, 3:7]))[2]
    out[j, 2] = (bottom if bottom > SUPPORT_GAP_M else 0.0) + z + proposals.CLEARANCE_M
    return out


def rest_heights(evidence: SceneEvidence, j: int) -> np.ndarray:
    """(r,) the heights (m) object ``j`` stands to in each of its :func:`rest_rotations`."""
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    h = evidence.half_extents[j]
    return np.array([2.0 * world_aabb_half_extents(h, R)[2] for R in rest_rotations(evidence, j)])


def unsupportable(scene: np.ndarray, evidence: SceneEvidence) -> bool:
    """Whether a partial scene (m, 7) can no longer be completed to one that stands: a placed object
    floats (its bottom more than :data:`SUPPORT_GAP_M` above the table), no placed object under its
    footprint holds it up (a top within ``SUPPORT_FIT[0]`` of its bottom), and the parked objects
    cannot fill the gap under it (to the highest placed top under it, else the table;
    :func:`fillable`). The bound that prunes a box put under a floating one it does not reach: no
    completion of the scene can hold that one up."""
    from plausible.pipeline.geometry.box_overlap import footprint_overlap_m
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    half = evidence.half_extents
    parked = is_parked(scene)
    placed = np.flatnonzero(~parked)
    heights = [rest_heights(evidence, int(p)) for p in np.flatnonzero(parked)]
    z = {int(i): world_aabb_half_extents(half[i], quat_to_matrix(scene[i, 3:7]))[2] for i in placed}
    for b in placed:
        bottom = scene[b, 2] - z[b]
        if bottom < SUPPORT_GAP_M:
            continue
        tops = [
            scene[a, 2] + z[a]
            for a in placed
            if a != b
            and scene[a, 2] + z[a] < bottom + SUPPORT_FIT[0]
            and footprint_overlap_m(scene[a], half[a], scene[b], half[b]) > 0.01
        ]
        if any(abs(bottom - t) <= SUPPORT_FIT[0] for t in tops):
            continue
        if not fillable(bottom - max(tops, default=0.0), heights):
            return True
    return False


def fillable(gap_m: float, heights: list[np.ndarray]) -> bool:
    """Whether a gap of ``gap_m`` under a floating object can be filled by the parked objects of rest
    ``heights`` (one (r,) array each, m): one of them stands to it (within :data:`SUPPORT_FIT`), or
    there are two or more and one stands lower than it (plus :data:`FILL_TOL_M`; another may go on it)."""
    if any(fits_gap(float(x), gap_m) for h in heights for x in h):
        return True
    return len(heights) >= 2 and min(h.min() for h in heights) <= gap_m + FILL_TOL_M


def _interpenetrating(scene: np.ndarray, parent: np.ndarray, half_extents: np.ndarray) -> bool:
    """Whether a placed box of ``scene`` (m, 7) that moved from ``parent`` (the partial scene it was
    made from, whose boxes passed this test) is more than ``proposals.LIFT_DEPTH_M`` deep in another
    placed box (a partial scene scored as placed would otherwise explain the depth with boxes the
    projection must then push apart)."""
    from plausible.pipeline.geometry.box_overlap import penetration_depth

    idx = np.flatnonzero(~is_parked(scene))
    moved = set(np.flatnonzero(np.any(scene != parent, axis=1)).tolist())
    return any(
        penetration_depth(scene[a], half_extents[a], scene[b], half_extents[b]) > proposals.LIFT_DEPTH_M
        for n, a in enumerate(idx)
        for b in idx[n + 1 :]
        if a in moved or b in moved
    )


class SupportTree:
    """The support tree (see the module's docstring): a stage of the search
    (:class:`plausible.pipeline.pose.search.Stage`), phase ``assignment``; one level per round.

    Parameters
    ----------
    evidence : SceneEvidence
    config : SupportTreeConfig
    proposals : ProposalConfig
        How its placement moves draw.
    seed : numpy.random.SeedSequence
        The image's seed: object ``j``'s placements in node ``b`` of level ``t`` draw from stream
        ``(TREE, t, b, j)``.
    hyps : Hypotheses, optional
        Each object is also tried at each of its fitted poses.
    """

    name = "assignment"
    text = "support tree: which object stands where, from the table up"  # what the phase log says
    sigmas = (0.0, 0.0)

    def __init__(
        self,
        evidence: SceneEvidence,
        config: SupportTreeConfig,
        proposals_config: ProposalConfig,
        seed,
        hyps: Hypotheses | None = None,
    ):
        self.evidence, self.config, self.proposal_config, self.seed, self.hyps = (
            evidence,
            config,
            proposals_config,
            seed,
            hyps,
        )
        self.m = len(evidence.half_extents)
        self.beam = np.zeros((0, self.m, 7))
        self.beam_loglik = np.zeros(0)
        self.level = self.m  # done until it begins
        self._parents = np.zeros((0, self.m, 7))
        self._children = np.zeros((0, self.m, 7))

    def begin(self, search) -> None:
        """Start from the empty scene; the search takes the last level's scenes as its ``starts``."""
        self.search = search
        self.beam = empty_scene(self.evidence.half_extents)[None]
        self.beam_loglik = np.zeros(1)
        self.level = 0 if self.config.beam > 0 else self.m
        self._expand()

    @property
    def done(self) -> bool:
        """True once every object is placed, or when no child of the beam is left to score."""
        return self.level >= self.m or len(self._children) == 0

    @property
    def partial(self) -> bool:
        """True while the round's scenes leave objects parked: they are not estimates."""
        return self.level + 1 < self.m

    def proposals(self) -> np.ndarray:
        """The children (c, m, 7) of every scene of the beam, object after object."""
        return self._children

    def _expand(self) -> None:
        """The children of the beam's scenes (:func:`child_scenes`), and each one's parent."""
        children, parents = [], []
        for b, node in enumerate(self.beam if self.level < self.m else []):
            for j in np.flatnonzero(is_parked(node)):
                rng = seeding.stream(self.seed, Stream.TREE, self.level, b, int(j))
                kids = child_scenes(
                    node, int(j), self.evidence, rng, self.proposal_config, self.config.placements, self.hyps
                )
                children += kids
                parents += [node] * len(kids)
        self._parents = np.array(parents).reshape(-1, self.m, 7)
        self._children = np.array(children).reshape(-1, self.m, 7)

    def move_request(self) -> dict | None:
        """Partial scenes: unprojected (``project`` False), or with ``SupportTreeConfig.project_partial``
        each child's ``bases``, its parent, whose placed objects its projection holds still. The last
        level's complete scenes: projected whole (None), or held on their parents' when those were."""
        if self.config.project_partial:
            return {"bases": self._parents}
        return {"project": False} if self.partial else None

    def update(self, scores: ShardResult) -> None:
        """Keep the level's best distinct children (:func:`distinct_best`) as the next beam; after the
        last level, hand them to the search as its ``starts``."""
        states = np.asarray(scores.best_states, np.float64)
        loglik = np.asarray(scores.best_loglik, np.float64)
        cfg = self.config
        keep = distinct_best(states, loglik, self.evidence.half_extents, cfg.beam, cfg.distinct_m, cfg.margin)
        self.beam, self.beam_loglik = states[keep], loglik[keep]
        self.level += 1
        if self.level >= self.m:
            self.search.starts = self.beam.copy()
        self._expand()
