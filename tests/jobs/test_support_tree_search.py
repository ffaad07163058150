"""PI-PF with the support tree first, through the job's serial path (real pybullet, ray cast depth): the
tree's rounds are recorded as the phase ``assignment``, its partial scenes never become the estimate,
and the stack of a stacked scene is found."""

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.jobs.estimate.sequence import ListFeeder
from plausible.jobs.estimate.steps import run_serial
from plausible.pipeline.config_overrides import with_overrides
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.pipeline.pose.parking import is_parked
from plausible.pipeline.types import ImageKey
from plausible.workers.evaluator import ParticleEvaluator

TREE = {
    "tree": {"beam": 3},
    "filter": {"n_particles": 12, "initial_factor": 1, "max_iterations": 2, "min_iterations": 0},
    "refinement": {"rounds": 2},
    "sweep": {"sweeps": 0},
}


def test_the_tree_builds_a_stack_from_the_table_up_and_hands_it_to_the_filter(cuboid_dataset):
    ds = Dataset(cuboid_dataset)
    config = with_overrides(EstimatorConfig(), TREE)
    evaluator = ParticleEvaluator(config.physics)
    try:
        (result,) = list(run_serial(ds, ListFeeder([ImageKey(3, 0)]), config, evaluator))  # a stacked scene
    finally:
        evaluator.close()
    assert result.status == "ok", result.reason
    phases = [r.phase for r in result.history]
    m = len(result.obj_ids)
    assert phases[:m] == ["assignment"] * m and phases[m] == "filter"  # one level per object, then the filter
    for level, rec in enumerate(result.history[: m - 1]):
        assert all((~is_parked(p)).sum() == level + 1 for p in rec.particles)  # partial scenes, a box a level
    assert not is_parked(result.states_world).any()
    # the tree's best complete scene is the filter's first best: no later stage starts from a partial one
    assert (
        np.isfinite(result.history[m - 1].best_loglik)
        and result.history[m].best_loglik >= result.history[m - 1].best_loglik
    )
    # what rests on what: the stack's top box is reported on another box, not on the table
    supported = [s for s in result.final.supports if s != [-1]]
    assert supported, result.final.supports
