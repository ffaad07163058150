"""The annealing schedule of the particles' Gaussian diffusion.

The moves themselves are in :mod:`plausible.pipeline.pose.proposals`.
"""

from __future__ import annotations


def annealed_sigmas(
    iteration: int, sigma_pos: float, sigma_rot: float, anneal: float, min_pos: float, min_rot: float
) -> tuple[float, float]:
    """Diffusion standard deviations (m, rad) at an iteration (1-based): ``sigma * anneal**(t-1)``, floored."""
    f = anneal ** max(iteration - 1, 0)
    return max(sigma_pos * f, min_pos), max(sigma_rot * f, min_rot)
