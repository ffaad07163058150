"""The filter's logic on a pure toy problem: the 'evaluator' is a quadratic score, no physics."""

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.pose.config import FilterConfig, PatternSearchConfig, SweepConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.particle_filter import ParticleFilter
from plausible.pipeline.pose.scores import ShardResult

HALF = np.array([[0.02, 0.02, 0.02]])


def _filter(cfg, pts, seed=0, **stages) -> ParticleFilter:
    return ParticleFilter(SceneEvidence.of(pts, HALF), seeding.image_seed(seed, 1, 0), cfg, **stages)


def _run(cfg, target, seed=0, **stages):
    pts = target[None, :3] + np.random.default_rng(9).normal(0, 0.05, (200, 3))
    pf = _filter(cfg, pts, seed, **stages)
    while not pf.done:
        p = pf.proposals()
        ll = -np.sum((p[:, 0, :3] - target[:3]) ** 2, axis=1) / (2 * 0.002**2)
        pf.update(ShardResult.from_scores(p, ll))
    return pf


def test_filter_converges_toward_the_best_scoring_state():
    target = np.array([0.05, -0.02, 0.03])
    pf = _run(FilterConfig(n_particles=32, max_iterations=25), target)
    est, ll = pf.estimate()
    assert np.linalg.norm(est[0, :3] - target) < 0.005
    assert pf.history[-1].best_loglik >= pf.history[0].best_loglik
    assert pf.n_evaluations == sum(len(h.loglik) for h in pf.history)
    assert len(pf.history[0].loglik) == 32 * cfg_initial_factor(pf)


def test_filter_is_deterministic_given_the_seed():
    target = np.array([0.0, 0.0, 0.02])
    cfg = FilterConfig(n_particles=16, max_iterations=5)
    a, b, c = _run(cfg, target, 0), _run(cfg, target, 0), _run(cfg, target, 1)
    assert np.array_equal(a.estimate()[0], b.estimate()[0])
    assert not np.array_equal(a.estimate()[0], c.estimate()[0])


def test_convergence_test_stops_early_on_a_plateau():
    cfg = FilterConfig(n_particles=8, max_iterations=50, min_iterations=3, patience=3, tol_loglik=0.5)
    pts = np.zeros((10, 3)) + [0, 0, 0.05]
    pf = _filter(cfg, pts, sweep=SweepConfig(sweeps=0))
    while not pf.done:
        p = pf.proposals()
        pf.update(ShardResult.from_scores(p, np.zeros(len(p))))  # flat likelihood: nothing to gain
    assert pf.converged and pf.iteration < 10


def cfg_initial_factor(pf) -> int:
    return pf.config.initial_factor


def test_initial_iteration_draws_more_then_keeps_n():
    cfg = FilterConfig(n_particles=8, initial_factor=3, max_iterations=2)
    pts = np.zeros((10, 3)) + [0, 0, 0.05]
    pf = _filter(cfg, pts)
    first = pf.proposals()
    assert first.shape == (24, 1, 7)
    pf.update(ShardResult.from_scores(first, -np.arange(24.0)))
    assert pf.proposals().shape == (8, 1, 7)


def test_refinement_polishes_the_estimate_and_halves_its_steps():
    target = np.array([0.05, -0.02, 0.03])
    cfg = FilterConfig(n_particles=16, max_iterations=3)
    a = _run(cfg, target, refinement=PatternSearchConfig(rounds=0))
    b = _run(cfg, target, refinement=PatternSearchConfig(rounds=20, min_step_m=0.0002), sweep=SweepConfig(sweeps=0))
    assert b.done and b.history[-1].phase == "refinement" and a.history[-1].phase == "filter"
    err_a = np.linalg.norm(a.estimate()[0][0, :3] - target)
    err_b = np.linalg.norm(b.estimate()[0][0, :3] - target)
    assert err_b < 0.002 and err_b < err_a
    refine = b.history[4:]  # after the initial draw and 3 filter iterations
    assert len(refine) >= 2 and {len(h.loglik) for h in refine} <= {
        12,
        12 + 8 + 2 + 4,
    }  # local (+ global: placements, turns, tips)


def test_rest_flat_makes_the_nearest_axis_vertical():
    from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix
    from plausible.pipeline.pose.refinement import rest_flat

    q = matrix_to_quat(rpy_to_matrix(np.array([0.2, -0.1, 0.7])))
    R = quat_to_matrix(rest_flat(q))
    assert np.isclose(abs(R[2, 2]), 1.0) and np.isclose(np.arctan2(R[1, 0], R[0, 0]), 0.7, atol=0.05)
