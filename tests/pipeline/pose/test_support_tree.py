"""The support tree: which object stands where, built from the support up (pure functions, a fake score)."""

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix
from plausible.pipeline.pose import support_tree
from plausible.pipeline.pose.config import FilterConfig, ProposalConfig, SupportTreeConfig
from plausible.pipeline.pose.evidence import SceneEvidence
from plausible.pipeline.pose.initialization import world_aabb_half_extents
from plausible.pipeline.pose.parking import is_parked
from plausible.pipeline.pose.particle_filter import FilterStage
from plausible.pipeline.pose.scores import ShardResult
from plausible.pipeline.pose.search import StagedSearch

HALF = np.array([[0.06, 0.05, 0.03], [0.04, 0.03, 0.02], [0.05, 0.05, 0.025]])  # 6, 4 and 5 cm tall


def _at(xyz, yaw=0.0) -> np.ndarray:
    return np.concatenate([xyz, matrix_to_quat(rpy_to_matrix(np.array([0.0, 0.0, yaw])))])


def _truth() -> np.ndarray:
    """Box 0 on the table, box 1 on box 0, box 2 on the table beside them."""
    return np.stack([_at([0.0, 0.0, 0.03], 0.2), _at([0.0, 0.0, 0.0805], 0.5), _at([0.2, 0.05, 0.025])])


def _evidence() -> SceneEvidence:
    """Points on the truth's tops and camera-facing sides (world, m)."""
    rng = np.random.default_rng(0)
    pts = []
    for s, h in zip(_truth(), HALF):
        local = rng.uniform(-h, h, (400, 3))
        local[:200, 2] = h[2]  # the top
        local[200:, 1] = -h[1]  # the side facing the camera (-y)
        pts.append(local @ quat_to_matrix(s[3:7]).T + s[:3])
    return SceneEvidence.of(np.concatenate(pts), HALF, np.array([0.1, -1.0, 0.8]))


def test_partial_scenes_are_one_whatever_the_order_and_between_boxes_of_one_size():
    t, root = _truth(), support_tree.empty_scene(HALF)
    a, b = root.copy(), root.copy()
    a[[0, 2]], b[[2, 0]] = t[[0, 2]], t[[2, 0]]  # the same boxes placed, in either order of rows
    assert support_tree.same_placement(a, a, HALF, 0.02)
    moved = a.copy()
    moved[2, 0] += 0.05
    assert not support_tree.same_placement(a, moved, HALF, 0.02)
    assert not support_tree.same_placement(a, root, HALF, 0.02)  # another number placed
    two = np.tile(HALF[:1], (2, 1))  # two boxes of one size: which row stands where does not matter
    x, y = support_tree.empty_scene(two), support_tree.empty_scene(two)
    x[0], y[1] = t[0], t[0]
    assert support_tree.same_placement(x, y, two, 0.02)
    turned = x.copy()
    turned[0, 3:7] = matrix_to_quat(quat_to_matrix(t[0, 3:7]) @ rpy_to_matrix(np.array([np.pi, 0.0, 0.0])))
    assert support_tree.same_placement(x, turned, two, 0.02)  # a box turned onto its symmetry is the same box


def test_distinct_best_keeps_the_best_of_each_placement_within_the_margin():
    t, root = _truth(), support_tree.empty_scene(HALF)
    a = root.copy()
    a[0] = t[0]
    far = a.copy()
    far[0, 0] += 0.1
    states = np.stack([a, a, far, far])
    keep = support_tree.distinct_best(states, np.array([-1.0, -0.5, -3.0, -500.0]), HALF, 4, 0.02, 150.0)
    assert keep.tolist() == [1, 2]  # the better of the two same placements, then the other; -500 is pruned


def test_a_floating_box_asks_for_a_support_that_fills_the_gap_under_it():
    t, root = _truth(), support_tree.empty_scene(HALF)
    scene = root.copy()
    scene[1] = t[1]  # the top box placed first, as seen: floating 6 cm up
    ev = _evidence()
    free = np.ones(len(ev.points), bool)
    poses = support_tree.support_placements(scene, 0, ev, free, [1])
    assert poses
    for p in poses:
        ext = world_aabb_half_extents(HALF[0], quat_to_matrix(p[3:7]))
        assert abs(p[2] - ext[2]) < 1e-9 and abs(2 * ext[2] - 0.06) < 0.012  # on the table, 6 cm tall
    best = min(np.linalg.norm(p[:2] - t[0, :2]) for p in poses)
    assert best < 0.02  # one under it where the box truly stands
    higher = scene.copy()
    higher[1, 2] = 0.075 + HALF[1, 2]  # 7.5 cm up: neither of box 2's heights (5, 10 cm) fills that
    assert support_tree.support_placements(higher, 2, ev, free, [1]) == []


def test_a_scene_no_parked_object_can_complete_is_unsupportable():
    t, root = _truth(), support_tree.empty_scene(HALF)
    ev = _evidence()
    floating = root.copy()
    floating[1] = t[1]
    assert not support_tree.unsupportable(floating, ev)  # box 0 (6 cm) can still go under it
    wrong = floating.copy()
    wrong[1, 2] = 0.075 + HALF[1, 2]  # 7.5 cm up ...
    wrong[2] = _at([0.0, 0.0, 0.025])  # ... over the 5 cm box: box 0, the last one parked, cannot fill 2.5 cm
    assert support_tree.unsupportable(wrong, ev)
    assert not support_tree.unsupportable(t, ev)  # the truth stands
    assert support_tree.fillable(0.06, [np.array([0.04, 0.06])]) and not support_tree.fillable(0.09, [np.array([0.04])])


def test_children_place_one_more_box_flat_and_never_deep_in_another():
    t, ev = _truth(), _evidence()
    scene = support_tree.empty_scene(HALF)
    scene[2] = t[2]
    kids = support_tree.child_scenes(scene, 0, ev, np.random.default_rng(1), ProposalConfig(tilt_prob=1.0), 12)
    assert kids
    from plausible.pipeline.geometry.box_overlap import penetration_depth

    for k in kids:
        assert (~is_parked(k)).sum() == 2 and np.allclose(k[2, :2], t[2, :2])  # box 2 kept (or lifted onto 0)
        R = quat_to_matrix(k[0, 3:7])
        assert np.max(np.abs(R[2])) > 0.999  # a face down, though every placement was drawn tilted
        assert penetration_depth(k[0], HALF[0], k[2], HALF[2]) <= 0.01


def _score(states: np.ndarray) -> ShardResult:
    """A fake likelihood: each placed box scores by how near it is to where a box of its size truly is
    (1 per box, down to 0 at 10 cm), a parked one 0."""
    t = _truth()
    ll = []
    for s in states:
        here = ~is_parked(s)
        ll.append(sum(max(0.0, 1.0 - np.linalg.norm(s[j, :3] - t[j, :3]) / 0.1) for j in np.flatnonzero(here)))
    return ShardResult.from_scores(states, np.array(ll))


def test_the_tree_places_a_box_a_level_and_starts_the_filter_from_complete_scenes():
    ev = _evidence()
    seed = np.random.SeedSequence(3)
    tree = support_tree.SupportTree(ev, SupportTreeConfig(beam=3, placements=6), ProposalConfig(), seed)
    filt = FilterStage(
        FilterConfig(n_particles=8, initial_factor=1, max_iterations=1, min_iterations=0),
        ProposalConfig(),
        ev,
        seed,
        None,
    )
    search = StagedSearch([tree, filt], 3)
    for level in range(3):
        assert search.phase == "assignment" and tree.partial == (level < 2)
        props = search.proposals()
        assert all((~is_parked(p)).sum() == level + 1 for p in props)
        search.update(_score(props))
        if level < 2:
            assert search.best_state is None  # a partial scene is never the estimate
    assert search.phase == "filter"
    assert len(search.starts) and not is_parked(search.starts).any()
    assert np.allclose(search.best_state, search.starts[0])  # the best complete scene
    first = search.proposals()  # the filter's initial draw begins with the tree's scenes
    assert np.allclose(first[: len(search.starts)], search.starts)
    ll = _score(search.starts).loglik
    assert np.all(np.diff(ll) <= 0) and ll[0] > 1.5  # best first; better than one box right and two lost
