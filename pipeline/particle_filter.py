"""The physics-informed particle filter (PI-PF) as a state machine: propose, then update with scores.

The filter never evaluates particles itself: a driver asks it for the particles of the
next iteration (:meth:`ParticleFilter.proposals`), has them physically projected, rendered
and scored anywhere (serially, or sharded across Ray actors), and hands the results back
(:meth:`ParticleFilter.update`). The same object therefore drives the serial reference path
and the distributed one, and both give the same estimates from the same seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import diffusion, proposals, resampling, seeding
from pipeline.config import FilterConfig

_MOVE_STREAM = 0  # sub-stream tags of an image's seed sequence
_RESAMPLE_STREAM = 1
_INIT_STREAM = 2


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


class ParticleFilter:
    """PI-PF over scenes of ``m`` objects with ``n`` particles.

    Parameters
    ----------
    config : FilterConfig
    points_world : (k, 3) float64
        Observed points above the support plane (world, m): where proposals put objects.
    half_extents : (m, 3) float64
        Half sizes of each object instance's bounding box (m).
    seed : numpy.random.SeedSequence
        The image's seed (see :func:`pipeline.seeding.image_seed`); particle ``i`` of
        iteration ``t`` draws from its own stream ``(t, i)``.
    """

    def __init__(self, config: FilterConfig, points_world: np.ndarray, half_extents: np.ndarray,
                 seed: np.random.SeedSequence):
        self.config = config
        self.seed = seed
        self.iteration = 0
        self.points = np.asarray(points_world, dtype=np.float64)
        self.half_extents = np.asarray(half_extents, dtype=np.float64)
        if len(self.points) == 0:
            raise ValueError("no observed points above the support plane")
        cfg = config
        self._initial = np.stack([
            proposals.propose_scene(self.points, self.half_extents, seeding.stream(seed, _INIT_STREAM, i),
                                    cfg.hidden_prob, cfg.explain_tol_m)
            for i in range(cfg.n_particles)])
        self.history: list[IterationRecord] = []
        self.best_state: np.ndarray | None = None
        self.best_loglik = -np.inf
        self.best_settled = False
        self.n_evaluations = 0
        self.converged = False
        self._pending_sigmas = (0.0, 0.0)

    @property
    def n_particles(self) -> int:
        """Particles per iteration."""
        return self._initial.shape[0]

    @property
    def done(self) -> bool:
        """True once converged or out of iterations."""
        return self.converged or self.iteration > self.config.max_iterations

    def proposals(self) -> np.ndarray:
        """Particles (n, m, 7) to project and score in this iteration.

        Iteration 0 returns the initial particles; later ones resample the previous
        iteration's scored particles by their tempered weights (systematic) and move them:
        mostly the annealed Gaussian diffusion, sometimes a data-driven re-placement or flip
        of one object (:func:`pipeline.proposals.perturb_scene`).
        """
        if self.iteration == 0:
            self._pending_sigmas = (0.0, 0.0)
            return self._initial.copy()
        prev = self.history[-1]
        # Elitism: the best scene seen so far joins the pool it resamples from.
        pool = np.concatenate([prev.particles, self.best_state[None]])
        pool_ll = np.append(prev.loglik, self.best_loglik)
        beta = resampling.tempering_exponent(pool_ll, self.config.target_ess)
        w = resampling.normalized_weights(pool_ll, beta)
        idx = resampling.systematic_resample(w, seeding.stream(self.seed, _RESAMPLE_STREAM, self.iteration),
                                            self.n_particles)
        cfg = self.config
        s_pos, s_rot = diffusion.annealed_sigmas(self.iteration, cfg.sigma_pos_m, cfg.sigma_rot_rad, cfg.anneal,
                                                 cfg.min_sigma_pos_m, cfg.min_sigma_rot_rad)
        self._pending_sigmas = (s_pos, s_rot)
        return np.stack([
            proposals.perturb_scene(pool[j], self.points, self.half_extents,
                                    seeding.stream(self.seed, _MOVE_STREAM, self.iteration, i), s_pos, s_rot,
                                    cfg.move_fraction, cfg.jump_prob, cfg.flip_prob, cfg.hidden_prob,
                                    cfg.explain_tol_m, cfg.turn_prob)
            for i, j in enumerate(idx)])

    def update(self, particles: np.ndarray, loglik: np.ndarray, settled: np.ndarray | None = None) -> IterationRecord:
        """Take this iteration's scored particles.

        Parameters
        ----------
        particles : (n, m, 7) float64
            The physically projected particles (the proposals themselves without projection).
        loglik : (n,) float64
        settled : (n,) bool, optional
            Whether each projection came to rest.
        """
        particles = np.asarray(particles, dtype=np.float64)
        loglik = np.asarray(loglik, dtype=np.float64)
        settled = np.ones(len(loglik), bool) if settled is None else np.asarray(settled, bool)
        self.n_evaluations += len(loglik)
        k = int(np.argmax(loglik))
        previous_best = self.best_loglik
        if loglik[k] > self.best_loglik:
            self.best_loglik, self.best_state, self.best_settled = float(loglik[k]), particles[k].copy(), bool(settled[k])
        beta = resampling.tempering_exponent(loglik, self.config.target_ess)
        ess = resampling.effective_sample_size(resampling.normalized_weights(loglik, beta))
        rec = IterationRecord(self.iteration, particles, loglik, settled, self.best_loglik, beta, ess,
                              *self._pending_sigmas)
        self.history.append(rec)
        self._check_convergence(previous_best)
        self.iteration += 1
        return rec

    def _check_convergence(self, previous_best: float) -> None:
        cfg = self.config
        if self.iteration < cfg.min_iterations or len(self.history) <= cfg.patience:
            return
        then = self.history[-1 - cfg.patience].best_loglik
        self.converged = self.best_loglik - then < cfg.tol_loglik

    def estimate(self) -> tuple[np.ndarray, float]:
        """The most likely particle seen so far, (m, 7), and its log-likelihood."""
        if self.best_state is None:
            raise RuntimeError("no particle has been scored yet")
        return self.best_state.copy(), self.best_loglik
