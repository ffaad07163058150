"""The physics-informed particle filter (PI-PF): the search ``[support tree, filter, refinement, sweeps]``.

The filter never evaluates particles itself: a driver asks it for the particles of the
next iteration (:meth:`ParticleFilter.proposals`), has them physically projected, rendered
and scored anywhere (serially, or sharded across Ray actors), and hands the results back
(:meth:`ParticleFilter.update`). The same object therefore drives the serial reference path
and the distributed one, and both give the same estimates from the same seed.

:class:`ParticleFilter` is a :class:`plausible.pipeline.pose.search.StagedSearch` of up to four kinds
of stage: with ``SupportTreeConfig.beam`` > 0 first the support tree
(:class:`plausible.pipeline.pose.support_tree.SupportTree`, phase ``assignment``), whose complete
scenes start the filter; the particle filter itself (:class:`FilterStage`, phase ``filter``), then the pattern search
of the best scene (:class:`plausible.pipeline.pose.search.PatternSearch`, phase ``refinement``), then
``SweepConfig.sweeps`` object-wise sweeps (:class:`plausible.pipeline.pose.sweep.ObjectSweep`, phase
``sweep``); without a refinement (``PatternSearchConfig.rounds`` 0) there is no sweep either.
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.geometry import symmetry
from plausible.pipeline.pose import ambiguity, diffusion, resampling
from plausible.pipeline.pose.config import (
    FilterConfig,
    PatternSearchConfig,
    ProposalConfig,
    SupportTreeConfig,
    SweepConfig,
)
from plausible.pipeline.pose.estimator import IterationRecord
from plausible.pipeline.pose.evidence import SceneEvidence, require_points
from plausible.pipeline.pose.hypotheses import Hypotheses, hypothesis_moves, seed_scenes
from plausible.pipeline.pose.proposals import perturb_scene, propose_scene
from plausible.pipeline.pose.refinement import global_moves
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import PatternSearch, StagedSearch
from plausible.pipeline.pose.support_tree import SupportTree
from plausible.pipeline.pose.sweep import ObjectSweep
from plausible.pipeline.seeding import Stream


def _subset(rec: IterationRecord, keep: np.ndarray) -> IterationRecord:
    """The record restricted to particles ``keep``."""
    from dataclasses import replace

    return replace(rec, particles=rec.particles[keep], loglik=rec.loglik[keep], settled=rec.settled[keep])


class FilterStage:
    """The particle filter proper, the first stage of PI-PF (phase ``filter``): the initial draw, then
    iterations of resampling and moves until it converges or runs out of iterations.

    Parameters
    ----------
    config : FilterConfig
    proposals : ProposalConfig
    evidence : SceneEvidence
    seed : numpy.random.SeedSequence
        The image's seed; particle ``i`` of iteration ``t`` draws from its own stream ``(t, i)``.
    hypotheses : Hypotheses, optional
        ``hypothesis_share`` of the initial particles draw each object from its fitted poses.
    """

    name = "filter"
    text = "filter"

    def __init__(
        self, config: FilterConfig, proposals_config: ProposalConfig, evidence: SceneEvidence, seed, hypotheses
    ):
        self.config, self.proposal_config, self.evidence, self.seed = config, proposals_config, evidence, seed
        n = config.n_particles * config.initial_factor
        self.initial = np.stack(
            [propose_scene(evidence, seeding.stream(seed, Stream.INIT, i), proposals_config) for i in range(n)]
        )
        if hypotheses is not None and config.hypothesis_share > 0:
            draws = seeding.stream(seed, Stream.HYPOTHESIS_DRAWS)
            self.initial = seed_scenes(self.initial, hypotheses, draws, config.hypothesis_share)
        self.converged = False
        self.sigmas = (0.0, 0.0)  # the diffusion of the pending proposals
        self._bases: np.ndarray | None = None  # (n, m, 7) with hold_unmoved: the scene each proposal was drawn from
        self.search: StagedSearch | None = None
        self._t0 = 0  # the search's iteration the filter began at

    def begin(self, search: StagedSearch) -> None:
        """The filter runs on ``search``'s iterations, history and best scene, its own iterations
        counted from now; the scenes earlier stages left (``search.starts``, the support tree's)
        replace the first of its initial particles."""
        self.search, self._t0 = search, search.iteration
        starts = np.asarray(search.starts, np.float64)[: len(self.initial)]
        if len(starts):
            self.initial = np.concatenate([starts, self.initial[len(starts) :]])  # (a driver may hold it read-only)

    @property
    def iteration(self) -> int:
        """The filter's own iteration (0: the initial draw)."""
        return self.search.iteration - self._t0

    @property
    def done(self) -> bool:
        """True once the filter converged or ran out of iterations."""
        return self.converged or self.iteration > self.config.max_iterations

    def proposals(self) -> np.ndarray:
        """Particles (n, m, 7) to project and score in this iteration.

        Iteration 0 returns the initial particles; later ones resample the previous
        iteration's scored particles by their tempered weights (systematic) and move them:
        mostly the annealed Gaussian diffusion, sometimes a data-driven re-placement or flip
        of one object (:func:`plausible.pipeline.pose.proposals.perturb_scene`); PI-MCMC's
        chains continue where they stopped.
        """
        self._bases = None
        cfg = self.config
        if self.iteration == 0:
            self.sigmas = (cfg.sigma_pos_m, cfg.sigma_rot_rad) if cfg.mcmc_steps else (0.0, 0.0)
            return self.initial.copy()
        if not cfg.resample:
            return self._continued_chains()
        return self._resampled_and_moved()

    def _annealed_sigmas(self) -> tuple[float, float]:
        """This iteration's diffusion sigmas (m, rad)."""
        cfg = self.config
        return diffusion.annealed_sigmas(
            self.iteration,
            cfg.sigma_pos_m,
            cfg.sigma_rot_rad,
            cfg.anneal,
            cfg.min_sigma_pos_m,
            cfg.min_sigma_rot_rad,
        )

    def _continued_chains(self) -> np.ndarray:
        """PI-MCMC: each chain continues from where it stopped (after the initial iteration, the
        chains start from the best of the initial draws)."""
        history, t0 = self.search.history, self._t0
        if len(history) - t0 == 1 and len(self.initial) > self.config.n_particles:
            keep = np.argsort(-history[t0].loglik)[: self.config.n_particles]
            history[t0] = _subset(history[t0], keep)
        self.sigmas = self._annealed_sigmas()
        return history[-1].particles.copy()

    def _resampled_and_moved(self) -> np.ndarray:
        """The previous particles and the best scene so far (elitism) resampled by their tempered
        weights (systematic), each moved by :func:`plausible.pipeline.pose.proposals.perturb_scene`."""
        s, cfg = self.search, self.config
        prev = s.history[-1]
        pool = np.concatenate([prev.particles, s.best_state[None]])
        pool_ll = np.append(prev.loglik, s.best_loglik)
        beta = resampling.tempering_exponent(pool_ll, cfg.target_ess)
        w = resampling.normalized_weights(pool_ll, beta)
        idx = resampling.systematic_resample(
            w, seeding.stream(self.seed, Stream.RESAMPLE, self.iteration), cfg.n_particles
        )
        self.sigmas = self._annealed_sigmas()
        if cfg.hold_unmoved:
            self._bases = pool[idx]
        streams = (seeding.stream(self.seed, Stream.MOVE, self.iteration, i) for i in range(len(idx)))
        return np.stack(
            [
                perturb_scene(pool[j], self.evidence, rng, self.proposal_config, *self.sigmas)
                for j, rng in zip(idx, streams)
            ]
        )

    def move_request(self) -> dict | None:
        """What the evaluator does besides projecting and scoring this iteration's proposals: the
        per-particle MH moves (PI-MCPF, PI-MCMC: ``steps``, sigmas and one seed per particle), and
        with ``FilterConfig.hold_unmoved`` each proposal's ``bases``, the projected scene it was
        drawn from (its unmoved objects are held still); None when neither applies."""
        cfg, req = self.config, {}
        if cfg.mcmc_steps and self.iteration > 0:
            req = {
                "steps": int(cfg.mcmc_steps),
                "sigma_pos_m": self.sigmas[0],
                "sigma_rot_rad": self.sigmas[1],
                "seeds": seeding.particle_seeds(self.seed, self.iteration, cfg.n_particles),
            }
        if self._bases is not None:
            req["bases"] = self._bases
        return req or None

    def update(self, scores: ShardResult) -> None:
        """Converged: the best log-likelihood (the search's record of this iteration included) gained
        less than ``tol_loglik`` over the last ``patience`` iterations, after ``min_iterations``."""
        cfg, s = self.config, self.search
        if self.iteration < cfg.min_iterations or len(s.history) - self._t0 <= cfg.patience:
            return
        then = s.history[-1 - cfg.patience].best_loglik
        self.converged = s.best_loglik - then < cfg.tol_loglik


class ParticleFilter(StagedSearch):
    """PI-PF over scenes of ``m`` objects: the search ``[support tree, filter, refinement, sweeps]`` (module docstring).

    Parameters
    ----------
    evidence : SceneEvidence
        The image's observed points above the support plane, the objects' sizes, camera, patches and
        rests (world, m); ValueError without points.
    seed : numpy.random.SeedSequence
        The image's seed (see :func:`plausible.pipeline.seeding.image_seed`).
    config : FilterConfig
    proposals : ProposalConfig
    refinement : PatternSearchConfig
        The pattern search after the filter (``rounds`` 0: neither it nor the sweeps run).
    sweep : SweepConfig
    symmetries : list of (s, 3, 3) float64, optional
        Each object's symmetry rotations (:func:`plausible.pipeline.geometry.symmetry.object_symmetries`),
        for telling distinct hypotheses apart; default: those of its bounding box.
    hypotheses : hypotheses.Hypotheses, optional
        Per object, its poses fitted to the observed segments: ``hypothesis_share`` of the initial
        particles draw from them, and the refinement tries each object at each of them.
    tree : SupportTreeConfig, optional
        With one (``EstimatorConfig.tree``, the methods pass it) whose ``beam`` is > 0, the search begins
        with the support tree
        (:class:`plausible.pipeline.pose.support_tree.SupportTree`, phase ``assignment``), whose
        complete scenes start the filter.
    """

    def __init__(
        self,
        evidence: SceneEvidence,
        seed: np.random.SeedSequence,
        config: FilterConfig = FilterConfig(),
        proposals: ProposalConfig = ProposalConfig(),
        refinement: PatternSearchConfig = PatternSearchConfig(),
        sweep: SweepConfig = SweepConfig(),
        symmetries: list | None = None,
        hypotheses: Hypotheses | None = None,
        tree: SupportTreeConfig | None = None,
    ):
        self.evidence = require_points(evidence)
        self.config, self.proposal_config, self.refinement = config, proposals, refinement
        self.seed, self.hypotheses = seed, hypotheses
        if symmetries is None:
            symmetries = [symmetry.box_symmetries(2.0 * h) for h in evidence.half_extents]
        self.archive = ambiguity.HypothesisArchive(symmetries)  # the best distinct scenes, for the margins
        self.filter = FilterStage(config, proposals, evidence, seed, hypotheses)
        stages = [SupportTree(evidence, tree, proposals, seed, hypotheses)] if tree and tree.beam > 0 else []
        stages.append(self.filter)
        if refinement.rounds > 0:
            hold = config.hold_unmoved
            stages.append(PatternSearch(refinement, global_moves=self._global_moves, hold=hold))
            stages += [
                ObjectSweep(evidence, sweep, proposals, seed, hyps=hypotheses, index=i, hold=hold)
                for i in range(sweep.sweeps)
            ]
        super().__init__(stages, len(evidence.half_extents), config.target_ess)

    @property
    def converged(self) -> bool:
        """The filter stopped because its estimate stopped improving."""
        return self.filter.converged

    def _global_moves(self, scene: np.ndarray) -> np.ndarray:
        """The refinement's global candidates (c, m, 7) of ``scene``: each object at each of its fitted
        poses, then :func:`plausible.pipeline.pose.refinement.global_moves` (stream ``(REFINE, iteration)``)."""
        rng = seeding.stream(self.seed, Stream.REFINE, self.iteration)
        out = global_moves(scene, self.evidence, rng, self.proposal_config, self.refinement.placements)
        if self.hypotheses is None:
            return out
        return np.concatenate([hypothesis_moves(scene, self.hypotheses), out])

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
        if not self.partial:  # a partial scene is no alternative place
            self.archive.add(scores.best_states, scores.best_loglik)
        return super().update(scores)

    def margins(self) -> np.ndarray:
        """(m,) float64 log-likelihood margin of each object's place in the estimate over the best
        scored scene that puts it elsewhere (:mod:`plausible.pipeline.pose.ambiguity`)."""
        return self.archive.margins(*self.estimate())
