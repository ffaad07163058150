"""The search as a list of stages, and the pattern search every method's stages share.

An estimator (:class:`plausible.pipeline.pose.estimator.Estimator`) is a :class:`StagedSearch`: a
list of :class:`Stage` run one after another, each from the best scene found so far. PI-PF is
``[assignment, filter, refinement, sweep]`` (:class:`plausible.pipeline.pose.particle_filter.ParticleFilter`),
a tracked frame ``[carry, refinement of the present objects, sweep of the suspects]``
(:class:`plausible.pipeline.pose.tracking.SceneTracker`), ICP ``[registration]``. Each round the
current stage proposes scenes, the drivers have them projected and scored, and the search keeps the
best scene scored, records the round under the stage's name (``IterationRecord.phase``: the phase
of traces and recordings) and hands the scores to the stage; a stage that is done gives way to the
next, which starts from the best scene so far.

:class:`PatternSearch` is the one pattern search: the refinement after the filter, a tracked frame's
refinement and the polishing of a sweep's candidates (:mod:`plausible.pipeline.pose.sweep`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from plausible.pipeline.pose import refinement, resampling
from plausible.pipeline.pose.config import PatternSearchConfig
from plausible.pipeline.pose.estimator import IterationRecord
from plausible.pipeline.pose.scores import ShardResult


class Stage(Protocol):
    """One stage of a search: it proposes scenes until it is done.

    Attributes
    ----------
    name : str
        Its phase in traces, recordings and the phase log (``IterationRecord.phase``).
    text : str
        What the recordings' phase log says when it starts.
    sigmas : (float, float)
        The diffusion (m, rad) that produced its last proposals (0 for deterministic moves).
    partial : bool, optional
        True while its proposals leave objects parked (:mod:`plausible.pipeline.pose.parking`):
        they are scored and recorded but never the search's best scene (absent: False).
    """

    name: str
    text: str
    sigmas: tuple[float, float]

    def begin(self, search: StagedSearch) -> None:
        """Start from ``search``'s best scene so far (``search.best_state``, ``search.best_loglik``)."""

    @property
    def done(self) -> bool:
        """True once the stage proposes nothing more."""

    def proposals(self) -> np.ndarray:
        """(n, m, 7) float64 world poses to project and score in this round."""

    def move_request(self) -> dict | None:
        """What the evaluator does besides projecting and scoring the proposals (MH moves, held bases)."""

    def update(self, scores: ShardResult) -> None:
        """Take the round's scores (in the proposals' order)."""


class StagedSearch:
    """A list of stages run in turn: the half of the :class:`~plausible.pipeline.pose.estimator.Estimator`
    protocol every method shares (rounds, evaluations, the best scene, the history).

    Parameters
    ----------
    stages : list of Stage
        Run in this order; a stage done when it begins is skipped.
    n_objects : int
        ``m``, the objects of a scene.
    target_ess : float, optional
        The records' tempering (:func:`plausible.pipeline.pose.resampling.tempering_exponent`); None:
        beta 1 and the effective sample size the number of scenes scored.
    """

    converged = False  # stopped because the estimate stopped improving

    def __init__(self, stages: list, n_objects: int, target_ess: float | None = None):
        self.stages = list(stages)
        self.n_objects = int(n_objects)
        self.target_ess = target_ess
        self.iteration = 0
        self.n_evaluations = 0
        self.history: list[IterationRecord] = []
        self.best_state: np.ndarray | None = None
        self.best_loglik = -np.inf
        self.best_settled = False
        self.starts = np.zeros((0, n_objects, 7))  # scenes a stage left for the next ones to start from
        self._k = -1
        self._next_stage()

    @property
    def stage(self):
        """The stage running now (None once done)."""
        return self.stages[self._k] if self._k < len(self.stages) else None

    @property
    def phase(self) -> str | None:
        """The running stage's name (None once done)."""
        return None if self.stage is None else self.stage.name

    @property
    def phases(self) -> dict[str, str]:
        """Each phase this search records (its stages' names), with what the phase log says of it."""
        return {s.name: s.text for s in self.stages}

    @property
    def partial(self) -> bool:
        """True while the running stage scores partial scenes (objects parked): not estimates."""
        return bool(getattr(self.stage, "partial", False))

    @property
    def done(self) -> bool:
        """True once every stage is over."""
        return self._k >= len(self.stages)

    def _next_stage(self) -> None:
        """Begin the next stage that has something to do."""
        self._k += 1
        while self._k < len(self.stages):
            self.stages[self._k].begin(self)
            if not self.stages[self._k].done:
                return
            self._k += 1

    def proposals(self) -> np.ndarray:
        """Scenes (n, m, 7) to project and score in this round: the running stage's."""
        return self.stage.proposals()

    def move_request(self) -> dict | None:
        """The running stage's per-proposal work besides projecting and scoring, or None."""
        return self.stage.move_request()

    def update(self, scores: ShardResult) -> IterationRecord:
        """Take the round's scores: keep the best scene, record the round under the stage's name, hand
        the stage its scores, and go on to the next stage when it is done."""
        self.n_evaluations += int(scores.evaluations)
        stage = self.stage
        if self.partial:
            best_state, best_loglik = self._round_best(scores)
        else:
            self._take_best(scores)
            best_state, best_loglik = self.best_state, self.best_loglik
        rec = IterationRecord(
            self.iteration,
            scores.states,
            scores.loglik,
            scores.settled,
            best_loglik,
            *self._weights(scores.loglik),
            *stage.sigmas,
            best_state=best_state.copy(),
            evaluations=self.n_evaluations,
            phase=stage.name,
        )
        self.history.append(rec)
        stage.update(scores)
        self.iteration += 1
        if stage.done:
            self._next_stage()
        return rec

    def _round_best(self, scores: ShardResult) -> tuple[np.ndarray, float]:
        """The record's best scene of a partial stage's round: the best so far when there is one, else
        the round's best partial scene."""
        if self.best_state is not None:
            return self.best_state, self.best_loglik
        k = int(np.argmax(scores.best_loglik))
        return np.asarray(scores.best_states[k], np.float64), float(scores.best_loglik[k])

    def _take_best(self, scores: ShardResult) -> None:
        """Keep the round's best scene (each proposal's best visited state) when it beats the best so far
        (never a partial stage's: its scenes leave objects parked, they are not estimates)."""
        k = int(np.argmax(scores.best_loglik))
        if self.best_state is None or scores.best_loglik[k] > self.best_loglik:
            self.best_loglik = float(scores.best_loglik[k])
            self.best_state = np.array(scores.best_states[k], dtype=np.float64)
            self.best_settled = bool(scores.best_settled[k])

    def _weights(self, loglik: np.ndarray) -> tuple[float, float]:
        """The record's tempering exponent and effective sample size of the round's scores."""
        if self.target_ess is None:
            return 1.0, float(len(loglik))
        beta = resampling.tempering_exponent(loglik, self.target_ess)
        return beta, resampling.effective_sample_size(resampling.normalized_weights(loglik, beta))

    def estimate(self) -> tuple[np.ndarray, float]:
        """The most likely scene scored so far, (m, 7), and its log-likelihood."""
        if self.best_state is None:
            raise RuntimeError("no scene has been scored yet")
        return self.best_state.copy(), self.best_loglik

    def present(self) -> np.ndarray:
        """(m,) bool: every object is present in the estimate (a tracker says which are away)."""
        return np.ones(self.n_objects, bool)

    @property
    def searched(self) -> np.ndarray:
        """(m,) bool: the objects searched globally (all; a tracker names its suspects)."""
        return np.ones(self.n_objects, bool)

    def margins(self) -> np.ndarray:
        """(m,) NaN: no alternative places scored to compare the estimate with (the filter has some)."""
        return np.full(self.n_objects, np.nan)


class PatternSearch:
    """The pattern search that halves its steps, over one scene or several with shared steps.

    Each round every scene's searched objects are moved by +-``step_m`` along and turned by
    +-``step_rad`` about the world axes (:func:`plausible.pipeline.pose.refinement.local_moves`, 12
    candidates per object), every ``global_every`` rounds (from the first) with the scene's global
    moves too; each scene takes its best candidate when it scores better; both steps are halved when
    no scene gains. It ends after ``rounds`` rounds, or once the position step is below ``min_step_m``.

    Parameters
    ----------
    config : PatternSearchConfig
    objects : callable, optional
        ``objects(scene)`` the indices of the objects to move in ``scene`` (m, 7); default all. An
        empty list: the scene itself is scored again.
    global_moves : callable, optional
        ``global_moves(scene)`` the (c, m, 7) global candidates of a global round.
    hold : bool
        Whether each proposal's other objects are held still in its scene's projection
        (``FilterConfig.hold_unmoved``).
    text : str
        What the phase log says of it.
    """

    name = "refinement"
    sigmas = (0.0, 0.0)

    def __init__(
        self,
        config: PatternSearchConfig,
        objects: Callable[[np.ndarray], list] | None = None,
        global_moves: Callable[[np.ndarray], np.ndarray] | None = None,
        hold: bool = False,
        text: str = "refinement",
    ):
        self.config, self.objects, self.global_moves, self.hold, self.text = config, objects, global_moves, hold, text
        self.start(np.zeros((0, 0, 7)), np.zeros(0))

    def begin(self, search: StagedSearch) -> None:
        """Search around ``search``'s best scene."""
        self.start(search.best_state[None], np.array([search.best_loglik]))

    def start(self, scenes: np.ndarray, loglik: np.ndarray) -> None:
        """Search around ``scenes`` (s, m, 7) of log-likelihoods ``loglik`` (s,) from the first steps."""
        self.scenes = np.array(scenes, dtype=np.float64)
        self.loglik = np.array(loglik, dtype=np.float64)
        self.steps = (self.config.step_m, self.config.step_rad)
        self.rounds = 0
        self._counts: list[int] = []

    @property
    def done(self) -> bool:
        """True after ``rounds`` rounds or once the position step fell below ``min_step_m`` (at once
        without scenes)."""
        cfg = self.config
        return (
            len(self.scenes) == 0 or self.rounds >= cfg.rounds or (self.rounds > 0 and self.steps[0] < cfg.min_step_m)
        )

    def proposals(self) -> np.ndarray:
        """Each scene's candidates (c, m, 7), scene after scene."""
        every = self.config.global_every
        global_round = self.global_moves is not None and every > 0 and self.rounds % every == 0
        moves = []
        for scene in self.scenes:
            cands = self._neighbours(scene)
            moves.append(np.concatenate([cands, self.global_moves(scene)]) if global_round else cands)
        self._counts = [len(c) for c in moves]
        return np.concatenate(moves)

    def _neighbours(self, scene: np.ndarray) -> np.ndarray:
        """The local moves (12 k, m, 7) of ``scene``'s searched objects by the current steps."""
        objects = None if self.objects is None else list(self.objects(scene))
        if objects is not None and not objects:
            return scene[None].copy()
        return refinement.local_moves(scene, *self.steps, objects=objects)

    def move_request(self) -> dict | None:
        """With ``hold``: each proposal's ``bases``, the scene it was drawn from; else None."""
        if not self.hold:
            return None
        return {"bases": np.repeat(self.scenes, self._counts, axis=0)}

    def update(self, scores: ShardResult) -> None:
        """Each scene takes its best candidate when it gains; the steps are halved when none does."""
        states, loglik = np.asarray(scores.best_states, np.float64), np.asarray(scores.best_loglik, np.float64)
        gained, start = False, 0
        for s, n in enumerate(self._counts):
            k = start + int(np.argmax(loglik[start : start + n]))
            start += n
            if loglik[k] > self.loglik[s]:
                self.scenes[s], self.loglik[s], gained = states[k], loglik[k], True
        self.rounds += 1
        if not gained:
            self.steps = (self.steps[0] / 2, self.steps[1] / 2)
