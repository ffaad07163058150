"""Metropolis-Hastings over scene hypotheses with physical projection before each acceptance test."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from plausible.pipeline.geometry.transforms import quat_multiply, quat_normalize, rotvec_to_quat


def single_site_proposal(
    state: np.ndarray, rng: np.random.Generator, sigma_pos_m: float, sigma_rot_rad: float
) -> np.ndarray:
    """Perturb one object, chosen uniformly, of a scene (m, 7) with a symmetric Gaussian move."""
    out = np.array(state, dtype=np.float64, copy=True)
    j = rng.integers(0, len(out))
    out[j, :3] += rng.normal(0.0, sigma_pos_m, 3)
    out[j, 3:7] = quat_normalize(quat_multiply(rotvec_to_quat(rng.normal(0.0, sigma_rot_rad, 3)), out[j, 3:7]))
    return out


def metropolis_hastings(
    state: np.ndarray,
    loglik: float,
    settled: bool,
    score: Callable[[np.ndarray], tuple[np.ndarray, float, bool]],
    n_steps: int,
    rng: np.random.Generator,
    sigma_pos_m: float,
    sigma_rot_rad: float,
) -> dict:
    """Run a single-site MH chain whose every proposal is physically projected, then scored.

    Parameters
    ----------
    state : (m, 7) float64
        The chain's current (projected) scene, with its ``loglik`` and ``settled`` flag.
    score : callable
        ``score(proposal) -> (projected (m, 7), loglik, settled)``: projection and likelihood.
    n_steps : int
        Proposals to make (each costs one evaluation).
    rng : numpy.random.Generator

    Returns
    -------
    dict
        ``state``, ``loglik``, ``settled``: the chain's last state; ``best_state``,
        ``best_loglik``, ``best_settled``: the most likely state visited; ``accepted``: count.
    """
    cur, cur_ll, cur_ok = np.asarray(state, dtype=np.float64), float(loglik), bool(settled)
    best, best_ll, best_ok = cur.copy(), cur_ll, cur_ok
    accepted = 0
    for _ in range(n_steps):
        proj, ll, ok = score(single_site_proposal(cur, rng, sigma_pos_m, sigma_rot_rad))
        if np.log(rng.random()) < ll - cur_ll:  # symmetric proposal: the ratio is the likelihood's
            cur, cur_ll, cur_ok = proj, float(ll), bool(ok)
            accepted += 1
            if cur_ll > best_ll:
                best, best_ll, best_ok = cur.copy(), cur_ll, cur_ok
    return {
        "state": cur,
        "loglik": cur_ll,
        "settled": cur_ok,
        "best_state": best,
        "best_loglik": best_ll,
        "best_settled": best_ok,
        "accepted": accepted,
    }
