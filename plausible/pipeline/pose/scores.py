"""The scores of a batch of particles, as a worker returns them and an estimator takes them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ShardResult:
    """Scored particles: the ``k`` particles of one shard, or a whole iteration's after :meth:`concat`.

    Attributes
    ----------
    states : (k, m, 7) float64
        Projected world poses (the MH chains' last states when moves ran).
    loglik : (k,) float64
    settled : (k,) bool
        Whether each projection came to rest.
    best_states : (k, m, 7) float64
        The most likely state each particle visited (its MH chain's best; ``states`` without moves).
    best_loglik : (k,) float64
    best_settled : (k,) bool
    evaluations : int
        Particle evaluations spent (``k`` without MH moves).
    accepted : int
        MH moves accepted.
    physics_s, render_s, likelihood_s : float
        Seconds spent in each stage.
    """

    states: np.ndarray
    loglik: np.ndarray
    settled: np.ndarray
    best_states: np.ndarray
    best_loglik: np.ndarray
    best_settled: np.ndarray
    evaluations: int = 0
    accepted: int = 0
    physics_s: float = 0.0
    render_s: float = 0.0
    likelihood_s: float = 0.0

    ARRAYS = ("states", "loglik", "settled", "best_states", "best_loglik", "best_settled")
    COUNTS = ("evaluations", "accepted", "physics_s", "render_s", "likelihood_s")

    @classmethod
    def empty(cls, k: int, m: int) -> ShardResult:
        """A result of ``k`` particles of ``m`` objects to fill in."""
        return cls(
            np.empty((k, m, 7)), np.empty(k), np.ones(k, bool), np.empty((k, m, 7)), np.empty(k), np.ones(k, bool)
        )

    @classmethod
    def concat(cls, shards: list[ShardResult]) -> ShardResult:
        """The shards' particles in shard order; counts and seconds added up."""
        arrays = {a: np.concatenate([getattr(s, a) for s in shards]) for a in cls.ARRAYS}
        counts = {c: sum(getattr(s, c) for s in shards) for c in cls.COUNTS}
        return cls(**arrays, **counts)

    @classmethod
    def from_scores(cls, states: np.ndarray, loglik: np.ndarray, settled: np.ndarray | None = None) -> ShardResult:
        """Particles scored once each, without MH moves (their best state is their state)."""
        states = np.asarray(states, dtype=np.float64)
        loglik = np.asarray(loglik, dtype=np.float64)
        settled = np.ones(len(loglik), bool) if settled is None else np.asarray(settled, bool)
        return cls(states, loglik, settled, states, loglik, settled, evaluations=len(loglik))
