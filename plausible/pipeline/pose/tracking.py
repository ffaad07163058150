"""Tracking a scene over consecutive frames: the last frame's estimate is the next frame's prior.

Between two frames of a manipulation sequence most objects stay where they were; one may be
moved (pushed, put down elsewhere, stacked), taken away or put back. So frame t+1 is not
searched from scratch: :class:`SceneTracker` starts from frame t's estimate carried into frame
t+1's world frame and

1. scores it as it is, and with each *suspect* object taken away (:class:`Carry`, phase ``carry``);
2. refines every present object by a short pattern search (a camera pose known to a few
   millimetres, a box nudged: :class:`plausible.pipeline.pose.search.PatternSearch`,
   ``TrackingConfig.refinement``, phase ``refinement``);
3. sweeps the suspect objects (:class:`TrackingSweep`, ``TrackingConfig.sweep``, phase ``sweep``, the rest
   held): their global moves, their removal, and, for objects that are away while the frame
   shows newly unexplained points (:func:`newly_free`), their placements on those points; in a frame
   with nothing to search, the object the depth sees through most (:func:`revisits`) and
   ``TrackingConfig.revisit`` of the other objects instead, in turn from frame to frame, so that
   over the still frames every object gets the global search a single image gives it (what that
   corrects is the estimate, not the scene: no event). A swept object is also tried at every place
   the support tree would give it with the others where they are
   (:func:`plausible.pipeline.pose.support_tree.child_scenes`: its free patches, its fitted
   hypotheses, under an object that floats) and fitted to the clusters of points the others leave
   free (:func:`relocations`); a candidate never changes another object's presence;
4. checks the estimate against what the depth sees (:class:`SeenThroughCheck`, phase ``check``): an
   object the depth sees straight through (:attr:`TrackingConfig.veto_share` of its surface) is
   never the answer: it is relocated or taken away, whichever scores better, even when the
   likelihood preferred it there;
5. scores each change against it undone (:class:`EventMargins`, phase ``events``): the events'
   confidence.

An object is suspect when the new depth sees through its camera-facing surface
(:func:`seen_through_share`): where it was, the camera now sees what is behind it. An object
that is away is *parked* (:mod:`plausible.pipeline.pose.parking`): far outside every camera's view
on the table plane, where physics and rendering leave it alone and the likelihood does not see it.
Events are the differences between two frames' reports (:func:`frame_events`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline import events, seeding
from plausible.pipeline.geometry import camera, checks
from plausible.pipeline.geometry.transforms import matrix_to_pose7, pose7_to_matrix
from plausible.pipeline.pose import proposals, support_tree
from plausible.pipeline.pose.config import ProposalConfig, TrackingConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.parking import is_parked, park
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import PatternSearch, StagedSearch
from plausible.pipeline.pose.sweep import ObjectSweep
from plausible.pipeline.seeding import Stream


def seen_through_share(
    T_cam_obj: np.ndarray,
    samples: list,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    tol_m: float,
    min_samples: int = 20,
) -> np.ndarray:
    """(m,) float: per object, the share of its camera-facing surface samples over which the depth
    image reads more than ``tol_m`` farther (the camera sees through where the object is said to be);
    NaN where fewer than ``min_samples`` of them fall on readings.

    Parameters
    ----------
    T_cam_obj : (m, 4, 4) float64
        The objects' poses in the camera frame (m).
    samples : list of ((k, 3), (k, 3)) float64
        Per object, points on its surface and their outward normals, in its own frame (m).
    depth_m : (h, w) float, m, 0 = no reading
    intr : Intrinsics
    tol_m : float
    """
    T = checks.poses("T_cam_obj", T_cam_obj)
    out = np.full(len(T), np.nan)
    h, w = depth_m.shape
    for j, (pts, nrm) in enumerate(samples):
        p = pts @ T[j, :3, :3].T + T[j, :3, 3]
        n = nrm @ T[j, :3, :3].T
        front = (np.einsum("ij,ij->i", n, -p) > 0) & (p[:, 2] > 0.05)
        if front.sum() < min_samples:
            continue
        uv = np.round(camera.project(p[front], intr)).astype(np.int64)
        inb = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        z_obs = np.zeros(len(uv))
        z_obs[inb] = depth_m[uv[inb, 1], uv[inb, 0]]
        read = z_obs > 0
        if read.sum() < min_samples:
            continue
        out[j] = float(np.mean(z_obs[read] > p[front][read, 2] + tol_m))
    return out


def moved_objects(before: np.ndarray, after: np.ndarray, symmetries: list, rule: events.MovedRule) -> np.ndarray:
    """(m,) bool: objects present in both states (m, 7) that moved by ``rule``
    (:func:`plausible.pipeline.events.is_moved`, up to their ``symmetries``: per object (s, 3, 3))."""
    b, a = np.asarray(before, np.float64), np.asarray(after, np.float64)
    both = ~is_parked(b) & ~is_parked(a)
    out = np.zeros(len(a), bool)
    for j in np.flatnonzero(both):
        out[j] = events.is_moved(pose7_to_matrix(b[j]), pose7_to_matrix(a[j]), symmetries[j], rule)
    return out


def frame_events(
    before: np.ndarray | None,
    after: np.ndarray,
    symmetries: list,
    config: TrackingConfig,
    searched: np.ndarray | None = None,
) -> list[str]:
    """Per object, what happened between two frames' reported states (m, 7), both in the later frame's
    world: ``added`` (parked before, present now), ``removed``, ``moved`` (:func:`moved_objects`) or
    ``none``; all ``none`` for a first frame (``before`` None).

    ``searched`` (m,) bool, optional: the objects the tracker searched globally (its suspects and the
    objects it looked for); only they can have moved: the others were only refined, and what the
    refinement corrects is the estimate, not the scene."""
    if before is None:
        return [events.NONE] * len(after)
    was, now = ~is_parked(before), ~is_parked(after)
    moved = moved_objects(before, after, symmetries, config.moved)
    if searched is not None:
        moved &= np.asarray(searched, bool)
    out = []
    for j in range(len(after)):
        if was[j] and not now[j]:
            out.append("removed")
        elif now[j] and not was[j]:
            out.append("added")
        else:
            out.append("moved" if moved[j] else events.NONE)
    return out


@dataclass(frozen=True)
class FramePrior:
    """What a frame hands the next one (world frame of that frame, m).

    Attributes
    ----------
    states_world : (m, 7) float64
        The frame's reported scene; parked objects were away.
    T_world_cam : (4, 4) float64
        The frame's camera pose in its world frame.
    extrinsics_given : bool
        The frame's world frame came from its given ``cam_R_w2c``/``cam_t_w2c`` (shared by the frames of
        the scene); else from its own support plane (the camera then held still between frames).
    unexplained : int
        Observed points above the table its estimate left unexplained.
    free_points : (k, 3) float64, optional
        Those points themselves (world frame of the frame, m): what the next frame's newly unexplained
        points are told apart from (:func:`newly_free`); None when not known (a resumed run).
    """

    states_world: np.ndarray
    T_world_cam: np.ndarray
    extrinsics_given: bool
    unexplained: int
    free_points: np.ndarray | None = None


def unexplained(points: np.ndarray, state: np.ndarray, half_extents: np.ndarray, tol_m: float) -> np.ndarray:
    """(k,) bool: the observed points (k, 3) no present object of ``state`` (m, 7) explains (within ``tol_m``)."""
    present = ~is_parked(state)
    return ~proposals.explained(points, state[present], np.asarray(half_extents)[present], tol_m)


NEW_POINT_M = 0.015  # an unexplained point farther than this from every one of the last frame's is new


def carry_points(prior: FramePrior, T_world_cam: np.ndarray, extrinsics_given: bool) -> np.ndarray | None:
    """(k, 3) the prior's unexplained points in the next frame's world frame, as :func:`carry` moves its scene
    (None when the prior has none)."""
    if prior.free_points is None:
        return None
    p = np.asarray(prior.free_points, np.float64)
    if prior.extrinsics_given and extrinsics_given:
        return p
    M = np.asarray(T_world_cam, np.float64) @ np.linalg.inv(prior.T_world_cam)
    return p @ M[:3, :3].T + M[:3, 3]


def newly_free(points: np.ndarray, free: np.ndarray, before: np.ndarray | None) -> np.ndarray:
    """(k,) bool: the ``free`` (k,) points of ``points`` (k, 3) farther than :data:`NEW_POINT_M` from every
    point unexplained in the last frame (``before`` (j, 3), carried: :func:`carry_points`): what came into
    view since, where an object may have been added (an unlisted object that stood there is no news). All
    of ``free`` when ``before`` is None."""
    free = np.asarray(free, bool)
    if before is None or len(before) == 0:
        return free.copy()
    from scipy.spatial import cKDTree

    out = free.copy()
    idx = np.flatnonzero(free)
    if len(idx):
        d, _ = cKDTree(np.asarray(before, np.float64)).query(points[idx], distance_upper_bound=NEW_POINT_M)
        out[idx] = ~np.isfinite(d)
    return out


def carry(prior: FramePrior, T_world_cam: np.ndarray, extrinsics_given: bool) -> np.ndarray:
    """(m, 7) the prior's scene in the next frame's world frame: unchanged when both frames have the scene's
    given world frame, else moved with the camera held still (``x_world' = T_world'_cam T_cam_world x_world``).
    Parked objects stay parked."""
    s = np.array(prior.states_world, dtype=np.float64)
    if prior.extrinsics_given and extrinsics_given:
        return s
    M = np.asarray(T_world_cam, np.float64) @ np.linalg.inv(prior.T_world_cam)
    away = is_parked(s)
    out = matrix_to_pose7(M @ pose7_to_matrix(s))
    out[away] = s[away]
    return out


class Carry:
    """The first stage of a tracked frame (phase ``carry``): the carried scene as it is, and with each
    suspect taken away (parked), scored in one round."""

    name = "carry"
    text = "tracked: the last frame's scene, and each suspect taken away"
    sigmas = (0.0, 0.0)

    def __init__(self, prior: np.ndarray, suspects: list[int], half_extents: np.ndarray):
        self.prior, self.suspects, self.half_extents = prior, suspects, half_extents
        self.done = False

    def begin(self, search) -> None:
        """Nothing to start from: the carried scene is given."""

    def proposals(self) -> np.ndarray:
        """(1 + s, m, 7) the carried scene, then with each suspect parked."""
        return np.stack([self.prior] + [park(self.prior, j, self.half_extents) for j in self.suspects])

    def move_request(self) -> None:
        """Only projected and scored."""
        return None

    def update(self, scores: ShardResult) -> None:
        """One round: done."""
        self.done = True


class SeenThroughCheck:
    """The last stage of a tracked frame (phase ``check``): no object stands where the depth sees through it.

    It takes the search's best scene; each present object seen through on more than ``veto_share`` of
    its surface (``shares_of``) is vetoed, and the round scores the scene with each vetoed object
    taken away (parked) and at each of its relocations (:func:`support_tree.child_scenes` with it
    parked), and with all of them taken away. The best scored scene in which no present object is seen
    through beyond ``veto_share`` becomes the estimate, even when it scores below the vetoed one: the
    likelihood is a model of the sensor, the see-through is what the sensor says."""

    name = "check"
    text = "tracked: no object where the depth sees through it"
    sigmas = (0.0, 0.0)

    def __init__(
        self, shares_of, veto_share: float, evidence: SceneEvidence, proposals_cfg: ProposalConfig, seed, hyps
    ):
        self.shares_of, self.veto_share = shares_of, float(veto_share)
        self.evidence, self.proposal_config, self.seed, self.hyps = evidence, proposals_cfg, seed, hyps
        self.done, self.vetoed, self.search = True, [], None

    def vetoed_in(self, state: np.ndarray) -> list[int]:
        """The present objects of ``state`` (m, 7) seen through on more than ``veto_share`` of their surface."""
        shares = np.nan_to_num(np.asarray(self.shares_of(state), np.float64), nan=0.0)
        return [int(j) for j in np.flatnonzero((shares > self.veto_share) & ~is_parked(state))]

    def begin(self, search) -> None:
        """Check ``search``'s best scene; nothing to do when no object in it is seen through."""
        self.search = search
        self.vetoed = [] if search.best_state is None else self.vetoed_in(search.best_state)
        self.done = not self.vetoed

    def proposals(self) -> np.ndarray:
        """(c, m, 7) the best scene with each vetoed object taken away or relocated, and with all taken away."""
        best, half = self.search.best_state, self.evidence.half_extents
        out = []
        for j in self.vetoed:
            away = park(best, j, half)
            rng = seeding.stream(self.seed, Stream.TRACKING, j)
            out += [away] + support_tree.child_scenes(away, j, self.evidence, rng, self.proposal_config, 2, self.hyps)
        every = best.copy()
        for j in self.vetoed:
            every = park(every, j, half)
        return np.stack(out + [every])

    def move_request(self) -> None:
        """Only projected and scored."""
        return None

    def update(self, scores: ShardResult) -> None:
        """Make the best scene that passes the check the search's estimate (the vetoed one cannot be)."""
        states = np.asarray(scores.best_states, np.float64)
        order = np.argsort(-np.asarray(scores.best_loglik, np.float64))
        for k in order:
            if not self.vetoed_in(states[k]):
                s = self.search
                s.best_state, s.best_loglik = states[k].copy(), float(scores.best_loglik[k])
                s.best_settled = bool(scores.best_settled[k])
                break
        self.done = True


class EventMargins:
    """The very last stage of a tracked frame (phase ``events``): how sure each change is.

    For each searched object whose place or presence the estimate changed from the carried scene (more than
    ``moved``'s distance or angle, or taken away, or come back), the estimate is scored with that change
    undone (the object where the last frame had it, or away again); the change's margin is the estimate's
    log-likelihood over that (:attr:`margins`; ``plausible.pipeline.pose.ambiguity.confidence`` makes it
    the rows' ``event_confidence``). An undone change that scores better replaces the estimate (the search's
    best is kept): then it was no change, and its margin is the new estimate's over the change."""

    name = "events"
    text = "tracked: each change scored against it undone"
    sigmas = (0.0, 0.0)

    def __init__(self, prior: np.ndarray, rule: events.MovedRule):
        self.prior, self.rule = prior, rule
        self.changed: list[int] = []
        self.margins = np.full(len(prior), np.nan)
        self.done, self.search = True, None

    def begin(self, search) -> None:
        """The searched objects the estimate changed; nothing to do when none."""
        self.search = search
        self.margins = np.full(len(self.prior), np.nan)  # made here: the stage may arrive read-only (from a Ray task)
        best = search.best_state
        if best is None:
            return
        was, now = ~is_parked(self.prior), ~is_parked(best)
        # a symmetric turn is no event anyway (frame_events): scoring it undone costs one evaluation
        moved = moved_objects(self.prior, best, [np.eye(3)[None]] * len(best), self.rule)
        self.changed = [int(j) for j in np.flatnonzero(search.searched) if was[j] != now[j] or moved[j]]
        self.done = not self.changed

    def proposals(self) -> np.ndarray:
        """(c, m, 7) the estimate with each change undone."""
        out = []
        for j in self.changed:
            undone = np.array(self.search.best_state, dtype=np.float64)
            undone[j] = self.prior[j]
            out.append(undone)
        return np.stack(out)

    def move_request(self) -> None:
        """Only projected and scored."""
        return None

    def update(self, scores: ShardResult) -> None:
        """The margins of the changes over their undoing (after the search took the round's best)."""
        best = self.search.best_loglik
        self.margins[self.changed] = best - np.asarray(scores.best_loglik, np.float64)
        self.done = True


class SceneTracker(StagedSearch):
    """A frame of a sequence estimated from the previous frame's scene (see the module docstring): the
    search ``[carry, refinement of the present objects, sweep of the suspects]``, the drivers'
    :class:`plausible.pipeline.pose.estimator.Estimator`.

    Parameters
    ----------
    prior_state : (m, 7) float64
        The previous frame's scene carried into this frame's world frame (:func:`carry`).
    suspects : (m,) bool
        Present objects this frame's depth sees through (:func:`seen_through_share`).
    look_for_added : bool
        Whether parked objects are looked for (the frame shows more unexplained points than the last).
    evidence : SceneEvidence
        This frame's observed points, the objects' sizes, patches and rests.
    proposals : ProposalConfig
        How the sweep's candidates are drawn (the single images').
    tracking : TrackingConfig
        Its ``refinement`` and ``sweep``, and how many objects a still frame revisits.
    seed : numpy.random.SeedSequence
        The frame's seed.
    hyps : Hypotheses, optional
    turn : int
        Which of the present objects that are not suspect this frame revisits (``tracking.revisit`` of them,
        from this index on, in turn: the frame's index in its sequence).
    shares_of : callable, optional
        ``state (m, 7) -> (m,)`` the share of each object's surface the depth sees through
        (:func:`seen_through_share` in this frame's camera); with it the search ends with
        :class:`SeenThroughCheck`.
    new_points : (k,) bool, optional
        Over ``evidence.points``: the points newly unexplained since the last frame (:func:`newly_free`); an
        object away is looked for only where it explains some of them.
    """

    converged = True  # a tracked frame is a local search: it ends, it does not run out

    def __init__(
        self,
        prior_state: np.ndarray,
        suspects: np.ndarray,
        look_for_added: bool,
        evidence: SceneEvidence,
        proposals: ProposalConfig,
        tracking: TrackingConfig,
        seed,
        hyps=None,
        turn: int = 0,
        shares_of=None,
        new_points=None,
    ):
        self.prior = np.array(prior_state, dtype=np.float64)
        self.evidence, self.tracking, self.seed, self.hyps = evidence, tracking, seed, hyps
        present = ~is_parked(self.prior)
        self.suspects = [int(j) for j in np.flatnonzero(np.asarray(suspects, bool) & present)]
        self.parked = [int(j) for j in np.flatnonzero(~present)] if look_for_added else []
        calm = [int(j) for j in np.flatnonzero(present) if j not in self.suspects]
        still = not (self.suspects or self.parked)  # a still frame has search to spare
        shares = None if shares_of is None else shares_of(self.prior)
        self.revisited = revisits(calm, turn, tracking, shares) if still else []
        order = self.suspects + self.parked + self.revisited
        refine = PatternSearch(tracking.refinement, objects=_present, text="tracked: every present object refined")
        sweeps = [
            TrackingSweep(evidence, tracking.sweep, proposals, seed, hyps=hyps, index=i, objects=order)
            for i in range(tracking.sweep.sweeps)
        ]
        for sweep in sweeps:
            sweep.prior, sweep.new_points = self.prior, new_points
        check = []
        if shares_of is not None:
            check = [SeenThroughCheck(shares_of, tracking.veto_share, evidence, proposals, seed, hyps)]
        self.event_margins = EventMargins(self.prior, tracking.moved)
        stages = [Carry(self.prior, self.suspects, evidence.half_extents), refine] + sweeps + check
        super().__init__(stages + [self.event_margins], len(self.prior))

    @property
    def searched(self) -> np.ndarray:
        """(m,) bool: the objects searched globally (the suspects, the objects away looked for, and the
        objects the final check vetoed)."""
        out = np.zeros(len(self.prior), bool)
        vetoed = [j for st in self.stages if isinstance(st, SeenThroughCheck) for j in st.vetoed]
        out[self.suspects + self.parked + vetoed] = True
        return out

    def present(self) -> np.ndarray:
        """(m,) bool: the objects the estimate has in the scene (not parked; the carried scene's before
        any score)."""
        return ~is_parked(self.prior if self.best_state is None else self.best_state)


def revisits(calm: list[int], turn: int, tracking: TrackingConfig, shares=None) -> list[int]:
    """The objects a still frame sweeps, of its ``calm`` ones (present, not suspect): the one the depth sees
    through most (``shares`` (m,), when one is seen through on more than ``TrackingConfig.doubt_share``:
    an estimate a little off) and ``TrackingConfig.revisit`` others in turn from index ``turn`` (over the
    still frames every object gets the search a single image gets)."""
    out = []
    if shares is not None and calm:
        s = np.nan_to_num(np.asarray(shares, np.float64)[calm], nan=0.0)
        if s.max() > tracking.doubt_share:
            out.append(calm[int(np.argmax(s))])
    rest = [j for j in calm if j not in out]
    return out + [rest[(turn + k) % len(rest)] for k in range(min(tracking.revisit, len(rest)))]


def _present(state: np.ndarray) -> list[int]:
    """The indices of the objects of ``state`` (m, 7) that are not parked."""
    return [int(j) for j in np.flatnonzero(~is_parked(state))]


RELOCATION_TURNS_DEG = (0.0, 30.0, -30.0, 60.0, -60.0, 90.0)  # a relocated object's turns about the vertical
CLUSTER_LINK_M = 0.015  # free points this near each other are one cluster
MIN_CLUSTER_POINTS = 20  # ... and a cluster of fewer is noise
RELOCATION_REACH_M = 0.3  # a present object is looked for this far from where it was


def free_clusters(points: np.ndarray, free: np.ndarray, near_xy=None, reach_m: float = np.inf) -> list[np.ndarray]:
    """Index arrays into ``points`` (k, 3) of the clusters of the ``free`` (k,) bool points (linked within
    :data:`CLUSTER_LINK_M`, at least :data:`MIN_CLUSTER_POINTS`), largest first; with ``near_xy`` (2,),
    only the free points within ``reach_m`` of it horizontally."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    idx = np.flatnonzero(free)
    if near_xy is not None:
        idx = idx[np.linalg.norm(points[idx, :2] - np.asarray(near_xy)[None], axis=1) < reach_m]
    if len(idx) < MIN_CLUSTER_POINTS:
        return []
    graph = cKDTree(points[idx]).sparse_distance_matrix(cKDTree(points[idx]), CLUSTER_LINK_M, output_type="coo_matrix")
    _, label = connected_components(graph, directed=False)
    groups = [idx[label == c] for c in np.unique(label)]
    return sorted((g for g in groups if len(g) >= MIN_CLUSTER_POINTS), key=len, reverse=True)


def relocations(
    state: np.ndarray,
    j: int,
    evidence: SceneEvidence,
    tol_m: float,
    was=None,
    max_clusters: int = 3,
    max_fits: int = 6,
    only=None,
) -> list:
    """Scenes (each (m, 7)) with object ``j`` of ``state`` fitted to a cluster of the observed points the other
    present objects leave unexplained (:func:`free_clusters`; when it was present, at ``was`` (7,), its
    pose in the last frame, within :data:`RELOCATION_REACH_M` of there): each of the ``max_clusters``
    largest, the object on the face it rested on (turned by :data:`RELOCATION_TURNS_DEG`: a push slides and
    turns it) and on each of its rests (a box's faces, a quarter turn apart), started at a few places of the
    cluster (:func:`cluster_starts`), moved in (x, y, yaw) onto the cluster's points near there
    (:func:`plausible.pipeline.pose.support_tree.fitted_on_table`) and lifted onto what it overlaps
    (:func:`plausible.pipeline.pose.proposals.lift_over`: a box put onto another); the ``max_fits`` that
    explain the most free points, each also slid along its length (:func:`slid_along`). ``only`` (k,) bool:
    the points that may count as free (an object away is fitted to the newly unexplained ones)."""
    from plausible.pipeline.geometry.transforms import quat_to_matrix, rpy_to_matrix
    from plausible.pipeline.pose.initialization import world_aabb_half_extents

    half = evidence.half_extents
    others = [i for i in np.flatnonzero(~is_parked(state)) if i != j]
    free = ~proposals.explained(evidence.points, state[others], half[others], tol_m)
    if only is not None:
        free &= np.asarray(only, bool)
    was = None if was is None or is_parked(np.asarray(was)[None])[0] else np.asarray(was, np.float64)
    clusters = free_clusters(evidence.points, free, None if was is None else was[:2], RELOCATION_REACH_M)
    turns = [rpy_to_matrix(np.array([0.0, 0.0, a])) for a in (0.0, 0.5 * np.pi)]
    rotations = [T @ R for R in support_tree.rest_rotations(evidence, j) for T in turns]
    if was is not None:
        R_was = quat_to_matrix(was[3:7])
        rotations += [rpy_to_matrix(np.array([0.0, 0.0, np.deg2rad(d)])) @ R_was for d in RELOCATION_TURNS_DEG]
    reach = float(np.linalg.norm(half[j, :2])) + 0.01
    rotations = np.array(rotations)
    heights = np.round([2.0 * world_aabb_half_extents(half[j], R)[2] for R in rotations], 3)
    fits = []
    for idx in clusters[:max_clusters]:
        pts = evidence.points[idx]
        for centre in cluster_starts(pts[:, :2], reach, None if was is None else was[:2]):
            local = pts[np.linalg.norm(pts[:, :2] - centre, axis=1) < reach]
            for h in np.unique(heights):  # only the points an object this tall can show (not a taller neighbour's)
                low = local[local[:, 2] < h + tol_m]
                fits += support_tree.fitted_on_table(
                    low, half[j], rotations[heights == h], centre, evidence.camera_world
                )
    if not fits:
        return []
    fits = np.array(fits)
    # the best fits first: the most free points within the explaining tolerance of the box
    free_pts = evidence.points[free]
    hits = np.array([np.count_nonzero(proposals.box_distances(free_pts, f, half[j]) < tol_m) for f in fits])
    out = []
    for k in np.argsort(-hits, kind="stable")[:max_fits]:
        for pose in slid_along(fits[k], half[j]):
            cand = np.array(state, dtype=np.float64)
            cand[j] = pose
            out.append(proposals.lift_over(cand, half, j, others))
    return out


SLIDES = (-0.5, 0.5)  # a fit slid along its longest horizontal axis by these shares of its length


def slid_along(pose: np.ndarray, half_extent: np.ndarray, shares=SLIDES) -> list[np.ndarray]:
    """``pose`` (7,) and it slid along its longest horizontal axis by each of ``shares`` of half that side: a
    box half hidden matches its visible part anywhere along its length, the likelihood tells where."""
    from plausible.pipeline.geometry.transforms import quat_to_matrix

    R = quat_to_matrix(pose[3:7])
    horizontal = np.abs(R[2, :]) < 0.5
    lengths = np.where(horizontal, half_extent, 0.0)
    a = int(np.argmax(lengths))
    out = [np.array(pose, np.float64)]
    for share in shares:
        p = np.array(pose, np.float64)
        p[:2] += share * lengths[a] * R[:2, a]
        out.append(p)
    return out


def cluster_starts(xy: np.ndarray, radius_m: float, was_xy=None, n: int = 3) -> list[np.ndarray]:
    """Where to start fitting an object of footprint radius ``radius_m`` to a cluster of points ``xy`` (k, 2):
    its centroid, and the local means (within ``radius_m``) about ``n`` of its points spread by farthest-point
    sampling from there (a cluster may hold the object and a neighbour); with ``was_xy`` (2,), the local mean
    nearest it first."""
    starts = [xy.mean(axis=0)]
    picked = [int(np.argmax(np.linalg.norm(xy - starts[0], axis=1)))]
    d = np.linalg.norm(xy - xy[picked[0]], axis=1)
    for _ in range(n - 1):
        picked.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(xy - xy[picked[-1]], axis=1))
    for i in picked:
        near = np.linalg.norm(xy - xy[i], axis=1) < radius_m
        starts.append(xy[near].mean(axis=0))
    if was_xy is not None:
        near = np.linalg.norm(xy - np.asarray(was_xy), axis=1) < radius_m
        if near.any():
            starts.insert(0, xy[near].mean(axis=0))
    return starts


YAW_SCAN_DEG = (15.0, 30.0, 45.0)  # a swept object is also turned by these about the vertical, both ways


def yaw_scan(state: np.ndarray, j: int, degrees=YAW_SCAN_DEG) -> list[np.ndarray]:
    """Scenes (m, 7) with object ``j`` of ``state`` turned about the world vertical by each of ``degrees``,
    both ways: the turns between the pattern search's steps and the sweep's quarter turns."""
    out = []
    for deg in degrees:
        for sign in (1.0, -1.0):
            s = np.array(state, dtype=np.float64)
            s[j, 3:7] = proposals.turn_about_vertical(s[j, 3:7], np.deg2rad(sign * deg))
            out.append(s)
    return out


class TrackingSweep(ObjectSweep):
    """An object-wise sweep over the given objects, in that order, whose candidates for a present object
    include its removal (parked) and turns about the vertical (:func:`yaw_scan`); a removal is not polished."""

    text = "tracked: the suspects swept"
    prior = None  # (m, 7) the last frame's scene carried (set by the tracker): where a swept object was
    new_points = None  # (k,) bool over the evidence's points: the newly unexplained ones (set by the tracker)
    _nowhere = False  # the object away being swept has no candidate: its round is the scene as it is

    def _candidates(self, j: int, rng: np.random.Generator) -> np.ndarray:
        """The swept object's global candidates, its support-tree placements given the others and its fits
        to the clusters of points they leave unexplained (:func:`relocations`; for an object away, where it
        would be added), and for a present one its removal and yaw scan."""
        cands = super()._candidates(j, rng)
        others = np.arange(len(self.state)) != j
        # what leaves or comes is the swept object: an exchange with an object away (one in the other's place,
        # the other away) would say two events where the points say none
        cands = cands[np.all(is_parked(cands)[:, others] == is_parked(self.state)[others], axis=1)]
        away = park(self.state, j, self.evidence.half_extents)
        extra = support_tree.child_scenes(away, j, self.evidence, rng, self.proposal_config, 0, self.hyps)
        was = None if self.prior is None else self.prior[j]
        tol = self.proposal_config.explain_tol_m
        if not is_parked(self.state[j : j + 1])[0]:
            extra += relocations(self.state, j, self.evidence, tol, was)
            extra += [away] + yaw_scan(self.state, j)
            return np.concatenate([cands, np.stack(extra)]) if extra else cands
        # an object away is looked for: on the newly unexplained points (not on an unlisted object that stood there)
        extra += relocations(self.state, j, self.evidence, tol, was, only=self.new_points)
        cands = np.concatenate([cands, np.stack(extra)]) if extra else cands
        cands = cands[[self._lands_on_new(c, j) for c in cands]] if len(cands) else cands
        self._nowhere = not len(cands)
        return self.state[None].copy() if self._nowhere else cands  # nowhere: the scene as it is, scored once

    def update(self, scores: ShardResult) -> None:
        """As an object sweep's; an object away with nowhere to go is done at once (nothing to polish)."""
        if self._nowhere and self._polish is None:
            self._nowhere = False
            self._k += 1
            return
        super().update(scores)

    def _lands_on_new(self, candidate: np.ndarray, j: int) -> bool:
        """Whether object ``j`` of ``candidate`` is in the scene and, when the new points are known, explains
        at least :data:`MIN_CLUSTER_POINTS` of them."""
        if is_parked(candidate[j : j + 1])[0]:
            return False
        if self.new_points is None:
            return True
        pts = self.evidence.points[self.new_points]
        near = proposals.box_distances(pts, candidate[j], self.evidence.half_extents[j])
        return int(np.count_nonzero(near < self.proposal_config.explain_tol_m)) >= MIN_CLUSTER_POINTS

    def _polished_objects(self, candidate: np.ndarray) -> list[int]:
        """The present objects a candidate moved (none for a removal: the candidate is scored as it is)."""
        moved = np.flatnonzero(np.any(np.abs(candidate - self.state) > 1e-6, axis=1))
        return [int(j) for j in moved if not is_parked(candidate[j : j + 1])[0]]


def suspects_of(shares: np.ndarray, config: TrackingConfig) -> np.ndarray:
    """(m,) bool: objects seen through on more than ``config.changed_share`` of their visible surface (not
    those the depth cannot judge, NaN: out of the image or over holes)."""
    s = np.asarray(shares, np.float64)
    return np.nan_to_num(s, nan=0.0) > config.changed_share
