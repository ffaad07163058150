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
   shows more unexplained points than the last one, their placements on those points; in a frame
   with nothing to search, ``TrackingConfig.revisit`` of the other objects instead, in turn from
   frame to frame, so that over the still frames every object gets the global search a single
   image gives it (what that corrects is the estimate, not the scene: no event).

An object is suspect when the new depth sees through its camera-facing surface
(:func:`seen_through_share`): where it was, the camera now sees what is behind it. An object
that is away is *parked* (:mod:`plausible.pipeline.pose.parking`): far outside every camera's view
on the table plane, where physics and rendering leave it alone and the likelihood does not see it.
Events are the differences between two frames' reports (:func:`frame_events`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline import events
from plausible.pipeline.geometry import camera, checks
from plausible.pipeline.geometry.transforms import matrix_to_pose7, pose7_to_matrix
from plausible.pipeline.pose import proposals
from plausible.pipeline.pose.config import ProposalConfig, TrackingConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.parking import is_parked, park
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import PatternSearch, StagedSearch
from plausible.pipeline.pose.sweep import ObjectSweep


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


def unexplained_points(points: np.ndarray, state: np.ndarray, half_extents: np.ndarray, tol_m: float) -> int:
    """How many observed points (k, 3) no present object of ``state`` (m, 7) explains (within ``tol_m``)."""
    present = ~is_parked(state)
    if not present.any():
        return len(points)
    return int(np.count_nonzero(~proposals.explained(points, state[present], half_extents[present], tol_m)))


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
    """

    states_world: np.ndarray
    T_world_cam: np.ndarray
    extrinsics_given: bool
    unexplained: int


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
    ):
        self.prior = np.array(prior_state, dtype=np.float64)
        self.evidence, self.tracking, self.seed, self.hyps = evidence, tracking, seed, hyps
        present = ~is_parked(self.prior)
        self.suspects = [int(j) for j in np.flatnonzero(np.asarray(suspects, bool) & present)]
        self.parked = [int(j) for j in np.flatnonzero(~present)] if look_for_added else []
        calm = [int(j) for j in np.flatnonzero(present) if j not in self.suspects]
        n = (
            min(tracking.revisit, len(calm)) if not (self.suspects or self.parked) else 0
        )  # a still frame's spare search
        self.revisited = [calm[(turn + k) % len(calm)] for k in range(n)]
        order = self.suspects + self.parked + self.revisited
        refine = PatternSearch(tracking.refinement, objects=_present, text="tracked: every present object refined")
        sweeps = [
            TrackingSweep(evidence, tracking.sweep, proposals, seed, hyps=hyps, index=i, objects=order)
            for i in range(tracking.sweep.sweeps)
        ]
        super().__init__([Carry(self.prior, self.suspects, evidence.half_extents), refine] + sweeps, len(self.prior))

    @property
    def searched(self) -> np.ndarray:
        """(m,) bool: the objects searched globally (the suspects, and the objects away looked for)."""
        out = np.zeros(len(self.prior), bool)
        out[self.suspects + self.parked] = True
        return out

    def present(self) -> np.ndarray:
        """(m,) bool: the objects the estimate has in the scene (not parked; the carried scene's before
        any score)."""
        return ~is_parked(self.prior if self.best_state is None else self.best_state)


def _present(state: np.ndarray) -> list[int]:
    """The indices of the objects of ``state`` (m, 7) that are not parked."""
    return [int(j) for j in np.flatnonzero(~is_parked(state))]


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

    def _candidates(self, j: int, rng: np.random.Generator) -> np.ndarray:
        """The swept object's global candidates, and for a present one its removal and yaw scan."""
        cands = super()._candidates(j, rng)
        if not is_parked(self.state[j : j + 1])[0]:
            extra = [park(self.state, j, self.evidence.half_extents)] + yaw_scan(self.state, j)
            cands = np.concatenate([cands, np.stack(extra)])
        return cands

    def _polished_objects(self, candidate: np.ndarray) -> list[int]:
        """The present objects a candidate moved (none for a removal: the candidate is scored as it is)."""
        moved = np.flatnonzero(np.any(np.abs(candidate - self.state) > 1e-6, axis=1))
        return [int(j) for j in moved if not is_parked(candidate[j : j + 1])[0]]


def suspects_of(shares: np.ndarray, config: TrackingConfig) -> np.ndarray:
    """(m,) bool: objects seen through on more than ``config.changed_share`` of their visible surface (not
    those the depth cannot judge, NaN: out of the image or over holes)."""
    s = np.asarray(shares, np.float64)
    return np.nan_to_num(s, nan=0.0) > config.changed_share
