"""The estimates rows of a finished image (:mod:`plausible.schemas.estimates`), from its flat summary
(:class:`plausible.jobs.estimate.steps.ImageResult`): one row per instance, in the dataset's model
frames; one error row when the image failed."""

from __future__ import annotations

import numpy as np

from plausible.jobs.estimate.steps import ImageResult
from plausible.pipeline.geometry.transforms import matrix_to_rpy, quat_to_matrix
from plausible.pipeline.pose import ambiguity
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.schemas import estimates as S

FINAL_COLUMNS = (S.SUPPORTED_BY, S.DISPLACEMENT_1S_MM, S.AT_REST, S.RESETTLED)


def result_rows(result: ImageResult, config: EstimatorConfig) -> list[dict]:
    """The estimates rows of one image (one per instance; one error row on failure)."""
    base = {
        S.SCENE_ID: result.key.scene_id,
        S.IM_ID: result.key.im_id,
        S.METHOD: config.method,
        S.TIME_S: float(result.work_s),
        S.LATENCY_S: float(result.wall_s),
        S.SEED: int(config.seed),
    }
    if result.status != S.STATUS_OK:
        return [{**base, S.STATUS: S.STATUS_ERROR, S.REASON: result.reason}]
    score = float(np.exp(result.loglik / result.n_pixels))
    n = len(result.obj_ids)
    margins = np.full(n, np.nan) if result.margins is None else np.asarray(result.margins, float)
    final = final_columns(result)
    events = result.events or ["none"] * n
    sure = event_confidences(events, result.event_margins)
    corrected = [None] * n if result.corrected is None else [bool(c) for c in result.corrected]
    rows, seen = [], {}
    for i, obj_id in enumerate(result.obj_ids):
        inst = seen.get(obj_id, 0)
        seen[obj_id] = inst + 1
        if not result.present[i]:  # away in this frame of a sequence: no pose
            away = _away_row(base, obj_id, inst, events[i], score, result.loglik)
            rows.append({**away, S.EVENT_CONFIDENCE: sure[i], S.CORRECTED: corrected[i]})
            continue
        rows.append(
            {
                **base,
                **_pose_row(result, i, margins[i]),
                S.OBJ_ID: obj_id,
                S.INSTANCE: inst,
                S.SCORE: score,
                **{name: column[i] for name, column in final.items()},
                S.PRESENT: True,
                S.EVENT: events[i],
                S.EVENT_CONFIDENCE: sure[i],
                S.CORRECTED: corrected[i],
            }
        )
    return rows


def event_confidences(events: list[str], margins) -> list[float | None]:
    """Per instance, how sure its event is (``ambiguity.confidence`` of its margin over the change undone);
    None for ``none`` and where no margin was scored (``margins`` (m,) or None)."""
    out: list[float | None] = []
    for i, event in enumerate(events):
        m = np.nan if margins is None else float(margins[i])
        out.append(None if event == "none" or not np.isfinite(m) else float(ambiguity.confidence(m)))
    return out


def _pose_row(result: ImageResult, i: int, margin: float) -> dict:
    """The columns of instance ``i``'s estimate: its pose (camera and world frames, the dataset's
    model frame), the search's outcome, the image's world frame and the place's margin."""
    T, state = result.T_cam_model[i], result.states_world_model[i]
    rpy = matrix_to_rpy(quat_to_matrix(state[3:7]))
    plane_refined = result.record.plane_refined
    return {
        S.STATUS: S.STATUS_OK,
        S.REASON: "",
        S.R_M2C: T[:3, :3].reshape(-1).tolist(),
        S.T_M2C_MM: (T[:3, 3] * 1000.0).tolist(),
        S.X_M: float(state[0]),
        S.Y_M: float(state[1]),
        S.Z_M: float(state[2]),
        S.ROLL: float(rpy[0]),
        S.PITCH: float(rpy[1]),
        S.YAW: float(rpy[2]),
        S.QUAT_WXYZ: state[3:7].tolist(),
        S.LOGLIK: float(result.loglik),
        S.SETTLED: bool(result.settled),
        S.ITERATIONS: int(result.iterations),
        S.EVALUATIONS: int(result.evaluations),
        S.CONVERGED: bool(result.converged),
        S.PLANE_ESTIMATED: bool(result.record.plane_estimated),
        S.PLANE_REFINED_DEG: None if plane_refined is None else plane_refined[0],
        S.PLANE_REFINED_MM: None if plane_refined is None else 1000 * plane_refined[1],
        S.MARGIN: None if np.isnan(margin) else float(margin),
        S.CONFIDENCE: None if np.isnan(margin) else float(ambiguity.confidence(margin)),
        S.EXPLAINED_SHARE: None if np.isnan(result.explained_share) else float(result.explained_share),
    }


def _away_row(base: dict, obj_id: int, inst: int, event: str, score: float, loglik: float) -> dict:
    """The row of an instance away from a sequence's frame: no pose, no physical check, ``present`` false."""
    return {
        **base,
        S.STATUS: S.STATUS_OK,
        S.REASON: "",
        S.OBJ_ID: obj_id,
        S.INSTANCE: inst,
        S.SCORE: score,
        S.LOGLIK: float(loglik),
        S.PRESENT: False,
        S.EVENT: event,
    }


def final_columns(result: ImageResult) -> dict[str, list]:
    """The columns of the image's final physical check, per instance (:data:`FINAL_COLUMNS`):
    ``supported_by`` (obj_ids, 0 for the table), the 1 s displacement (mm), whether that is within
    the rest tolerance and how many times the estimate was re-settled; None where it was not run."""
    n, final = len(result.obj_ids), result.final
    if final is None:
        return {name: [None] * n for name in FINAL_COLUMNS}
    obj_ids = list(result.obj_ids)
    return {
        S.SUPPORTED_BY: [[S.TABLE_OBJ_ID if j < 0 else obj_ids[j] for j in on] for on in final.supports],
        S.DISPLACEMENT_1S_MM: [float(d * 1000.0) for d in final.displacement_m],
        S.AT_REST: [bool(a) for a in final.at_rest],
        S.RESETTLED: [int(final.rounds)] * n,
    }
