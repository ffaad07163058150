"""Tracking over frames (pure functions, a fake score): parking, the seen-through test, events, the tracker."""

import numpy as np
import pytest

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.symmetry import box_symmetries
from plausible.pipeline.geometry.transforms import make_transform, matrix_to_quat, pose7_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import parking, tracking
from plausible.pipeline.pose.config import ProposalConfig, TrackingConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.scores import ShardResult

HALF = np.array([[0.06, 0.04, 0.02], [0.03, 0.03, 0.05], [0.05, 0.02, 0.02]])
SYMS = [box_symmetries(2 * h) for h in HALF]


def _state(xyz, yaw=0.0) -> np.ndarray:
    return np.concatenate([xyz, matrix_to_quat(rpy_to_matrix(np.array([0.0, 0.0, yaw])))])


def _scene() -> np.ndarray:
    return np.stack([_state([0.0, 0.0, 0.02]), _state([0.2, 0.0, 0.05], 0.4), _state([0.0, 0.2, 0.02], 1.0)])


def test_parked_objects_are_far_apart_on_the_table_and_recognised():
    s = parking.park(_scene(), 1, HALF)
    assert list(parking.is_parked(s)) == [False, True, False]
    assert np.isclose(s[1, 2], HALF[1, 2])  # standing on the table plane
    both = parking.park(s, 2, HALF)
    assert np.linalg.norm(both[1, :3] - both[2, :3]) >= parking.PARK_SPACING_M


def _box_samples(half: np.ndarray, n: int = 400):
    """Points on a box's faces and their normals (its frame)."""
    rng = np.random.default_rng(0)
    pts, nrm = [], []
    for ax in range(3):
        for s in (-1.0, 1.0):
            q = rng.uniform(-half, half, (n // 6, 3))
            q[:, ax] = s * half[ax]
            e = np.zeros(3)
            e[ax] = s
            pts.append(q)
            nrm.append(np.tile(e, (n // 6, 1)))
    return np.concatenate(pts), np.concatenate(nrm)


def test_the_depth_sees_through_an_object_that_is_gone_not_through_one_hidden_or_there():
    intr = camera.Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    T = make_transform(np.eye(3), np.array([0.0, 0.0, 0.8]))[None]  # a box 80 cm in front of the camera
    samples = [_box_samples(HALF[0])]
    wall = np.full((240, 320), 1.2)  # the camera sees a wall 1.2 m away: the box is gone
    there = wall.copy()
    there[60:180, 60:260] = 0.8 - HALF[0, 2]  # ... its near face
    hidden = np.full((240, 320), 0.5)  # something nearer covers it
    share = lambda d: tracking.seen_through_share(T, samples, d, intr, 0.015)[0]  # noqa: E731
    assert share(wall) > 0.95
    assert share(there) < 0.05
    assert share(hidden) == 0.0
    assert np.isnan(tracking.seen_through_share(T, samples, np.zeros((240, 320)), intr, 0.015)[0])  # no readings
    cfg = TrackingConfig()
    assert list(tracking.suspects_of(np.array([0.5, 0.1, np.nan]), cfg)) == [True, False, False]


def test_events_say_what_changed_and_a_symmetric_turn_is_no_move():
    before = _scene()
    after = before.copy()
    after[0, 3:7] = matrix_to_quat(rpy_to_matrix(np.array([0.0, 0.0, np.pi])))  # a half turn of a box: the same
    after[1, 0] += 0.05  # pushed 5 cm
    after = parking.park(after, 2, HALF)  # picked up
    cfg = TrackingConfig()
    assert tracking.frame_events(before, after, SYMS, cfg) == ["none", "moved", "removed"]
    assert tracking.frame_events(after, before, SYMS, cfg) == ["none", "moved", "added"]
    assert tracking.frame_events(None, after, SYMS, cfg) == ["none"] * 3
    turned = before.copy()
    turned[2, 3:7] = matrix_to_quat(rpy_to_matrix(np.array([0.0, 0.0, 1.0 + np.deg2rad(10)])))
    assert tracking.frame_events(before, turned, SYMS, cfg) == ["none", "none", "moved"]
    # an object the tracker did not search was only refined: what changed is the estimate, not the scene
    assert tracking.frame_events(before, turned, SYMS, cfg, np.array([True, True, False])) == ["none"] * 3


def test_the_scene_is_carried_with_the_world_frame_or_with_a_still_camera():
    s = parking.park(_scene(), 2, HALF)
    T_wc = make_transform(rpy_to_matrix(np.array([-2.2, 0.0, 0.3])), np.array([0.5, -0.6, 0.7]))
    prior = tracking.FramePrior(s, T_wc, True, 10)
    assert np.allclose(tracking.carry(prior, np.eye(4), True), s)  # the scene's world frame: as it was
    T_wc2 = make_transform(rpy_to_matrix(np.array([-2.2, 0.0, 0.5])), np.array([0.4, -0.5, 0.7]))
    moved = tracking.carry(tracking.FramePrior(s, T_wc, False, 10), T_wc2, False)
    for j in (0, 1):  # the same place relative to the camera
        a = np.linalg.inv(T_wc) @ pose7_to_matrix(s[j])
        b = np.linalg.inv(T_wc2) @ pose7_to_matrix(moved[j])
        assert np.allclose(a, b, atol=1e-9)
    assert np.allclose(moved[2], s[2])  # parked stays parked


def _scores(cands: np.ndarray, target: np.ndarray) -> ShardResult:
    """A fake likelihood: minus the distance of each scene's objects to the target's (parked counts as far)."""
    d = np.linalg.norm(cands[:, :, :3] - target[None, :, :3], axis=2).sum(axis=1)
    return ShardResult.from_scores(cands, -100.0 * d)


def _run(tracker, target, limit=200) -> int:
    rounds = 0
    while not tracker.done and rounds < limit:
        tracker.update(_scores(tracker.proposals(), target))
        rounds += 1
    return rounds


def _evidence(target: np.ndarray) -> SceneEvidence:
    """Observed points on the target's present boxes (tops and sides)."""
    rng = np.random.default_rng(1)
    pts = []
    for j in np.flatnonzero(~parking.is_parked(target)):
        q = rng.uniform(-HALF[j], HALF[j], (200, 3))
        q[:, 2] = HALF[j, 2]
        pts.append((pose7_to_matrix(target[j])[:3, :3] @ q.T).T + target[j, :3])
    return SceneEvidence.of(np.concatenate(pts), HALF, np.array([0.0, -1.0, 1.0]))


def test_the_tracker_keeps_what_stayed_finds_a_removal_and_a_move():
    prior = _scene()
    target = parking.park(prior, 2, HALF)  # object 2 picked up
    target[1, :2] = [0.35, -0.1]  # object 1 put down elsewhere
    tc = TrackingConfig()
    tr = tracking.SceneTracker(
        prior, np.array([False, True, True]), False, _evidence(target), ProposalConfig(), tc, np.random.SeedSequence(3)
    )
    _run(tr, target)
    assert tr.done and list(tr.searched) == [False, True, True] and tr.present().tolist() == [True, True, False]
    phases = [h.phase for h in tr.history]
    assert phases[:3] == ["carry", "refinement", "refinement"] and phases[-2:] == ["sweep", "events"]
    margins = tr.event_margins.margins  # the removal and the move, each scored against it undone
    assert margins[1] > 0 and margins[2] > 0 and np.isnan(margins[0])
    best, ll = tr.estimate()
    assert parking.is_parked(best)[2] and not parking.is_parked(best)[1]
    assert np.linalg.norm(best[1, :2] - target[1, :2]) < 0.03
    assert np.linalg.norm(best[0, :3] - prior[0, :3]) < 0.01  # the one that stayed stays
    assert tr.n_evaluations < 1500
    assert np.isnan(tr.margins()).all()


def test_a_still_scene_costs_a_carry_and_a_refinement():
    prior = _scene()
    cfg = TrackingConfig(revisit=0)
    tr = tracking.SceneTracker(
        prior, np.zeros(3, bool), False, _evidence(prior), ProposalConfig(), cfg, np.random.SeedSequence(4)
    )
    rounds = _run(tr, prior)
    assert rounds == 1 + cfg.refinement.rounds
    assert np.allclose(tr.estimate()[0], prior)
    assert tr.n_evaluations == 1 + cfg.refinement.rounds * 12 * 3


def test_a_still_frame_revisits_an_object_in_turn_and_corrects_it_without_an_event():
    truth = _scene()
    prior = truth.copy()
    prior[2, :2] += [0.12, 0.05]  # the last frame put object 2 wrong (the scene did not change)
    cfg, tc = ProposalConfig(), TrackingConfig()
    still, busy = np.zeros(3, bool), np.array([True, False, False])
    ev, seed = _evidence(truth), np.random.SeedSequence(5)
    turns = [tracking.SceneTracker(prior, still, False, ev, cfg, tc, seed, turn=t).revisited for t in range(4)]
    assert turns == [[0], [1], [2], [0]]  # each in turn
    assert tracking.SceneTracker(prior, busy, False, ev, cfg, tc, seed).revisited == []  # a busy frame: its suspects
    tr = tracking.SceneTracker(prior, still, False, ev, cfg, tc, seed, turn=2)
    _run(tr, truth)
    assert np.linalg.norm(tr.estimate()[0][2, :2] - truth[2, :2]) < 0.03
    assert not tr.searched.any()  # a correction, not an event


def test_the_tracking_mode_is_checked():
    with pytest.raises(ValueError, match="sequence.mode"):
        TrackingConfig(mode="sometimes")


def test_the_yaw_scan_turns_one_object_about_the_vertical():
    from plausible.pipeline.geometry.transforms import geodesic_angle, quat_to_matrix

    s = _scene()
    turned = tracking.yaw_scan(s, 1)
    assert len(turned) == 2 * len(tracking.YAW_SCAN_DEG)
    got = sorted(np.rad2deg(geodesic_angle(quat_to_matrix(s[1, 3:7]), quat_to_matrix(t[1, 3:7]))) for t in turned)
    assert np.allclose(got, sorted(2 * list(tracking.YAW_SCAN_DEG)), atol=1e-6)
    for t in turned:
        assert np.allclose(t[[0, 2]], s[[0, 2]]) and np.allclose(t[1, :3], s[1, :3])
        assert np.isclose(quat_to_matrix(t[1, 3:7])[2, 2], 1.0)  # still upright


def test_the_final_check_never_leaves_an_object_where_the_depth_sees_through_it():
    truth = parking.park(_scene(), 2, HALF)  # object 2 was picked up ...
    prior = _scene()

    def shares_of(state):  # the depth sees through object 2's old place, nowhere else
        out = np.zeros(len(state))
        out[2] = 0.9 if np.linalg.norm(state[2, :2] - prior[2, :2]) < 0.02 else 0.0
        return out

    def biased(cands, target):  # ... but a likelihood that prefers it there anyway
        s = _scores(cands, target)
        bonus = np.array([300.0 if np.linalg.norm(c[2, :2] - prior[2, :2]) < 0.02 else 0.0 for c in cands])
        return ShardResult.from_scores(cands, s.loglik + bonus)

    cfg, tc = ProposalConfig(), TrackingConfig(doubt_share=1.0)  # the check alone: no revisit of object 2
    tr = tracking.SceneTracker(
        prior, np.zeros(3, bool), False, _evidence(truth), cfg, tc, np.random.SeedSequence(6), shares_of=shares_of
    )
    rounds = 0
    while not tr.done and rounds < 200:
        tr.update(biased(tr.proposals(), truth))
        rounds += 1
    assert [h.phase for h in tr.history][-2:] == ["check", "events"]
    best, _ = tr.estimate()
    assert shares_of(best)[2] < tc.veto_share  # taken away or put elsewhere, never left there
    assert tr.searched[2] and not tr.searched[:2].any()  # the vetoed object is an event's candidate
    assert np.linalg.norm(best[0, :3] - prior[0, :3]) < 0.01
    plain = tracking.SceneTracker(prior, np.zeros(3, bool), False, _evidence(truth), cfg, tc, np.random.SeedSequence(6))
    while not plain.done:
        plain.update(biased(plain.proposals(), truth))
    assert shares_of(plain.estimate()[0])[2] > tc.veto_share  # without the check the likelihood keeps it


def _top_points(state: np.ndarray, j: int, n: int = 300, seed: int = 2) -> np.ndarray:
    q = np.random.default_rng(seed).uniform(-HALF[j], HALF[j], (n, 3))
    q[:, 2] = HALF[j, 2]
    return (pose7_to_matrix(state[j])[:3, :3] @ q.T).T + state[j, :3]


def test_free_points_fall_into_clusters_largest_first_and_noise_is_dropped():
    a = _top_points(_scene(), 0, 300)
    b = _top_points(_scene(), 2, 120)
    noise = np.array([[0.5, 0.5, 0.02], [0.6, -0.4, 0.03]])
    pts = np.concatenate([a, b, noise])
    clusters = tracking.free_clusters(pts, np.ones(len(pts), bool))
    assert [len(c) for c in clusters] == [300, 120]
    assert tracking.free_clusters(pts, np.ones(len(pts), bool), near_xy=[0.0, 0.2], reach_m=0.1)[0].max() < 420
    assert len(tracking.free_clusters(pts, np.ones(len(pts), bool), near_xy=[0.0, 0.2], reach_m=0.1)) == 1


def test_a_pushed_box_is_refound_on_the_points_it_left_free():
    prior = _scene()
    now = prior.copy()
    now[0, :2] += [0.07, -0.12]  # object 0 pushed 14 cm ...
    now[0, 3:7] = matrix_to_quat(rpy_to_matrix(np.array([0.0, 0.0, 0.5])))  # ... and turned 29 deg
    pts = np.concatenate([_top_points(now, j) for j in range(3)])
    ev = SceneEvidence.of(pts, HALF, np.array([0.0, -1.0, 1.0]))
    cands = tracking.relocations(prior, 0, ev, 0.01, was=prior[0])
    assert cands and all(np.allclose(c[1:], prior[1:]) for c in cands)  # only object 0 moves
    best = min(cands, key=lambda c: np.linalg.norm(c[0, :2] - now[0, :2]))
    assert np.linalg.norm(best[0, :2] - now[0, :2]) < 0.015
    picked = SceneEvidence.of(np.concatenate([_top_points(now, j) for j in (1, 2)]), HALF, np.array([0.0, -1.0, 1.0]))
    assert tracking.relocations(prior, 0, picked, 0.01, was=prior[0]) == []  # picked: no free points to fit


def test_a_fit_is_slid_along_its_longest_horizontal_side():
    pose = _state([0.1, 0.0, 0.02], np.pi / 2)  # the box's long x axis along world y
    out = tracking.slid_along(pose, HALF[0])
    assert np.allclose(out[0], pose)
    assert np.allclose(sorted(p[1] for p in out), [-0.03, 0.0, 0.03]) and all(np.isclose(p[0], 0.1) for p in out)


def test_a_still_frame_revisits_first_the_object_the_depth_doubts_most():
    tc = TrackingConfig(revisit=1, doubt_share=0.05)
    calm = [0, 2, 3]
    assert tracking.revisits(calm, 0, tc, np.array([0.3, 0.9, 0.02, 0.1])) == [0, 2]  # 1 is not calm
    assert tracking.revisits(calm, 1, tc, np.array([0.0, 0.0, 0.04, 0.01])) == [2]  # none doubted: in turn
    assert tracking.revisits(calm, 1, tc, None) == [2]
    assert tracking.revisits([], 0, tc, np.zeros(4)) == []


def test_a_swept_objects_candidates_change_no_other_objects_presence():
    from plausible.pipeline.pose.config import SweepConfig

    prior = parking.park(parking.park(_scene(), 1, HALF), 2, HALF)  # objects 1 and 2 away
    truth = parking.park(_scene(), 2, HALF)  # ... and 1 put back
    ev = _evidence(truth)
    for j in (0, 1):
        sweep = tracking.TrackingSweep(ev, SweepConfig(), ProposalConfig(), np.random.SeedSequence(7), objects=[j])
        sweep.prior = prior
        sweep.start(prior, 0.0)
        cands = sweep._candidates(j, np.random.default_rng(0))
        others = np.arange(3) != j
        assert len(cands) and np.all(parking.is_parked(cands)[:, others] == parking.is_parked(prior)[others])
        if j == 1:  # looked for: every candidate puts it somewhere, one of them on its free points
            assert not parking.is_parked(cands[:, 1]).any()
            assert min(np.linalg.norm(c[1, :2] - truth[1, :2]) for c in cands) < 0.03


def test_newly_unexplained_points_are_those_far_from_the_last_frames():
    before = np.array([[0.0, 0.0, 0.05], [0.3, 0.3, 0.05]])  # an unlisted object's points, there all along
    pts = np.array([[0.001, 0.0, 0.05], [0.3, 0.31, 0.05], [0.1, -0.2, 0.02], [0.5, 0.5, 0.0]])
    free = np.array([True, True, True, False])
    new = tracking.newly_free(pts, free, before)
    assert new.tolist() == [False, False, True, False]  # 1 cm from an old one is old; only the third is news
    assert tracking.newly_free(pts, free, None).tolist() == free.tolist()
    prior = tracking.FramePrior(_scene(), np.eye(4), False, 2, before)
    T = make_transform(np.eye(3), np.array([0.1, 0.0, 0.0]))
    assert np.allclose(tracking.carry_points(prior, T, False), before + [0.1, 0.0, 0.0])  # as the scene is carried
    assert tracking.carry_points(tracking.FramePrior(_scene(), np.eye(4), True, 2), T, True) is None


def test_an_object_away_is_looked_for_only_where_new_points_fit_it():
    from plausible.pipeline.pose.config import SweepConfig

    prior = parking.park(parking.park(_scene(), 1, HALF), 2, HALF)  # objects 1 and 2 away
    truth = parking.park(_scene(), 2, HALF)  # 1 put back
    ev = _evidence(truth)
    near_1 = np.linalg.norm(ev.points[:, :2] - truth[1, :2], axis=1) < 0.08
    for new, found in ((near_1, True), (np.zeros(len(ev.points), bool), False)):
        sweep = tracking.TrackingSweep(ev, SweepConfig(), ProposalConfig(), np.random.SeedSequence(7), objects=[1])
        sweep.prior, sweep.new_points = prior, new
        sweep.start(prior, 0.0)
        cands = sweep._candidates(1, np.random.default_rng(0))
        assert parking.is_parked(cands[:, 1]).any() != found  # no new points: nowhere to add it (the scene as is)
        if found:
            assert max(np.linalg.norm(c[1, :2] - truth[1, :2]) for c in cands) < 0.12


def test_an_object_away_with_no_new_points_costs_one_evaluation_and_no_error():
    prior = parking.park(_scene(), 2, HALF)
    ev = _evidence(prior)  # nothing new: object 2 has nowhere to go
    tr = tracking.SceneTracker(
        prior, np.zeros(3, bool), True, ev, ProposalConfig(), TrackingConfig(), np.random.SeedSequence(8),
        new_points=np.zeros(len(ev.points), bool),
    )  # fmt: skip
    _run(tr, prior)
    assert tr.done and tr.parked == [2] and parking.is_parked(tr.estimate()[0])[2]
    sweep_rounds = [h for h in tr.history if h.phase == "sweep"]
    assert len(sweep_rounds) == 1 and len(sweep_rounds[0].particles) == 1
