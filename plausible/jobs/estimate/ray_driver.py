"""The distributed estimation driver: images prepared by Ray tasks, particles sharded over an actor
group per image, an actor pool that survives dead actors and lost nodes.

- **Preparation near the actors.** :func:`prepare_task` loads an image, frames it and sets up its
  filter on a worker node; the driver receives the filter and the compared window (small), never
  the depth image. :func:`record_task` writes an image's recording the same way, from the image's
  summary (its world frame as the preparation found it; the depth read again, not framed again),
  and returns its bytes.
- **Work spread.** Each image gets a group of actors sized by its particle count
  (:func:`group_size`); as many images are in flight as keep every actor busy; the number of
  prepared images waiting is bounded as well (back-pressure on the object store).
- **Faults.** Actors restart (``max_restarts``); a shard whose actor died is resubmitted to a live
  one at once, the dead actor leaves the pool and comes back when its restart answers a ping,
  or is replaced when it cannot restart. Preparation and recording tasks are retried by Ray
  (``max_retries``). Every particle carries its own seed, so the estimates do not depend on
  which actor scored which particle: a run with faults gives the rows of a run without.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import ray
from ray.exceptions import RayTaskError

from plausible.datasets.dataset import Dataset
from plausible.jobs.common.scheduler import LOST, ActorPool
from plausible.jobs.common.scheduler import get_all as _get_all
from plausible.jobs.estimate import steps as estimation
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.types import ImageKey

log = logging.getLogger(__name__)

PARTICLES_PER_SHARD = 8  # the fewest particles worth a task of their own
MAX_SHARD_ATTEMPTS = 8  # a shard whose actors died this many times fails its image
TASK_RETRIES = 3  # Ray's retries of a preparation or recording task lost with its node
WAIT_LOG_S = 60.0  # say so when nothing has come back for this long


# --------------------------------------------------------------------------- tasks
_DATASETS: dict = {}  # per worker process: dataset ref -> (Dataset, ModelCache)


def _dataset(box: list) -> tuple[Dataset, estimation.ModelCache]:
    """The run's Dataset (``box``: its ObjectRef, in a list so Ray passes the ref) and a model
    cache, once per worker process."""
    key = box[0].hex()
    if key not in _DATASETS:
        if len(_DATASETS) >= 4:
            _DATASETS.clear()
        ds = ray.get(box[0])
        _DATASETS[key] = (ds, estimation.ModelCache(ds))
    return _DATASETS[key]


@ray.remote(num_cpus=0, max_retries=TASK_RETRIES)
def prepare_task(box: list, key: ImageKey, config: EstimatorConfig, prior=None, sequence: bool = False):
    """An image's :class:`estimation.ImageJob` without its depth image (the driver needs only the
    filter, the compared window and the world frame), or its error :class:`estimation.ImageResult`;
    a frame of a sequence with the previous frame's ``prior`` (:func:`estimation.prepare_image`)."""
    t0 = time.perf_counter()
    try:
        ds, models = _dataset(box)
        job = estimation.prepare_image(ds, key, config, models, prior, sequence)
    except Exception as e:  # the image's error row, as the serial path gives it
        return estimation.error_result(key, e, t0)
    job.record = dataclasses.replace(job.record, depth_m=None)
    return job


@ray.remote(num_cpus=0, max_retries=TASK_RETRIES)
def record_task(box: list, result: estimation.ImageResult, recording_id: str):
    """The bytes of a finished image's ``.rrd``: its summary's framed image with its depth read again
    (the preparation dropped it; framing leaves the depth as read)."""
    from plausible.jobs.estimate import recording

    ds, models = _dataset(box)
    depth_m = ds.load_image(result.key).depth_m
    result = dataclasses.replace(result, record=dataclasses.replace(result.record, depth_m=depth_m))
    instances = [models.get(o) for o in result.obj_ids]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "image.rrd"
        recording.write_image_recording(path, recording_id, result, instances, dataset_root=ds.root, split=ds.split)
        return path.read_bytes()


def group_size(n_particles: int, n_actors: int) -> int:
    """Actors one image's iteration is sharded over: one per ``PARTICLES_PER_SHARD`` particles."""
    return max(1, min(n_actors, math.ceil(n_particles / PARTICLES_PER_SHARD)))


def default_in_flight(n_particles: int, n_actors: int) -> int:
    """Images under way at once: two per actor group, so the actors work while the driver resamples."""
    return 2 * max(1, math.ceil(n_actors / group_size(n_particles, n_actors)))


# --------------------------------------------------------------------------- the driver
@dataclass
class _Image:
    job: estimation.ImageJob
    ctx_ref: object
    group: list[int]
    particles: object = None
    moves: dict | None = None
    bounds: list | None = None
    results: list | None = None
    missing: int = 0
    check_actor: int | None = None  # the actor asked for the final physical check


@dataclass
class _Shard:
    slot: int
    index: int
    actor: int
    attempts: int


class RayDriver:
    """The state of a distributed run: only the images in flight.

    Parameters
    ----------
    dataset : Dataset
        Sent to the tasks once (its root: a path every node can read).
    config : EstimatorConfig
    pool : ActorPool
    in_flight : int
        Images under way at once; as many more are prepared ahead.
    """

    def __init__(self, dataset: Dataset, config: EstimatorConfig, pool: ActorPool, in_flight: int):
        self.box = [ray.put(dataset)]
        self.config, self.pool, self.in_flight = config, pool, in_flight
        self.project = config.filter.project
        self.group = group_size(config.filter.n_particles, len(pool.actors))
        self.prepared: deque = deque()  # (key, t_submitted, ObjectRef)
        self.active: dict[int, _Image] = {}
        self.pending: dict = {}  # shard ObjectRef -> _Shard
        self.orphans: list[_Shard] = []  # shards waiting for a live actor
        self.checks: dict = {}  # final_check ObjectRef -> (slot, attempts) of a finished image
        self.waiting_checks: list[tuple[int, int]] = []  # (slot, attempts) of checks waiting for a live actor
        self._slot = 0

    def run(self, feeder, on_iteration: Callable | None = None) -> Iterator[estimation.ImageResult]:
        """Every image's result, in the order they finish.

        ``feeder`` hands out the images (:class:`plausible.jobs.estimate.sequence.ListFeeder`; a
        sequence run's :class:`~plausible.jobs.estimate.sequence.FrameFeeder` holds a scene's next frame
        back until its previous one is finished, then gives it with that frame's prior); it is told
        of every result before the result is yielded."""
        from plausible.jobs.estimate.sequence import WAIT, as_feeder

        feeder = as_feeder(feeder)
        exhausted = False
        while True:
            while not exhausted and len(self.prepared) + len(self.active) < 2 * self.in_flight:
                key = feeder.take()
                if key is None:
                    exhausted = True
                    break
                if key is WAIT:
                    break
                ref = prepare_task.remote(self.box, key, self.config, feeder.prior(key), feeder.sequence)
                self.prepared.append((key, time.perf_counter(), ref))
            self._resubmit_orphans()
            waitable = list(self.pending) + list(self.pool.probes) + list(self.checks)
            if len(self.active) < self.in_flight:
                waitable += [ref for _, _, ref in self.prepared]
            if not waitable:
                return
            ready, _ = ray.wait(waitable, num_returns=1, timeout=WAIT_LOG_S)
            if not ready:
                log.warning("nothing back for %.0f s (%d shards out, %d actors live)", WAIT_LOG_S,
                            len(self.pending), len(self.pool.live))  # fmt: skip
                continue
            ready, _ = ray.wait(waitable, num_returns=len(waitable), timeout=0)
            ready = set(ready)
            for ref in [r for r in self.pool.probes if r in ready]:
                self.pool.answered(ref)
            finished = [
                *self._start_prepared(ready),
                *self._take_shards([r for r in ready if r in self.pending], on_iteration),
                *self._take_checks([r for r in ready if r in self.checks]),
            ]
            for result in finished:
                feeder.finished(result)
                yield result

    # ------------------------------------------------------------ images
    def _start_prepared(self, ready: set) -> Iterator[estimation.ImageResult]:
        for item in [p for p in self.prepared if p[2] in ready]:
            if len(self.active) >= self.in_flight:
                return
            self.prepared.remove(item)
            key, t_submitted, ref = item
            try:
                job = ray.get(ref)
            except Exception as e:  # the task itself failed (its retries spent)
                yield estimation.error_result(key, e, t_submitted)
                continue
            if isinstance(job, estimation.ImageResult):
                yield job
                continue
            job.t_start = t_submitted  # latency on the driver's clock, preparation included
            slot, self._slot = self._slot, self._slot + 1
            self.active[slot] = _Image(job, ray.put(job.context), self.pool.take(self.group))
            try:
                self._submit_iteration(slot)
            except Exception as e:  # its first round failed (no scene to score, say): its error row
                self.active.pop(slot, None)
                yield estimation.error_result(key, e, t_submitted)

    def _submit_iteration(self, slot: int) -> None:
        im = self.active[slot]
        im.particles, im.moves = estimation._proposals(im.job)
        im.group = [a for a in im.group if a in self.pool.live] or self.pool.take(self.group)
        n_shards = max(1, min(len(im.group) or 1, math.ceil(len(im.particles) / PARTICLES_PER_SHARD)))
        im.bounds = estimation.shard_bounds(len(im.particles), n_shards)
        im.results, im.missing = [None] * len(im.bounds), len(im.bounds)
        for i in range(len(im.bounds)):
            actor = im.group[i % len(im.group)] if im.group else None
            self._submit_shard(_Shard(slot, i, actor, 0))

    def _submit_shard(self, shard: _Shard) -> None:
        if shard.actor is None or shard.actor not in self.pool.live:
            live = self.pool.take(1)
            if not live:
                self.orphans.append(shard)
                return
            shard.actor = live[0]
        im = self.active[shard.slot]
        a, b = im.bounds[shard.index]
        ref = self.pool.actors[shard.actor].evaluate.remote(
            im.ctx_ref, im.particles[a:b], self.project, estimation.shard_moves(im.moves, a, b)
        )
        self.pending[ref] = shard

    def _resubmit_orphans(self) -> None:
        if self.orphans and self.pool.live:
            orphans, self.orphans = self.orphans, []
            for shard in orphans:
                self._submit_shard(shard)
        if self.waiting_checks and self.pool.live:
            waiting, self.waiting_checks = self.waiting_checks, []
            for slot, attempts in waiting:
                self._submit_check(slot, attempts)

    def _take_shards(self, refs: list, on_iteration: Callable | None) -> Iterator[estimation.ImageResult]:
        outcomes = _get_all(refs)
        finished = []
        for ref, outcome in zip(refs, outcomes):
            shard = self.pending.pop(ref)
            if shard.slot not in self.active:
                continue  # its image already failed
            if isinstance(outcome, LOST) and shard.attempts + 1 < MAX_SHARD_ATTEMPTS:
                self.pool.lost(shard.actor)
                self._submit_shard(_Shard(shard.slot, shard.index, None, shard.attempts + 1))
                continue
            im = self.active[shard.slot]
            im.results[shard.index] = outcome
            im.missing -= 1
            if im.missing == 0:
                finished.append(shard.slot)
        for slot in finished:
            yield from self._finish_iteration(slot, on_iteration)

    def _finish_iteration(self, slot: int, on_iteration: Callable | None) -> Iterator[estimation.ImageResult]:
        im = self.active[slot]
        try:
            errors = [r for r in im.results if isinstance(r, Exception)]
            if errors:
                raise errors[0]
            estimation.apply_results(im.job, ShardResult.concat(im.results))
            if on_iteration:
                on_iteration(im.job)
            if im.job.estimator.done:
                self._submit_check(slot, 0)
            else:
                self._submit_iteration(slot)
        except Exception as e:
            self.active.pop(slot, None)
            yield estimation.error_result(im.job.key, _cause(e), im.job.t_start)

    # ------------------------------------------------------------ the final physical check
    def _submit_check(self, slot: int, attempts: int) -> None:
        """Ask a live actor for the finished image's final check: the state to report (its
        estimate, or where that comes to rest), what its objects rest on and whether they stay
        put, as the serial path's; the check waits for a live actor when there is none (as a
        shard does)."""
        im = self.active[slot]
        live = self.pool.take(1)
        if not live:
            self.waiting_checks.append((slot, attempts))
            return
        im.check_actor = live[0]
        state = estimation.final_state(im.job)
        self.checks[self.pool.actors[live[0]].final_check.remote(im.ctx_ref, state)] = (slot, attempts)

    def _take_checks(self, refs: list) -> Iterator[estimation.ImageResult]:
        """The images whose final check came back: their summaries, or, as in the serial path, an
        error row when the check failed (a check lost with its actor goes to another, up to
        ``MAX_SHARD_ATTEMPTS`` times)."""
        for ref, outcome in zip(refs, _get_all(refs)):
            slot, attempts = self.checks.pop(ref)
            if isinstance(outcome, LOST) and attempts + 1 < MAX_SHARD_ATTEMPTS:
                self.pool.lost(self.active[slot].check_actor)
                self._submit_check(slot, attempts + 1)
                continue
            job = self.active.pop(slot).job
            if isinstance(outcome, Exception):
                yield estimation.error_result(job.key, _cause(outcome), job.t_start)
            else:
                yield estimation.finish_image(job, outcome)


def _cause(err: Exception) -> Exception:
    """The exception an actor's call raised, not Ray's wrapper of it (the error row's reason then
    reads as the serial path's)."""
    cause = getattr(err, "cause", None) if isinstance(err, RayTaskError) else None
    return cause if isinstance(cause, Exception) else err


# --------------------------------------------------------------------------- recordings
class RayRecorder:
    """Recordings written by :func:`record_task`; their bytes land in OUT on the driver, at most
    ``max_pending`` outstanding at once (back-pressure)."""

    def __init__(self, dataset: Dataset, max_pending: int):
        self.box = [ray.put(dataset)]
        self.max_pending = max(1, max_pending)
        self.pending: dict = {}  # ObjectRef -> destination path

    def record(self, path: Path, recording_id: str, result: estimation.ImageResult) -> None:
        """Start the recording of ``result`` into ``path``."""
        ref = record_task.remote(self.box, result, recording_id)
        self.pending[ref] = Path(path)
        if len(self.pending) > self.max_pending:
            self._write(ray.wait(list(self.pending), num_returns=len(self.pending) - self.max_pending)[0])

    def flush(self) -> None:
        """Write every outstanding recording (before its images are committed)."""
        self._write(list(self.pending))

    def complete(self) -> bool:
        """Whether every recording asked for is written (or failed): none outstanding, none
        half-written by an interrupted :meth:`flush`."""
        return not self.pending

    def _write(self, refs: list) -> None:
        from plausible.datasets import atomic

        for ref, data in zip(refs, _get_all(refs)):
            path = self.pending[ref]
            if isinstance(data, Exception):
                log.warning("%s: recording failed (%s)", path, data)
            else:
                atomic.write_bytes(path, data)
            del self.pending[ref]  # only once written: an interrupted write leaves it outstanding
