"""Annealed Gaussian diffusion of particles: position noise and small random rotations."""

from __future__ import annotations

import numpy as np

from pipeline.poses import quat_multiply, quat_normalize, rotvec_to_quat


def annealed_sigmas(iteration: int, sigma_pos: float, sigma_rot: float, anneal: float,
                    min_pos: float, min_rot: float) -> tuple[float, float]:
    """Diffusion standard deviations (m, rad) at an iteration (1-based): ``sigma * anneal**(t-1)``, floored."""
    f = anneal ** max(iteration - 1, 0)
    return max(sigma_pos * f, min_pos), max(sigma_rot * f, min_rot)


def diffuse(particles: np.ndarray, sigma_pos_m: float, sigma_rot_rad: float, rng: np.random.Generator,
            move_fraction: float = 1.0) -> np.ndarray:
    """Perturb every particle's object poses with Gaussian noise.

    Each object of a particle moves with probability ``move_fraction`` (at least one object of
    each particle moves); a moving object gets ``N(0, sigma_pos^2 I)`` added to its position
    and is turned by a rotation vector drawn from ``N(0, sigma_rot^2 I)`` (world frame).

    Parameters
    ----------
    particles : (n, m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    sigma_pos_m, sigma_rot_rad : float
    rng : numpy.random.Generator
    move_fraction : float in (0, 1]

    Returns
    -------
    (n, m, 7) float64
    """
    particles = np.asarray(particles, dtype=np.float64)
    n, m, _ = particles.shape
    move = rng.random((n, m)) < move_fraction
    forced = rng.integers(0, m, size=n)
    move[np.arange(n), forced] |= ~move.any(axis=1)
    dpos = rng.normal(0.0, sigma_pos_m, (n, m, 3))
    drot = rng.normal(0.0, sigma_rot_rad, (n, m, 3))
    out = particles.copy()
    out[..., :3] += np.where(move[..., None], dpos, 0.0)
    dq = rotvec_to_quat(np.where(move[..., None], drot, 0.0))
    out[..., 3:7] = quat_normalize(quat_multiply(dq, particles[..., 3:7]))
    return out
