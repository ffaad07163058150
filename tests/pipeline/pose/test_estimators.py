"""The estimators' protocol: the ICP baseline and the particle filter take the same ShardResult."""

import numpy as np

from plausible.pipeline import seeding
from plausible.pipeline.pose.config import FilterConfig, PatternSearchConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.icp import RegistrationEstimator
from plausible.pipeline.pose.particle_filter import ParticleFilter
from plausible.pipeline.pose.scores import ShardResult


def _box_points(rng, centre, half):
    pts = rng.uniform(-1, 1, (600, 3)) * half
    axis = rng.integers(0, 3, 600)
    pts[np.arange(600), axis] = np.sign(rng.normal(size=600)) * half[axis]
    pts = pts + centre
    return pts[pts[:, 2] > 0.005]


def test_icp_is_one_scored_hypothesis_and_draws_no_particles():
    rng = np.random.default_rng(0)
    half = np.array([[0.05, 0.03, 0.02]])
    pts = _box_points(rng, np.array([0.1, 0.0, 0.02]), half[0])
    est = RegistrationEstimator(SceneEvidence.of(pts, half, np.array([0.0, -1.0, 1.0])), seeding.image_seed(0, 1, 0))
    assert not est.done and est.move_request() is None
    hyp = est.proposals()
    assert hyp.shape == (1, 1, 7)
    assert np.linalg.norm(hyp[0, 0, :3] - [0.1, 0.0, 0.02]) < 0.01
    est.update(ShardResult.from_scores(hyp, np.array([-3.0])))
    assert est.done and est.n_evaluations == 1 and len(est.history) == 1 and est.history[0].phase == "registration"
    assert est.present().tolist() == [True] and est.phases == {"registration": "registration"}
    state, ll = est.estimate()
    assert ll == -3.0 and np.allclose(state, hyp[0])


def test_shards_concatenate_in_order_and_add_their_counts():
    a = ShardResult.from_scores(np.zeros((2, 1, 7)), np.array([1.0, 2.0]))
    b = ShardResult.from_scores(np.ones((1, 1, 7)), np.array([3.0]), np.array([False]))
    a.physics_s, b.physics_s, b.accepted = 0.5, 0.25, 2
    m = ShardResult.concat([a, b])
    assert m.loglik.tolist() == [1.0, 2.0, 3.0] and m.settled.tolist() == [True, True, False]
    assert m.evaluations == 3 and m.accepted == 2 and m.physics_s == 0.75 and m.states.shape == (3, 1, 7)


def test_the_filter_takes_the_same_scores():
    rng = np.random.default_rng(1)
    half = np.array([[0.05, 0.03, 0.02]])
    pts = _box_points(rng, np.array([0.0, 0.0, 0.02]), half[0])
    cfg = FilterConfig(n_particles=4, initial_factor=1, max_iterations=1, min_iterations=0)
    pf = ParticleFilter(
        SceneEvidence.of(pts, half), seeding.image_seed(0, 1, 0), cfg, refinement=PatternSearchConfig(rounds=0)
    )
    while not pf.done:
        p = pf.proposals()
        pf.update(ShardResult.from_scores(p, -np.linalg.norm(p[:, 0, :3], axis=1)))
    assert pf.n_evaluations == 8 and pf.estimate()[1] <= 0


def test_every_registered_method_builds_an_estimator_of_the_protocol_from_the_evidence():
    from plausible.pipeline.pose.config import EstimatorConfig
    from plausible.pipeline.pose.methods import METHODS

    rng = np.random.default_rng(2)
    half = np.array([[0.05, 0.03, 0.02]])
    ev = SceneEvidence.of(_box_points(rng, np.array([0.0, 0.0, 0.02]), half[0]), half, np.array([0.0, -1.0, 1.0]))
    assert list(METHODS) == ["pipf", "pimcpf", "pimcmc", "pf", "icp"]  # the report's order
    for name, method in METHODS.items():
        cfg = method.configure(EstimatorConfig(), 0, 4, 1)
        assert cfg.method == name and cfg.filter.project == method.projects
        est = method.estimator(cfg, ev, seeding.image_seed(0, 1, 0))
        while not est.done:
            p = est.proposals()
            est.update(ShardResult.from_scores(p, -np.linalg.norm(p[:, 0, :3], axis=1)))
        phases = [h.phase for h in est.history]
        first = ["registration"] if name == "icp" else ["assignment", "filter"]  # the support tree, then the filter
        assert [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]][: len(first)] == first
        assert set(phases) <= set(est.phases)
        assert est.present().tolist() == [True] and est.searched.tolist() == [True]
        assert est.n_evaluations >= sum(len(h.loglik) for h in est.history)  # PI-MCMC keeps its best initial draws
