"""The physics-informed particle filter (PI-PF) as a state machine: propose, then update with scores.

The filter never evaluates particles itself: a driver asks it for the particles of the
next iteration (:meth:`ParticleFilter.proposals`), has them physically projected, rendered
and scored anywhere (serially, or sharded across Ray actors), and hands the results back
(:meth:`ParticleFilter.update`). The same object therefore drives the serial reference path
and the distributed one, and both give the same estimates from the same seed.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.geometry import symmetry
from plausible.pipeline.pose import ambiguity, diffusion, proposals, refinement, resampling, segments, sweep
from plausible.pipeline.pose.config import FilterConfig
from plausible.pipeline.pose.estimator import IterationRecord
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.hypotheses import Hypotheses, hypothesis_moves, seed_scenes
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.seeding import Stream


def _subset(rec: IterationRecord, keep: np.ndarray) -> IterationRecord:
    """The record restricted to particles ``keep``."""
    from dataclasses import replace

    return replace(rec, particles=rec.particles[keep], loglik=rec.loglik[keep], settled=rec.settled[keep])


class ParticleFilter:
    """PI-PF over scenes of ``m`` objects with ``n`` particles.

    Parameters
    ----------
    config : FilterConfig
    points_world : (k, 3) float64
        Observed points above the support plane (world, m): where proposals put objects.
    half_extents : (m, 3) float64
        Half sizes of each object instance's bounding box (m).
    camera_world : (3,) float64, optional
        Camera centre in the world frame (for proposals aligned with visible surfaces).
    seed : numpy.random.SeedSequence
        The image's seed (see :func:`plausible.pipeline.seeding.image_seed`); particle ``i`` of
        iteration ``t`` draws from its own stream ``(t, i)``.
    patches : segments.FacePatches, optional
        Planar patches of the observed surface: placements on the ones matching an object's
        faces (``FilterConfig.segment_prob``).
    symmetries : list of (s, 3, 3) float64, optional
        Each object's symmetry rotations (:func:`plausible.pipeline.geometry.symmetry.object_symmetries`),
        for telling distinct hypotheses apart; default: those of its bounding box.
    rests : list, optional
        Per object, None (a box: it rests on its faces) or its stable resting rotations and their
        probabilities, ((n, 3, 3), (n,)) float64: the orientations placements and flips draw.
    hypotheses : hypotheses.Hypotheses, optional
        Per object, its poses fitted to the observed segments: ``hypothesis_share`` of the initial
        particles draw from them, and the refinement tries each object at each of them.
    """

    def __init__(
        self,
        config: FilterConfig,
        points_world: np.ndarray,
        half_extents: np.ndarray,
        seed: np.random.SeedSequence,
        camera_world: np.ndarray | None = None,
        patches: segments.FacePatches | None = None,
        symmetries: list | None = None,
        rests: list | None = None,
        hypotheses: Hypotheses | None = None,
    ):
        self.config = config
        self.hypotheses = hypotheses
        self.evidence = SceneEvidence.of(
            points_world, half_extents, camera_world, patches, rests, use_patches=config.segment_prob > 0
        )
        if len(self.evidence.points) == 0:
            raise ValueError("no observed points above the support plane")
        self.seed = seed
        self.iteration = 0
        self._initial = np.stack(
            [
                proposals.propose_scene(self.evidence, seeding.stream(seed, Stream.INIT, i), config)
                for i in range(config.n_particles * config.initial_factor)
            ]
        )
        if hypotheses is not None and config.hypothesis_share > 0:
            draws = seeding.stream(seed, Stream.HYPOTHESIS_DRAWS)
            self._initial = seed_scenes(self._initial, hypotheses, draws, config.hypothesis_share)
        self.history: list[IterationRecord] = []
        self.best_state: np.ndarray | None = None
        self.best_loglik = -np.inf
        self.best_settled = False
        self.n_evaluations = 0
        self.converged = False
        self._pending_sigmas = (0.0, 0.0)
        self.refining = False  # in the local-refinement phase after the filter
        self.refine_done = config.refine_iterations <= 0
        self._refine_steps = (config.refine_step_m, config.refine_step_rad)
        self._refine_count = 0
        self._bases: np.ndarray | None = None  # (n, m, 7) with hold_unmoved: the scene each proposal was drawn from
        self.sweep: sweep.ObjectSweep | None = None  # the object-wise sweep in progress ...
        self._sweeps_done = 0  # ... and the sweeps finished
        # the best distinct scenes scored, for the estimate's per-object margins
        if symmetries is None:
            symmetries = [symmetry.box_symmetries(2.0 * h) for h in self.evidence.half_extents]
        self.archive = ambiguity.HypothesisArchive(symmetries)

    @property
    def points(self) -> np.ndarray:
        """(k, 3) float64 observed points above the support plane (world, m)."""
        return self.evidence.points

    @property
    def half_extents(self) -> np.ndarray:
        """(m, 3) float64 half sizes of the objects' bounding boxes (m)."""
        return self.evidence.half_extents

    @property
    def n_particles(self) -> int:
        """Particles per iteration (the initial iteration has ``initial_factor`` times more)."""
        return self.config.n_particles

    @property
    def filter_done(self) -> bool:
        """True once the filter converged or ran out of iterations."""
        return self.converged or self.iteration > self.config.max_iterations

    @property
    def sweeps_done(self) -> bool:
        """True once the object-wise sweeps after the refinement (``FilterConfig.sweeps``) are over
        (at once without a refinement: ``refine_iterations`` 0 turns both off)."""
        return self._sweeps_done >= self.config.sweeps or self.config.refine_iterations <= 0

    @property
    def done(self) -> bool:
        """True once the filter, the refinement and the sweeps after it are over."""
        return self.filter_done and self.refine_done and self.sweeps_done

    def proposals(self) -> np.ndarray:
        """Particles (n, m, 7) to project and score in this iteration.

        Iteration 0 returns the initial particles; later ones resample the previous
        iteration's scored particles by their tempered weights (systematic) and move them:
        mostly the annealed Gaussian diffusion, sometimes a data-driven re-placement or flip
        of one object (:func:`plausible.pipeline.pose.proposals.perturb_scene`); PI-MCMC's
        chains continue where they stopped; after the filter, the refinement's candidates.
        """
        self._bases = None
        if self.filter_done and self.refine_done:
            cands = self._sweep_candidates()
            self._hold_from(self.sweep.state, len(cands))
            return cands
        if self.filter_done:
            cands = self._refinement_candidates()
            self._hold_from(self.best_state, len(cands))
            return cands
        if self.iteration == 0:
            cfg = self.config
            self._pending_sigmas = (cfg.sigma_pos_m, cfg.sigma_rot_rad) if cfg.mcmc_steps else (0.0, 0.0)
            return self._initial.copy()
        if not self.config.resample:
            return self._continued_chains()
        return self._resampled_and_moved()

    def _annealed_sigmas(self) -> tuple[float, float]:
        """This iteration's diffusion sigmas (m, rad)."""
        cfg = self.config
        return diffusion.annealed_sigmas(
            self.iteration, cfg.sigma_pos_m, cfg.sigma_rot_rad, cfg.anneal, cfg.min_sigma_pos_m, cfg.min_sigma_rot_rad
        )

    def _hold_from(self, scene: np.ndarray, n: int) -> None:
        """With ``FilterConfig.hold_unmoved``: all ``n`` proposals were drawn from ``scene`` (m, 7)."""
        if self.config.hold_unmoved:
            self._bases = np.repeat(scene[None], n, axis=0)

    def _refinement_candidates(self) -> np.ndarray:
        """The refinement of the best scene: its local moves, and every ``refine_global_every``
        rounds (from the first) its global ones (:mod:`plausible.pipeline.pose.refinement`) and
        its objects' hypotheses."""
        cfg = self.config
        self.refining = True
        self._pending_sigmas = (0.0, 0.0)
        cands = refinement.local_moves(self.best_state, *self._refine_steps)
        if cfg.refine_global_every > 0 and self._refine_count % cfg.refine_global_every == 0:
            if self.hypotheses is not None:  # each object at each of its fitted poses
                cands = np.concatenate([cands, hypothesis_moves(self.best_state, self.hypotheses)])
            rng = seeding.stream(self.seed, Stream.REFINE, self.iteration)
            cands = np.concatenate([cands, refinement.global_moves(self.best_state, self.evidence, rng, cfg)])
        return cands

    def _sweep_candidates(self) -> np.ndarray:
        """The object-wise sweep's scenes (:mod:`plausible.pipeline.pose.sweep`), from the best scene."""
        self.refining = True
        self._pending_sigmas = (0.0, 0.0)
        if self.sweep is None:
            self.sweep = sweep.ObjectSweep(
                self.best_state,
                self.best_loglik,
                self.evidence,
                self.config,
                self.seed,
                self.hypotheses,
                index=self._sweeps_done,
            )
        return self.sweep.proposals()

    def _continued_chains(self) -> np.ndarray:
        """PI-MCMC: each chain continues from where it stopped (after the initial iteration, the
        chains start from the best of the initial draws)."""
        if len(self.history) == 1 and len(self._initial) > self.n_particles:
            keep = np.argsort(-self.history[0].loglik)[: self.n_particles]
            self.history[0] = _subset(self.history[0], keep)
        self._pending_sigmas = self._annealed_sigmas()
        return self.history[-1].particles.copy()

    def _resampled_and_moved(self) -> np.ndarray:
        """The previous particles and the best scene so far (elitism) resampled by their tempered
        weights (systematic), each moved by :func:`plausible.pipeline.pose.proposals.perturb_scene`."""
        prev = self.history[-1]
        pool = np.concatenate([prev.particles, self.best_state[None]])
        pool_ll = np.append(prev.loglik, self.best_loglik)
        beta = resampling.tempering_exponent(pool_ll, self.config.target_ess)
        w = resampling.normalized_weights(pool_ll, beta)
        idx = resampling.systematic_resample(
            w, seeding.stream(self.seed, Stream.RESAMPLE, self.iteration), self.n_particles
        )
        self._pending_sigmas = self._annealed_sigmas()
        if self.config.hold_unmoved:
            self._bases = pool[idx]
        streams = (seeding.stream(self.seed, Stream.MOVE, self.iteration, i) for i in range(len(idx)))
        return np.stack(
            [
                proposals.perturb_scene(pool[j], self.evidence, rng, self.config, *self._pending_sigmas)
                for j, rng in zip(idx, streams)
            ]
        )

    def move_request(self) -> dict | None:
        """What the evaluator does besides projecting and scoring this iteration's proposals: the
        per-particle MH moves (PI-MCPF, PI-MCMC: ``steps``, sigmas and one seed per particle), and
        with ``FilterConfig.hold_unmoved`` each proposal's ``bases``, the projected scene it was
        drawn from (its unmoved objects are held still); None when neither applies."""
        req = {}
        if self.config.mcmc_steps and self.iteration > 0 and not self.refining:  # those are only scored
            req = {
                "steps": int(self.config.mcmc_steps),
                "sigma_pos_m": self._pending_sigmas[0],
                "sigma_rot_rad": self._pending_sigmas[1],
                "seeds": seeding.particle_seeds(self.seed, self.iteration, self.n_particles),
            }
        if self._bases is not None:
            req["bases"] = self._bases
        return req or None

    def update(self, scores: ShardResult) -> IterationRecord:
        """Take this iteration's scored particles (the proposals' order).

        Parameters
        ----------
        scores : ShardResult
            The physically projected particles (the proposals themselves without projection),
            their log-likelihoods, whether each came to rest, the evaluations spent, and the most
            likely state each particle's MH chain visited (see :meth:`ShardResult.from_scores`
            for particles scored once).
        """
        particles, loglik, settled = scores.states, scores.loglik, scores.settled
        best_states, best_loglik, best_settled = scores.best_states, scores.best_loglik, scores.best_settled
        self.n_evaluations += int(scores.evaluations)
        self.archive.add(best_states, best_loglik)
        k = int(np.argmax(best_loglik))
        previous_best = self.best_loglik
        if best_loglik[k] > self.best_loglik:
            self.best_loglik, self.best_state = float(best_loglik[k]), np.array(best_states[k], dtype=np.float64)
            self.best_settled = bool(best_settled[k])
        if self.sweep is not None:
            self._update_sweep(scores)
        elif self.refining:
            self._refine_count += 1
            if not self.best_loglik > previous_best:
                self._refine_steps = (self._refine_steps[0] / 2, self._refine_steps[1] / 2)
            self.refine_done = (
                self._refine_count >= self.config.refine_iterations
                or self._refine_steps[0] < self.config.refine_min_step_m
            )
        beta = resampling.tempering_exponent(loglik, self.config.target_ess)
        ess = resampling.effective_sample_size(resampling.normalized_weights(loglik, beta))
        rec = IterationRecord(
            self.iteration,
            particles,
            loglik,
            settled,
            self.best_loglik,
            beta,
            ess,
            *self._pending_sigmas,
            best_state=self.best_state.copy(),
            evaluations=self.n_evaluations,
            phase="refinement" if self.refining else "filter",
        )
        self.history.append(rec)
        if not self.refining:
            self._check_convergence(previous_best)
        self.iteration += 1
        return rec

    def _update_sweep(self, scores: ShardResult) -> None:
        """Hand the sweep its scores; once it has swept every object, count it."""
        self.sweep.update(scores.best_states, scores.best_loglik)
        if self.sweep.done:
            self.sweep = None
            self._sweeps_done += 1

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

    def present(self) -> np.ndarray:
        """(m,) bool: which objects are in the estimate's scene: every one (the filter places them all)."""
        return np.ones(len(self.evidence.half_extents), bool)

    def margins(self) -> np.ndarray:
        """(m,) float64 log-likelihood margin of each object's place in the estimate over the best
        scored scene that puts it elsewhere (:mod:`plausible.pipeline.pose.ambiguity`)."""
        return self.archive.margins(*self.estimate())
