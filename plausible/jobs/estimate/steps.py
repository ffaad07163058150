"""Per-image estimation state and the serial (reference) driver; the Ray driver
(:mod:`plausible.jobs.estimate.ray_driver`) runs the same steps.

An image goes through :func:`prepare_image` (load, world frame, compared window, initial
particles), then rounds of its method's estimator (:mod:`plausible.pipeline.pose.methods`), each
scored by :class:`plausible.workers.evaluator.ParticleEvaluator`, then :func:`finish_image`. Both
drivers use exactly these steps, so they give the same estimates from the same seed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset
from plausible.jobs.common.scene_context import image_evidence
from plausible.pipeline import seeding
from plausible.pipeline.geometry import symmetry
from plausible.pipeline.geometry.transforms import matrix_to_pose7, pose7_to_matrix
from plausible.pipeline.pose import explanation, hypotheses, segments, tracking
from plausible.pipeline.pose.config import EstimatorConfig, TrackingConfig
from plausible.pipeline.pose.estimator import Estimator
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.methods import METHODS
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.seeding import Stream
from plausible.pipeline.types import ImageKey, ImageRecord, ObjectModel
from plausible.workers.evaluator import FinalCheck, SceneContext

MAX_PROPOSAL_POINTS = 3000  # observed points kept for proposals and recordings


@dataclass
class ImageJob:
    """One image in flight: its data, its filter and its running timings."""

    key: ImageKey
    record: ImageRecord
    models: list  # ObjectModel per instance, particle order
    context: SceneContext
    estimator: Estimator  # the method's (pipeline.pose.methods), or a tracked frame's SceneTracker
    points_world: np.ndarray  # (k, 3) observed points above the plane (subsampled), for recordings
    t_start: float
    timings: dict = field(
        default_factory=lambda: {"physics_s": 0.0, "render_s": 0.0, "likelihood_s": 0.0, "driver_s": 0.0}
    )
    sequence: bool = False  # a frame of a sequence: it reports events and hands its scene on
    carried: np.ndarray | None = None  # (m, 7) the previous frame's scene in this frame's world (tracked frames)
    tracking: TrackingConfig | None = None  # the run's, for the events (frames of a sequence)
    explain_tol_m: float = 0.01  # an observed point this close to an object is explained by it


@dataclass
class ImageResult:
    """A finished image, flat: what its rows, traces and recordings are made of, nothing that
    refers to its job or its estimator; or an error with its reason. Per instance (``m``, in
    particle order: the targets' order, each repeated by its count)."""

    key: ImageKey
    status: str  # "ok" or "error"
    reason: str = ""
    wall_s: float = 0.0  # latency: from starting the image to its result, waits for other images included
    work_s: float = 0.0  # the image's own work: worker seconds on its particles and its final check, the driver's
    timings: dict = field(default_factory=dict)  # physics_s (the final check's included), render_s, likelihood_s,
    #                                             driver_s, accepted (MH moves)
    record: ImageRecord | None = None  # the image as framed for the estimate (its depth_m None under Ray)
    obj_ids: list | None = None  # (m,) int
    half_extents: np.ndarray | None = None  # (m, 3) m, each instance's box half sizes
    points_world: np.ndarray | None = None  # (k, 3) observed points above the plane (subsampled), world, m
    n_pixels: int = 1  # the compared window's pixels with a reading (the score's and the recording's per-pixel)
    states_world: np.ndarray | None = None  # (m, 7) the estimate, shape frames: the final check's state
    T_cam_obj: np.ndarray | None = None  # (m, 4, 4) the estimate in the camera frame, shape frames
    T_cam_model: np.ndarray | None = None  # (m, 4, 4) the same in the dataset's model frames (the rows')
    states_world_model: np.ndarray | None = None  # (m, 7) world poses of the model frames (the rows')
    present: np.ndarray | None = None  # (m,) bool: in the scene (the estimator's ``present()``)
    loglik: float = float("nan")
    margins: np.ndarray | None = None  # (m,) log-likelihood margin of each object's place (ambiguity)
    explained_share: float = float("nan")  # share of the observed points on the table the estimate explains
    final: FinalCheck | None = None  # the reported state, what each object rests on, how far it moves in 1 s
    settled: bool = False  # the estimate's projection came to rest
    converged: bool = False  # stopped by the convergence test
    iterations: int = 0
    evaluations: int = 0  # particle evaluations spent
    history: list = field(default_factory=list)  # the estimator's IterationRecords: traces and recordings
    phases: dict = field(default_factory=dict)  # phase -> its text in the recording's phase log
    events: list | None = None  # per instance, tracking.EVENTS since the previous frame (None: not a sequence)
    frame_prior: tracking.FramePrior | None = None  # what a frame of a sequence hands the next one
    event_margins: np.ndarray | None = None  # (m,) log-likelihood margin of each change over it undone (NaN: none)
    corrected: np.ndarray | None = None  # (m,) bool: moved past the rule without an event (the estimate corrected)


class ModelCache:
    """Object models of a dataset, loaded once each, in their shapes' own frames
    (:meth:`plausible.datasets.dataset.Dataset.load_shape_model`)."""

    def __init__(self, dataset: Dataset):
        self.dataset = dataset
        self._models: dict[int, ObjectModel] = {}
        self._rests: dict[int, tuple | None] = {}

    def rests(self, obj_id: int) -> tuple | None:
        """The stable resting rotations (n, 3, 3) and probabilities (n,) of a model that is
        neither a box nor a cylinder (:func:`plausible.jobs.common.model_geometry.stable_poses`), None
        for those (they rest on their faces)."""
        if obj_id not in self._rests:
            m = self.get(obj_id)
            if m.ray_shape is not None:
                self._rests[obj_id] = None
            else:
                from plausible.jobs.common.model_geometry import stable_poses

                R, _, p = stable_poses(m.vertices, m.faces)
                self._rests[obj_id] = (R, p) if len(R) else None
        return self._rests[obj_id]

    def get(self, obj_id: int) -> ObjectModel:
        """The model of ``obj_id`` (raises DatasetError naming the file when unknown)."""
        if obj_id not in self._models:
            self._models[obj_id] = self.dataset.load_shape_model(obj_id)
        return self._models[obj_id]


def prepare_image(
    dataset: Dataset,
    key: ImageKey,
    config: EstimatorConfig,
    models: ModelCache,
    prior: tracking.FramePrior | None = None,
    sequence: bool = False,
) -> ImageJob:
    """Load an image and set up its estimator. Raises DatasetError (naming the file) on bad input.

    A frame of a sequence (``sequence``) with the previous frame's ``prior`` is tracked from it
    (:func:`tracker`); the first frame, and every image outside sequences, gets the method's own."""
    t0 = time.perf_counter()
    seed = seeding.image_seed(config.seed, key.scene_id, key.im_id)
    ev = image_evidence(dataset, key, config, models.get)
    record, instance_models, points_world, above = ev.record, ev.models, ev.points_world, ev.above
    rests = [models.rests(m.obj_id) for m in instance_models]
    half = np.array([m.half_extents for m in instance_models])
    pts = points_world[above]
    if len(pts) > MAX_PROPOSAL_POINTS:
        pts = pts[seeding.stream(seed, Stream.SUBSAMPLE).choice(len(pts), MAX_PROPOSAL_POINTS, replace=False)]
    method = METHODS[config.method]
    patches, syms, hyps, carried = None, None, None, None
    tracked = sequence and prior is not None and method.tracks
    if method.proposes:
        patches = observed_patches(record, ev.valid, points_world, above) if config.proposals.segment_prob > 0 else None
        syms = [symmetry.object_symmetries(m) for m in instance_models]
        if not tracked or config.sequence.hypotheses:
            hyps = pose_hypotheses(record, points_world[above], instance_models, rests, config, seed)
    evidence = SceneEvidence.of(
        pts, half, record.T_world_cam[:3, 3], patches, rests, use_patches=config.proposals.segment_prob > 0
    )
    if tracked:
        carried = tracking.carry(prior, record.T_world_cam, not record.plane_estimated)
        estimator = tracker(record, instance_models, carried, prior, evidence, hyps, config, seed)
    else:
        estimator = method.estimator(config, evidence, seed, syms, hyps)
    job = ImageJob(
        key, record, instance_models, ev.context, estimator, pts, t0,
        sequence=sequence, carried=carried, tracking=config.sequence, explain_tol_m=config.proposals.explain_tol_m,
    )  # fmt: skip
    job.timings["driver_s"] += time.perf_counter() - t0
    return job


def tracker(record, models, carried, prior, evidence, hyps, config: EstimatorConfig, seed):
    """The :class:`plausible.pipeline.pose.tracking.SceneTracker` of a frame: the previous frame's scene
    ``carried`` into this frame's world, its objects this frame's depth sees through as suspects, and
    the objects away looked for when more of the observed points (``evidence.points``) are unexplained
    than before, and the frame's estimate checked against what its depth sees through."""
    from plausible.jobs.estimate.sequence import surface_samples

    tc = config.sequence
    rng = seeding.stream(seed, Stream.SUBSAMPLE, 1)
    samples = [surface_samples(m, rng) for m in models]

    def shares_of(state: np.ndarray) -> np.ndarray:
        T_cam_obj = record.T_cam_world @ pose7_to_matrix(state)
        return tracking.seen_through_share(T_cam_obj, samples, record.depth_m, record.intrinsics, tc.seen_through_tol_m)

    suspects = tracking.suspects_of(shares_of(carried), tc)
    tol = config.proposals.explain_tol_m
    free = tracking.unexplained(evidence.points, carried, evidence.half_extents, tol)
    before = tracking.carry_points(prior, record.T_world_cam, not record.plane_estimated)
    new = None if before is None else tracking.newly_free(evidence.points, free, before)
    if new is not None:  # away objects are looked for where the frame shows enough newly unexplained points
        look = int(np.count_nonzero(new)) > tc.added_points
    else:  # a resumed run: more unexplained points than the last frame had
        unexplained = int(np.count_nonzero(free))
        look = unexplained > (unexplained if prior.unexplained is None else prior.unexplained) + tc.added_points
    return tracking.SceneTracker(
        carried, suspects, look, evidence, config.proposals, tc, seed, hyps, record.key.im_id, shares_of, new
    )


def pose_hypotheses(
    record: ImageRecord, points_world: np.ndarray, models: list, rests: list, config: EstimatorConfig, seed
) -> hypotheses.Hypotheses | None:
    """The objects' poses fitted to the observed segments (:mod:`plausible.pipeline.pose.hypotheses`),
    for images with a model that is not a box (boxes have their planar-patch placements) and, with the
    support tree on (``SupportTreeConfig.beam`` > 0), for every image, a segment taller than a model
    then standing for it with something on top (``HypothesisConfig.one_sided_height``); None when off
    (``FilterConfig.hypothesis_share`` 0) or every model is a box without the tree."""
    tree = config.tree.beam > 0
    if config.filter.hypothesis_share <= 0 or (all(m.is_box for m in models) and not tree):
        return None
    cfg = replace(config.hypotheses, one_sided_height=True) if tree else config.hypotheses
    evidence = hypotheses.DepthEvidence.of(record.depth_m, record.intrinsics, record.T_cam_world, cfg.edge_px)
    rng = seeding.stream(seed, Stream.HYPOTHESES)
    return hypotheses.object_hypotheses(evidence, points_world, models, rests, rng, cfg)


def observed_patches(
    record: ImageRecord, valid: np.ndarray, points_world: np.ndarray, on_table: np.ndarray
) -> segments.FacePatches:
    """The planar patches of what the image shows on the table (:mod:`plausible.pipeline.pose.segments`).

    ``valid`` (h, w) bool marks the pixels with a reading, ``points_world`` (k, 3) their points in
    that order and ``on_table`` (k,) bool the ones over the table."""
    cloud_world = np.full(valid.shape + (3,), np.nan)
    cloud_world[valid] = points_world
    mask = np.zeros(valid.shape, bool)
    mask[valid] = on_table
    return segments.face_patches(cloud_world, mask, record.T_world_cam[:3, 3])


def shard_bounds(n: int, n_shards: int) -> list[tuple[int, int]]:
    """Split ``range(n)`` into at most ``n_shards`` contiguous, nearly equal, non-empty pieces."""
    n_shards = max(1, min(n_shards, n))
    edges = np.linspace(0, n, n_shards + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def shard_moves(moves: dict | None, a: int, b: int) -> dict | None:
    """The move request of particles ``a:b``: their MH seeds and their bases travel with them."""
    if moves is None:
        return None
    return {**moves, **{k: moves[k][a:b] for k in ("seeds", "bases") if k in moves}}


def apply_results(job: ImageJob, scores: ShardResult) -> None:
    """Hand an iteration's scores (its shards concatenated) to the image's estimator."""
    t0 = time.perf_counter()
    for k in ("physics_s", "render_s", "likelihood_s"):
        job.timings[k] += getattr(scores, k)
    job.estimator.update(scores)
    job.timings["accepted"] = job.timings.get("accepted", 0) + scores.accepted
    job.timings["driver_s"] += time.perf_counter() - t0


def final_state(job: ImageJob) -> np.ndarray:
    """The finished image's estimate (m, 7), world frame: the most likely particle, which the
    final physical check (``ParticleEvaluator.final_check``) is run on."""
    return job.estimator.estimate()[0]


def finish_image(job: ImageJob, final: FinalCheck) -> ImageResult:
    """The summary of a finished image (:class:`ImageResult`): the state ``final``, the physical
    check of the most likely particle (``ParticleEvaluator.final_check``), reports (the particle
    itself, or where it came to rest when it moved, with that state's log-likelihood), in world
    and camera frames. Its rows, the BOP CSV, the recording and the overlay all show this state;
    the margins stay those of the estimator's choice. The check's seconds count as the image's work."""

    est = job.estimator
    state = np.asarray(final.state, dtype=np.float64)
    loglik = est.estimate()[1] if final.loglik is None else final.loglik
    job.timings["physics_s"] += final.seconds
    work_s = sum(job.timings[k] for k in ("physics_s", "render_s", "likelihood_s", "driver_s"))
    shapes = [m.ray_shape if m.ray_shape is not None else m.half_extents for m in job.models]
    result = ImageResult(
        job.key,
        "ok",
        wall_s=time.perf_counter() - job.t_start,
        work_s=work_s,
        timings=dict(job.timings),
        record=job.record,
        obj_ids=[m.obj_id for m in job.models],
        half_extents=np.array([m.half_extents for m in job.models]),
        points_world=job.points_world,
        n_pixels=max(int(np.count_nonzero(job.context.observed_depth_m)), 1),
        **_estimate_frames(job, state),
        present=np.asarray(est.present(), bool),
        loglik=loglik,
        margins=est.margins(),
        explained_share=explanation.explained_share(job.points_world, state, shapes),
        final=final,
        settled=bool(est.best_settled),
        converged=bool(est.converged),
        iterations=int(est.iteration),
        evaluations=int(est.n_evaluations),
        history=est.history,
        phases=dict(est.phases),
    )
    if job.sequence:
        _frame_report(job, result)
    return result


def _estimate_frames(job: ImageJob, state: np.ndarray) -> dict:
    """The estimate ``state`` (m, 7, world, shape frames) as :class:`ImageResult` holds it: also in the
    camera frame, and both in the dataset's model frames (the rows', at the file boundary)."""
    T_cam_obj = job.record.T_cam_world @ pose7_to_matrix(state)
    return {
        "states_world": state,
        "T_cam_obj": T_cam_obj,
        "T_cam_model": np.array([m.T_shape_to_model(T) for m, T in zip(job.models, T_cam_obj)]),
        "states_world_model": np.array(
            [matrix_to_pose7(m.T_shape_to_model(pose7_to_matrix(s))) for m, s in zip(job.models, state)]
        ),
    }


def _frame_report(job: ImageJob, result: ImageResult) -> None:
    """A frame's events since the previous frame and what it hands the next one."""
    syms = [symmetry.object_symmetries(m) for m in job.models]
    searched = job.estimator.searched
    result.events = tracking.frame_events(job.carried, result.states_world, syms, job.tracking, searched)
    if job.carried is not None:  # a scene's first frame corrects nothing
        moved = tracking.moved_objects(job.carried, result.states_world, syms, job.tracking.moved)
        result.corrected = moved & ~np.asarray(searched, bool)
    stage = getattr(job.estimator, "event_margins", None)
    result.event_margins = None if stage is None else np.array(stage.margins)
    half = np.array([m.half_extents for m in job.models])
    state = np.asarray(result.states_world)
    free = tracking.unexplained(job.points_world, state, half, job.explain_tol_m)
    result.frame_prior = tracking.FramePrior(
        np.array(state), job.record.T_world_cam, not job.record.plane_estimated, int(free.sum()), job.points_world[free]
    )


def error_result(key: ImageKey, err: Exception, t_start: float) -> ImageResult:
    """An error row's result: the reason names the file and the problem where the error does."""
    reason = str(err) if isinstance(err, DatasetError) else f"{type(err).__name__}: {err}"
    elapsed = time.perf_counter() - t_start
    return ImageResult(key, "error", reason=reason, wall_s=elapsed, work_s=elapsed)


def _proposals(job: ImageJob) -> tuple[np.ndarray, dict | None]:
    """The estimator's next round: its scenes (n, m, 7) and move request; a round of no scene is an error
    (the image's error row), never a round that waits for nothing."""
    t0 = time.perf_counter()
    p = job.estimator.proposals()
    if len(p) == 0:
        raise RuntimeError(f"the search's phase {getattr(job.estimator, 'phase', None)!r} proposed no scene to score")
    moves = job.estimator.move_request()
    job.timings["driver_s"] += time.perf_counter() - t0
    return p, moves


def run_serial(
    dataset: Dataset, feeder, config: EstimatorConfig, evaluator, on_iteration: Callable | None = None
) -> Iterator[ImageResult]:
    """The reference path: every image, every particle, in this process, one after another.

    ``feeder`` hands out the images (:class:`plausible.jobs.estimate.sequence.ListFeeder`, or the
    :class:`~plausible.jobs.estimate.sequence.FrameFeeder` of a sequence run, with each frame's prior)."""
    from plausible.jobs.estimate.sequence import as_feeder

    feeder = as_feeder(feeder)
    models = ModelCache(dataset)
    project = config.filter.project
    while (key := feeder.take()) is not None:
        t0 = time.perf_counter()
        try:
            job = prepare_image(dataset, key, config, models, feeder.prior(key), feeder.sequence)
            while not job.estimator.done:
                particles, moves = _proposals(job)
                apply_results(job, evaluator.evaluate(job.context, particles, project, moves))
                if on_iteration:
                    on_iteration(job)
            result = finish_image(job, evaluator.final_check(job.context, final_state(job)))
        except Exception as e:  # one bad image never stops the run
            result = error_result(key, e, t0)
        feeder.finished(result)
        yield result
