"""Importance weights, effective sample size, tempering and systematic resampling."""

from __future__ import annotations

import numpy as np


def normalized_weights(loglik: np.ndarray, beta: float = 1.0) -> np.ndarray:
    """Weights proportional to ``exp(beta * loglik)``, summing to one.

    Parameters
    ----------
    loglik : (n,) float64
        Log-likelihoods; ``-inf`` entries get weight 0.
    beta : float
        Tempering exponent in [0, 1].

    Returns
    -------
    (n,) float64
    """
    ll = beta * np.asarray(loglik, dtype=np.float64)
    finite = np.isfinite(ll)
    if not np.any(finite):
        return np.full(ll.shape, 1.0 / ll.size)
    w = np.where(finite, np.exp(ll - np.max(ll[finite])), 0.0)
    return w / w.sum()


def effective_sample_size(weights: np.ndarray) -> float:
    """``1 / sum(w^2)`` of normalised weights (n,): n for uniform, 1 for a single particle."""
    w = np.asarray(weights, dtype=np.float64)
    return float(1.0 / np.sum(w * w))


def tempering_exponent(loglik: np.ndarray, target_ess_fraction: float, iterations: int = 50) -> float:
    """The largest ``beta`` in (0, 1] whose weights keep ``ESS >= target * n`` (bisection).

    Annealed particle filtering: the raw likelihood of a depth image is so peaked that one
    particle takes all the weight; tempering keeps the population diverse.

    Parameters
    ----------
    loglik : (n,) float64
    target_ess_fraction : float in (0, 1]

    Returns
    -------
    float
    """
    n = len(loglik)
    target = target_ess_fraction * n
    if effective_sample_size(normalized_weights(loglik, 1.0)) >= target:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if effective_sample_size(normalized_weights(loglik, mid)) >= target:
            lo = mid
        else:
            hi = mid
    return max(lo, 1e-12)


def systematic_resample(weights: np.ndarray, rng: np.random.Generator, n_out: int | None = None) -> np.ndarray:
    """Indices drawn by systematic resampling: one uniform offset, evenly spaced pointers.

    Parameters
    ----------
    weights : (k,) float64
        Normalised weights.
    rng : numpy.random.Generator
    n_out : int, optional
        How many to draw (default ``k``).

    Returns
    -------
    (n_out,) int64
        Indices into the particles, sorted; particle ``i`` appears ``floor(n_out w_i)`` or
        ``ceil(n_out w_i)`` times.
    """
    w = np.asarray(weights, dtype=np.float64)
    n = len(w) if n_out is None else int(n_out)
    positions = (rng.random() + np.arange(n)) / n
    cdf = np.cumsum(w)
    cdf[-1] = 1.0
    return np.searchsorted(cdf, positions, side="right").astype(np.int64)
