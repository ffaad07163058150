"""The estimation methods: what ``--method`` takes, and everything a method is, in one registry.

A :class:`Method` says what the method is (a line of description), how it configures the run
(:meth:`Method.configure`: the budget of ``particles x (iterations + 1)`` evaluations spent its
way), which estimator it builds for an image (:meth:`Method.estimator`), whether its hypotheses
are physically projected (``projects``: the final check re-settles only those) and whether it
tracks sequences frame by frame (``tracks``), and whether it draws proposals from the image's
evidence (``proposes``: patches, fitted hypotheses). The job, the report's method order, the sequence
driver and the final check all read :data:`METHODS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from plausible.pipeline.pose.config import EstimatorConfig, FilterConfig
from plausible.pipeline.pose.estimator import Estimator
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.hypotheses import Hypotheses

MCPF_STEPS = 2  # PI-MCPF: MH moves per particle per iteration
MCMC_CHAINS = 4  # PI-MCMC: independent chains


def _filter(config: EstimatorConfig, evidence: SceneEvidence, seed, symmetries, hypotheses) -> Estimator:
    """The particle filter of ``config`` (PI-PF and its variants)."""
    from plausible.pipeline.pose.particle_filter import ParticleFilter

    return ParticleFilter(
        evidence,
        seed,
        config.filter,
        config.proposals,
        config.refinement,
        config.sweep,
        symmetries,
        hypotheses,
        config.tree,
    )


def _registration(config: EstimatorConfig, evidence: SceneEvidence, seed, symmetries, hypotheses) -> Estimator:
    """The ICP registration (it reads only the points, the sizes and the camera)."""
    from plausible.pipeline.pose.icp import RegistrationEstimator

    return RegistrationEstimator(evidence, seed)


def _as_is(f: FilterConfig, n: int) -> FilterConfig:
    """``n`` particles per iteration."""
    return f


def _mcpf(f: FilterConfig, n: int) -> FilterConfig:
    """``n / (1 + MCPF_STEPS)`` particles, each with ``MCPF_STEPS`` MH moves."""
    return replace(f, n_particles=max(2, round(n / (1 + MCPF_STEPS))), mcmc_steps=MCPF_STEPS)


def _mcmc(f: FilterConfig, n: int) -> FilterConfig:
    """``MCMC_CHAINS`` chains of ``n / MCMC_CHAINS`` evaluations per iteration, never resampled."""
    chains = min(MCMC_CHAINS, n)
    return replace(f, n_particles=chains, mcmc_steps=max(1, n // chains - 1), resample=False)


def _one_hypothesis(f: FilterConfig, n: int) -> FilterConfig:
    """One hypothesis, scored once."""
    return replace(f, n_particles=1, max_iterations=0, min_iterations=0)


@dataclass(frozen=True)
class Method:
    """What an estimation method is.

    Attributes
    ----------
    name : str
        What ``--method`` takes.
    description : str
        One line: what it is.
    filter_budget : callable
        ``filter_budget(filter_config, particles)``: the run's FilterConfig spending ``particles``
        evaluations per iteration the method's way.
    build : callable
        ``build(config, evidence, seed, symmetries, hypotheses)``: the estimator of an image.
    projects : bool
        Its hypotheses are physically projected (the final check re-settles a moving estimate).
    tracks : bool
        Frames of a sequence are tracked from the previous frame's scene
        (:class:`plausible.pipeline.pose.tracking.SceneTracker`) instead of estimated alone.
    proposes : bool
        It draws proposals from the image's evidence: the planar patches, the fitted hypotheses and the
        objects' symmetries are computed only for such a method.
    """

    name: str
    description: str
    filter_budget: Callable[[FilterConfig, int], FilterConfig]
    build: Callable[..., Estimator]
    projects: bool = True
    tracks: bool = True
    proposes: bool = True

    def configure(self, base: EstimatorConfig, seed: int, particles: int, iterations: int) -> EstimatorConfig:
        """``base`` with this method, ``seed`` and the budget: ``particles`` per iteration, ``iterations``
        after the initial one (``min_iterations`` at most that)."""
        f = base.filter
        f = replace(
            f, n_particles=particles, max_iterations=iterations, min_iterations=min(f.min_iterations, iterations)
        )
        f = replace(self.filter_budget(f, particles), project=self.projects)
        return replace(base, method=self.name, seed=seed, filter=f)

    def estimator(
        self,
        config: EstimatorConfig,
        evidence: SceneEvidence,
        seed: np.random.SeedSequence,
        symmetries: list | None = None,
        hypotheses: Hypotheses | None = None,
    ) -> Estimator:
        """The method's estimator of one image (``evidence``; ``symmetries`` per object (s, 3, 3), its
        fitted ``hypotheses``)."""
        return self.build(config, evidence, seed, symmetries, hypotheses)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("pipf", "physics-informed particle filter (the paper's PI-PF)", _as_is, _filter),
        Method("pimcpf", "PI-PF with projected Metropolis-Hastings moves on each particle (PI-MCPF)", _mcpf, _filter),
        Method("pimcmc", "single-site Metropolis-Hastings chains with physical projection (PI-MCMC)", _mcmc, _filter),
        Method(
            "pf", "the same particle filter without physical projection (ablation)", _as_is, _filter, projects=False
        ),
        Method(
            "icp",
            "greedy ICP registration of the box models to the observed points (baseline)",
            _one_hypothesis,
            _registration,
            projects=False,
            tracks=False,
            proposes=False,
        ),
    )
}  # in the order the report lists them


def method(name: str) -> Method:
    """The method called ``name``; ValueError naming the known ones otherwise."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; choose from {sorted(METHODS)}")
    return METHODS[name]
