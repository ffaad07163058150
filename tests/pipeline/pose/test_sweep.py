"""Object-wise sweeps and the refinement's exchanges and tip-overs (pure functions, a fake score)."""

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import refinement, sweep
from plausible.pipeline.pose.config import FilterConfig, PatternSearchConfig, ProposalConfig, SweepConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.initialization import world_aabb_half_extents
from plausible.pipeline.pose.scores import ShardResult

HALF = np.array([[0.10, 0.04, 0.02], [0.03, 0.03, 0.06]])  # a flat long box, a tall narrow one


def _sweep(keep, polish, placements, state, loglik, evidence, seed) -> sweep.ObjectSweep:
    """A sweep of ``keep`` candidates polished ``polish`` rounds, started from ``state``."""
    cfg = SweepConfig(keep=keep, placements=placements, polish=PatternSearchConfig(rounds=polish, min_step_m=0.0))
    sw = sweep.ObjectSweep(evidence, cfg, ProposalConfig(), np.random.SeedSequence(seed))
    sw.start(state, loglik)
    return sw


def _state(xyz, R) -> np.ndarray:
    return np.concatenate([xyz, matrix_to_quat(R)])


def _scene() -> np.ndarray:
    flat = _state([0.0, 0.0, 0.02], rpy_to_matrix(np.array([0.0, 0.0, 0.3])))
    tall = _state([0.3, 0.1, 0.06], np.eye(3))
    return np.stack([flat, tall])


def _evidence(points=None) -> SceneEvidence:
    pts = np.random.default_rng(0).uniform([-0.2, -0.2, 0.0], [0.4, 0.3, 0.1], (300, 3)) if points is None else points
    return SceneEvidence.of(pts, HALF, np.array([0.0, -1.0, 1.0]))


def test_take_place_fits_the_other_objects_footprint_and_bottom():
    s = _scene()
    # the tall box put in the flat box's place lies down along the flat box's long side
    got = refinement.take_place(s[1], HALF[1], s[0], HALF[0])
    ext = world_aabb_half_extents(HALF[1], quat_to_matrix(got[3:7]))
    assert np.allclose(got[:2], s[0, :2])
    assert np.isclose(got[2] - ext[2], 0.0, atol=0.002)  # its bottom on the table, as the flat box's was
    assert ext[2] < 0.035  # lying: its 6 cm side is no longer vertical
    want = world_aabb_half_extents(HALF[0], quat_to_matrix(s[0, 3:7]))
    assert np.argmax(ext[:2]) == np.argmax(want[:2])  # long side where the flat box's long side is


def test_exchanges_go_through_pairs_and_cycles_of_three():
    ev = SceneEvidence.of(np.zeros((5, 3)), np.tile(HALF[:1], (4, 1)), np.zeros(3))
    s = np.stack([_state([0.1 * i, 0.0, 0.02], np.eye(3)) for i in range(4)])
    got = refinement.exchanges(s, ev)
    assert len(got) == 6 + 2 * 4  # 6 pairs, 4 triples both ways round
    # same boxes: an exchange keeps every place occupied, only who is where changes
    for c in got:
        assert sorted(np.round(c[:, 0], 6)) == sorted(np.round(s[:, 0], 6))
        assert not np.allclose(c[:, 0], s[:, 0])


def test_tip_overs_turn_onto_neighbouring_faces_keeping_the_bottom():
    s = _scene()
    for c in refinement.tip_overs(s, 0, HALF[0]):
        R = quat_to_matrix(c[0, 3:7])
        ext = world_aabb_half_extents(HALF[0], R)
        assert np.isclose(c[0, 2] - ext[2], 0.0, atol=0.002)
        assert not np.isclose(ext[2], 0.02)  # another face down
        assert np.allclose(c[1], s[1])  # the other object held


def test_explained_order_puts_the_object_no_point_covers_first():
    s = _scene()
    rng = np.random.default_rng(1)
    on_flat = s[0, :3] + rng.uniform(-1, 1, (200, 3)) * [0.1, 0.04, 0.0] + [0, 0, 0.02]
    order = sweep.explained_order(s, _evidence(on_flat), tol_m=0.01)
    assert order == [1, 0]


def test_a_sweep_finds_the_place_a_global_move_plus_polish_reaches():
    # fake score: minus the distance of object 1 from a target that no single move hits exactly
    s = _scene()
    target = np.array([0.05, 0.2, 0.06])

    def score(states):
        return -100.0 * np.linalg.norm(states[:, 1, :3] - target, axis=1) - 1000.0 * np.linalg.norm(
            states[:, 0, :3] - s[0, :3], axis=1
        )

    pts = target + np.random.default_rng(2).uniform(-0.03, 0.03, (200, 3))
    sw = _sweep(2, 6, 8, s, float(score(s[None])[0]), _evidence(pts), 5)
    start = sw.loglik
    steps = 0
    while not sw.done:
        cands = sw.proposals()
        assert cands.shape[1:] == s.shape
        sw.update(ShardResult.from_scores(cands, score(cands)))
        steps += 1
    assert steps == 2 * (1 + 6)  # per object: its global moves, then the polishing rounds
    assert sw.loglik > start
    assert np.linalg.norm(sw.state[1, :3] - target) < 0.02  # near the target the points show
    assert np.allclose(sw.state[0, :3], s[0, :3], atol=1e-9)  # object 0 was already best where it was


def test_a_sweep_never_returns_a_worse_scene():
    s = _scene()
    sw = _sweep(2, 2, 4, s, 0.0, _evidence(), 3)
    while not sw.done:
        cands = sw.proposals()
        sw.update(
            ShardResult.from_scores(cands, np.full(len(cands), -1.0))
        )  # everything scores worse than the estimate
    assert sw.loglik == 0.0 and np.array_equal(sw.state, s)


def test_candidates_far_below_the_estimate_are_not_polished():
    s = _scene()
    for below, want_steps in ((200.0, 2), (50.0, 2 * (1 + 2))):  # beyond polish_margin (80): one step an object
        sw = _sweep(2, 2, 4, s, 0.0, _evidence(), 3)
        steps = 0
        while not sw.done:
            cands = sw.proposals()
            sw.update(ShardResult.from_scores(cands, np.full(len(cands), -below)))
            steps += 1
        assert steps == want_steps and sw.loglik == 0.0 and np.array_equal(sw.state, s)


def test_the_filter_sweeps_after_its_refinement_and_keeps_the_better_scene():
    from plausible.pipeline import seeding
    from plausible.pipeline.pose.particle_filter import ParticleFilter

    target = np.array([0.05, 0.02, 0.03])
    pts = target + np.random.default_rng(4).uniform(-0.03, 0.03, (200, 3))
    half = np.array([[0.03, 0.02, 0.03]])

    def run(sweeps):
        cfg = FilterConfig(n_particles=8, initial_factor=1, max_iterations=2)
        stages = dict(refinement=PatternSearchConfig(rounds=2), sweep=SweepConfig(sweeps=sweeps))
        pf = ParticleFilter(SceneEvidence.of(pts, half), seeding.image_seed(0, 1, 0), cfg, **stages)
        while not pf.done:
            p = pf.proposals()
            pf.update(ShardResult.from_scores(p, -np.linalg.norm(p[:, 0, :3] - target, axis=1)))
        return pf, [h.phase for h in pf.history]

    plain, plain_phases = run(0)
    swept, phases = run(1)
    assert swept.n_evaluations > plain.n_evaluations
    assert plain_phases == ["filter"] * 3 + ["refinement"] * 2  # the initial draw, 2 iterations, 2 rounds
    assert phases[:5] == plain_phases and set(phases[5:]) == {"sweep"}  # recorded as the sweep's
    assert swept.phases == {"filter": "filter", "refinement": "refinement", "sweep": "object-wise sweep"}
    assert swept.estimate()[1] >= plain.estimate()[1]


def test_with_hold_unmoved_each_proposal_travels_with_the_scene_it_was_drawn_from():
    from plausible.pipeline import seeding
    from plausible.pipeline.pose.particle_filter import ParticleFilter

    pts = np.random.default_rng(4).uniform([-0.05, -0.05, 0.0], [0.05, 0.05, 0.05], (200, 3))
    half = np.array([[0.03, 0.02, 0.03], [0.02, 0.02, 0.02]])
    for hold in (True, False):
        cfg = FilterConfig(n_particles=6, initial_factor=1, max_iterations=2, hold_unmoved=hold)
        ev = SceneEvidence.of(pts, half)
        pf = ParticleFilter(ev, seeding.image_seed(0, 1, 0), cfg, refinement=PatternSearchConfig(rounds=1))
        first = pf.proposals()
        assert pf.move_request() is None  # the initial draw has no parents
        pf.update(ShardResult.from_scores(first, -np.arange(len(first), dtype=float)))
        p = pf.proposals()
        req = pf.move_request()
        if not hold:
            assert req is None
            continue
        assert req["bases"].shape == p.shape
        same = np.all(req["bases"] == p, axis=2)  # (n, m): objects the move left alone
        assert same.any() and not same.all(axis=1).any()  # every proposal moved something
        assert all(any(np.array_equal(b, f) for f in first) for b in req["bases"])  # the resampled parents


def test_a_sweep_exchanges_two_objects_and_polishes_both():
    s = _scene()
    # each object belongs 1.5 cm beside where the other one is
    targets = np.stack([s[1, :3] + [0.015, 0.0, 0.0], s[0, :3] + [0.0, -0.015, 0.0]])

    def score(states):
        return -100.0 * np.linalg.norm(states[:, :, :2] - targets[None, :, :2], axis=2).sum(axis=1)

    ev = SceneEvidence.of(np.zeros((3, 3)) + [0.9, 0.9, 0.01], HALF, np.array([0.0, -1.0, 1.0]))
    sw = _sweep(2, 6, 4, s, float(score(s[None])[0]), ev, 6)
    while not sw.done:
        cands = sw.proposals()
        sw.update(ShardResult.from_scores(cands, score(cands)))
    assert np.linalg.norm(sw.state[:, :2] - targets[:, :2], axis=1).max() < 0.004
