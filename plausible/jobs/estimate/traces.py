"""The convergence rows of a finished image (:mod:`plausible.schemas.traces`): one per iteration of
its search, from its flat summary (:class:`plausible.jobs.estimate.steps.ImageResult`)."""

from __future__ import annotations

import numpy as np

from plausible.jobs.estimate.steps import ImageResult
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.schemas import traces as TR


def trace_rows(result: ImageResult, config: EstimatorConfig) -> list[dict]:
    """Per-iteration convergence rows of a finished image (none for an error)."""
    rows = []
    for it in result.history:
        rows.append(
            {
                TR.SCENE_ID: result.key.scene_id,
                TR.IM_ID: result.key.im_id,
                TR.METHOD: config.method,
                TR.ITERATION: it.iteration,
                TR.EVALUATIONS: int(it.evaluations),
                TR.BEST_LOGLIK: float(it.best_loglik),
                TR.ITER_BEST_LOGLIK: float(np.max(it.loglik)),
                TR.ITER_MEAN_LOGLIK: float(np.mean(it.loglik)),
                TR.BEST_STATE: it.best_state.reshape(-1).tolist(),
                TR.BETA: float(it.beta),
                TR.ESS: float(it.ess),
                TR.SIGMA_POS: float(it.sigma_pos_m),
                TR.SIGMA_ROT: float(it.sigma_rot_rad),
            }
        )
    return rows
