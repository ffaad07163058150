"""The likelihood's segment accounting through the job's own context and a real evaluator (pybullet,
ray cast depth): segments cut from the frame's depth and RGB, a partly covered segment charged."""

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.jobs.common.scene_context import image_evidence
from plausible.jobs.evaluate.search_gap import states_in_slots
from plausible.pipeline.config_overrides import with_overrides
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.pipeline.types import ImageKey
from plausible.workers.evaluator import ParticleEvaluator

ON = {"likelihood": {"partial_clip_m": 0.05}}


def test_the_truth_costs_nothing_more_and_a_half_moved_object_does(cuboid_dataset):
    ds = Dataset(cuboid_dataset)
    cache: dict = {}
    model_of = lambda o: cache.setdefault(o, ds.load_shape_model(o))  # noqa: E731
    on = with_overrides(EstimatorConfig(), ON)
    plain = image_evidence(ds, ImageKey(1, 0), EstimatorConfig(), model_of)
    seg = image_evidence(ds, ImageKey(1, 0), on, model_of)
    assert plain.context.segments is None  # off by default
    labels = seg.context.segments
    assert labels.shape == seg.context.observed_depth_m.shape and labels.max() >= len(seg.models) - 1
    truth = states_in_slots(seg, [(g.obj_id, g.R_m2c, g.t_m2c_m) for g in seg.record.gt])
    moved = truth.copy()
    moved[0, 0] += 0.5 * seg.models[0].size.max()  # half an object's length aside: its segment half covered
    scores = {}
    for name, ev in (("plain", plain), ("seg", seg)):
        evaluator = ParticleEvaluator(ev.context.physics)
        try:
            scores[name] = evaluator.evaluate(ev.context, np.stack([truth, moved]), project=False).loglik
        finally:
            evaluator.close()
    # the true scene covers its segments whole: nearly nothing more (segment edges a pixel off)
    assert scores["seg"][0] > scores["plain"][0] - 0.05 * abs(scores["plain"][0])
    # the moved object leaves part of its segment uncovered: charged more than the pixel model alone
    assert scores["plain"][1] - scores["seg"][1] > 2.0 * (scores["plain"][0] - scores["seg"][0]) + 1.0
