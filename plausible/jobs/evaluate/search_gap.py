"""The search gap: the ground truth scored with the estimator's own likelihood, beside the estimate.

For each image the ground-truth scene is built in the estimator's world frame and particle
order, physically projected as every particle is, rendered and scored exactly as the
estimator scores its hypotheses (:class:`plausible.workers.evaluator.ParticleEvaluator`, the
run's configuration from ``OUT/run.json``); the reported estimate is scored as it stands (it is
already a projected scene). The gap is ``loglik_truth - loglik_estimate``. An image whose
estimate is wrong (an instance beyond 1 cm or 5 deg, unless its ADD-S is under a tenth of the
model's diameter) is a

- **search failure** when the truth scores better by more than :data:`SEARCH_TOL`: the
  likelihood would have preferred the truth, the search did not reach it;
- **model failure** otherwise: the likelihood itself prefers the wrong scene.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from plausible.datasets.dataset import Dataset
from plausible.jobs.common.scene_context import ImageEvidence, image_evidence
from plausible.pipeline.config_overrides import with_overrides
from plausible.pipeline.geometry.transforms import make_transform, matrix_to_pose7
from plausible.pipeline.pose import explanation
from plausible.pipeline.pose.config import EstimatorConfig, renamed_overrides
from plausible.pipeline.types import ImageKey, ObjectModel

SEARCH_TOL = 1.0  # log-likelihood: a truth better than the estimate by more than this is a search failure
RIGHT_CM, RIGHT_DEG, RIGHT_ADD_S = 1.0, 5.0, 0.1  # an instance is right within these (ADD-S: of the diameter)


def run_config(out_dir: str | Path) -> EstimatorConfig:
    """The estimator configuration of the run in ``out_dir`` (``run.json``'s ``config``), else the default."""
    path = Path(out_dir) / "run.json"
    try:
        saved = json.loads(path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return EstimatorConfig()
    return with_overrides(EstimatorConfig(), renamed_overrides(saved)[0])  # a run.json of an earlier version too


def instance_right(row: dict, diameter_mm: float) -> bool:
    """An evaluated instance (:func:`plausible.pipeline.evaluation.pose_errors.instance_errors` row)
    within 1 cm and 5 deg, or with ADD-S under a tenth of its model's diameter (``diameter_mm``)."""
    if row["position_error_cm"] < RIGHT_CM and row["rotation_error_deg"] < RIGHT_DEG:
        return True
    return bool(row["add_s_mm"] < RIGHT_ADD_S * diameter_mm)


def outcome(right: bool, gap: float | None) -> str:
    """``right``, ``search`` (the truth scores better by more than :data:`SEARCH_TOL`), ``model``
    (the likelihood prefers the wrong estimate) or ``unscored`` (no gap)."""
    if right:
        return "right"
    if gap is None or not np.isfinite(gap):
        return "unscored"
    return "search" if gap > SEARCH_TOL else "model"


def states_in_slots(ev: ImageEvidence, poses_cam: list[tuple[int, np.ndarray, np.ndarray]]) -> np.ndarray | None:
    """World states (m, 7) of the instances ``poses_cam`` ((obj_id, R_m2c (3, 3), t_m2c (3,) m) each)
    in the particle order of ``ev`` (the first unused instance of each slot's obj_id), in each
    model's shape frame; None when some slot's obj_id has no instance left."""
    unused = list(range(len(poses_cam)))
    out = []
    for model in ev.models:
        hit = next((i for i in unused if poses_cam[i][0] == model.obj_id), None)
        if hit is None:
            return None
        unused.remove(hit)
        _, R, t = poses_cam[hit]
        T_world_model = ev.record.T_world_cam @ make_transform(np.asarray(R), np.asarray(t))
        out.append(matrix_to_pose7(model.T_model_to_shape(T_world_model)))
    return np.stack(out)


class GapScorer:
    """Scores images' ground truths and estimates with one run's likelihood (one evaluator, in process).

    ``model_of(obj_id)`` gives a model in its shape's frame (the caller's cache of
    :meth:`plausible.datasets.dataset.Dataset.load_shape_model`)."""

    def __init__(self, ds: Dataset, out_dir: str | Path, model_of: Callable[[int], ObjectModel]):
        from plausible.workers.evaluator import ParticleEvaluator

        self.ds = ds
        self.config = run_config(out_dir)
        self.evaluator = ParticleEvaluator(self.config.physics)
        self.model_of = model_of

    def of_image(self, key: ImageKey, est: list[dict]) -> dict:
        """``loglik_truth``, ``loglik_estimate`` and ``search_gap`` of image ``key`` with its BOP CSV
        rows ``est`` (None each, with ``search_gap_note``, when the truth or the estimate does
        not fill the listed instances), and ``explained_share_truth`` and ``explained_share_estimate``:
        the share of every observed point above the support plane that each explains
        (:func:`plausible.pipeline.pose.explanation.explained_share`, the estimator's measure)."""
        ev = image_evidence(self.ds, key, self.config, self.model_of)
        truth = states_in_slots(ev, [(g.obj_id, g.R_m2c, g.t_m2c_m) for g in ev.record.gt])
        estimate = states_in_slots(ev, [(e["obj_id"], e["R"], e["t_m"]) for e in est])
        if truth is None or estimate is None:
            which = "ground truth" if truth is None else "estimate"
            none = {"loglik_truth": None, "loglik_estimate": None, "search_gap": None}
            return {**none, "search_gap_note": f"the {which} does not give every listed instance"}
        project = self.config.filter.project
        lt = float(self.evaluator.evaluate(ev.context, truth[None], project=project).loglik[0])
        le = float(self.evaluator.evaluate(ev.context, estimate[None], project=False).loglik[0])
        points = ev.points_world[ev.above]
        shapes = [m.ray_shape if m.ray_shape is not None else m.half_extents for m in ev.models]
        return {
            "loglik_truth": lt,
            "loglik_estimate": le,
            "search_gap": lt - le,
            "explained_share_truth": explanation.explained_share(
                points, truth, shapes, self.config.proposals.explain_tol_m
            ),
            "explained_share_estimate": explanation.explained_share(
                points, estimate, shapes, self.config.proposals.explain_tol_m
            ),
        }

    def close(self) -> None:
        self.evaluator.close()


def failure_counts(images: list[dict]) -> dict:
    """``right_images``, ``search_failures`` and ``model_failures`` among image rows with an ``outcome``."""
    got = [x["outcome"] for x in images if "outcome" in x]
    if not got:
        return {}
    return {
        "right_images": got.count("right"),
        "search_failures": got.count("search"),
        "model_failures": got.count("model"),
    }
