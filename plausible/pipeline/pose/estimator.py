"""What every pose estimator offers the drivers: propose hypotheses, take their scores, give the estimate.

The drivers (serial or Ray) never know which method runs: they ask :meth:`Estimator.proposals`
for the scene hypotheses of the next round, have them projected, rendered and scored by the
workers, hand the scores back with :meth:`Estimator.update`, and stop when
:attr:`Estimator.done`. Every estimator is a list of stages
(:class:`plausible.pipeline.pose.search.StagedSearch`):
:class:`plausible.pipeline.pose.particle_filter.ParticleFilter` (PI-PF, PI-MCPF, PI-MCMC, PF),
:class:`plausible.pipeline.pose.tracking.SceneTracker` (a tracked frame of a sequence) and
:class:`plausible.pipeline.pose.icp.RegistrationEstimator` (ICP); each takes the image's
:class:`plausible.pipeline.pose.evidence.SceneEvidence`, and
:data:`plausible.pipeline.pose.methods.METHODS` says which one a method builds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from plausible.pipeline.pose.scores import ShardResult


@dataclass
class IterationRecord:
    """What one iteration saw: the scored particles and the filter's state after them."""

    iteration: int
    particles: np.ndarray  # (n, m, 7) projected poses that were scored
    loglik: np.ndarray  # (n,)
    settled: np.ndarray  # (n,) bool
    best_loglik: float  # best over all iterations so far
    beta: float  # tempering exponent used to resample from these particles
    ess: float  # effective sample size of the tempered weights
    sigma_pos_m: float  # diffusion that produced these particles (0 for the initial set)
    sigma_rot_rad: float
    best_state: np.ndarray | None = None  # (m, 7) most likely scene so far
    evaluations: int = 0  # particle evaluations so far
    phase: str = "filter"  # the name of the stage that proposed these particles (``Stage.name``): "assignment"
    #                        (the support tree), "filter",
    #                        "refinement", "sweep"; a tracked frame's "carry"; ICP's "registration"


class Estimator(Protocol):
    """The protocol of a pose estimator over scenes of ``m`` objects."""

    iteration: int  # rounds scored so far
    n_evaluations: int  # particle evaluations spent
    converged: bool  # stopped because the estimate stopped improving
    best_settled: bool  # the estimate's projection came to rest
    history: list[IterationRecord]  # one record per round
    phases: dict[str, str]  # each phase its records name (IterationRecord.phase), with what the phase log says
    searched: np.ndarray  # (m,) bool: objects searched globally (a tracked frame's suspects; else all)

    @property
    def done(self) -> bool:
        """True once no more rounds are needed."""

    def proposals(self) -> np.ndarray:
        """(n, m, 7) float64 world poses to project and score in this round."""

    def move_request(self) -> dict | None:
        """Per-particle MH moves the workers run after projecting the proposals, or None."""

    def update(self, scores: ShardResult) -> IterationRecord:
        """Take the round's scores (in the proposals' order)."""

    def estimate(self) -> tuple[np.ndarray, float]:
        """The most likely scene (m, 7) seen so far and its log-likelihood."""

    def present(self) -> np.ndarray:
        """(m,) bool: which objects the estimate says are present (a tracked frame's objects away are not)."""

    def margins(self) -> np.ndarray:
        """(m,) log-likelihood margin of each object's place in the estimate over the best scored
        scene that puts it elsewhere (NaN where the method scored no alternatives)."""
