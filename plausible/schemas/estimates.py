"""Arrow schema of ``OUT/estimates/*.parquet``: one row per estimated instance, or one error row per image."""

from __future__ import annotations

import pyarrow as pa

from plausible.pipeline.events import EVENTS  # noqa: F401  (EVENT's values, FORMATS.md "Sequences")
from plausible.schemas.validation import SchemaError, check_table  # noqa: F401  (SchemaError is part of this API)

STATUS_OK = "ok"
STATUS_ERROR = "error"

# Field names, in schema order.
SCENE_ID, IM_ID, STATUS, REASON, METHOD = "scene_id", "im_id", "status", "reason", "method"
OBJ_ID, INSTANCE = "obj_id", "instance"
R_M2C, T_M2C_MM = "R_m2c", "t_m2c_mm"  # BOP form: camera frame, row-major rotation, mm
X_M, Y_M, Z_M, ROLL, PITCH, YAW = "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"  # paper form, world frame
QUAT_WXYZ = "quat_wxyz_world"
SCORE, LOGLIK = "score", "loglik"
SETTLED, ITERATIONS, EVALUATIONS, CONVERGED = "settled", "iterations", "evaluations", "converged"
TIME_S, LATENCY_S, SEED, PLANE_ESTIMATED = "time_s", "latency_s", "seed", "plane_estimated"
PLANE_REFINED_DEG, PLANE_REFINED_MM = "plane_refined_deg", "plane_refined_mm"
MARGIN, CONFIDENCE, EXPLAINED_SHARE = "margin_loglik", "confidence", "explained_share"
SUPPORTED_BY, DISPLACEMENT_1S_MM = "supported_by", "displacement_1s_mm"
AT_REST, RESETTLED = "at_rest", "resettled"
PRESENT, EVENT, EVENT_CONFIDENCE, CORRECTED = "present", "event", "event_confidence", "corrected"
TABLE_OBJ_ID = 0  # what supported_by names the support plane by

ESTIMATES_SCHEMA = pa.schema(
    [
        pa.field(SCENE_ID, pa.int32(), nullable=False),
        pa.field(IM_ID, pa.int32(), nullable=False),
        pa.field(STATUS, pa.string(), nullable=False),  # "ok" | "error"
        pa.field(REASON, pa.string(), nullable=False),  # why an image failed; "" when ok
        pa.field(METHOD, pa.string(), nullable=False),  # "pipf", ...
        pa.field(OBJ_ID, pa.int32()),  # null on error rows
        pa.field(INSTANCE, pa.int32()),  # index among the image's instances of obj_id
        # Variable-size lists, their lengths checked by validate(): pyarrow 20 cannot read back a
        # null fixed-size list from Parquet (error rows have none).
        pa.field(R_M2C, pa.list_(pa.float64())),  # 9 numbers
        pa.field(T_M2C_MM, pa.list_(pa.float64())),  # 3 numbers
        pa.field(X_M, pa.float64()),
        pa.field(Y_M, pa.float64()),
        pa.field(Z_M, pa.float64()),
        pa.field(ROLL, pa.float64()),  # R_world_obj = Rz(yaw) Ry(pitch) Rx(roll)
        pa.field(PITCH, pa.float64()),
        pa.field(YAW, pa.float64()),
        pa.field(QUAT_WXYZ, pa.list_(pa.float64())),  # 4 numbers
        pa.field(SCORE, pa.float64()),  # exp(loglik / pixels): 1 = perfect depth agreement
        pa.field(LOGLIK, pa.float64()),  # the estimate's log-likelihood
        pa.field(SETTLED, pa.bool_()),  # the estimate came to rest within the physics time limit
        pa.field(ITERATIONS, pa.int32()),
        pa.field(EVALUATIONS, pa.int64()),  # particle evaluations spent on the image
        pa.field(CONVERGED, pa.bool_()),  # stopped by the convergence test (not the iteration limit)
        # seconds of work spent on the image: its particles on the workers plus the driver's work
        # for it, not time spent waiting while other images were in flight (the BOP CSV's time)
        pa.field(TIME_S, pa.float64(), nullable=False),
        pa.field(LATENCY_S, pa.float64(), nullable=False),  # from starting the image to its estimate, waits included
        pa.field(SEED, pa.int64(), nullable=False),  # the run's seed
        pa.field(PLANE_ESTIMATED, pa.bool_()),  # world frame from the depth's support plane (no cam_R_w2c)
        # the given world frame was moved onto the observed table: by this angle and this offset
        # (null when it stood)
        pa.field(PLANE_REFINED_DEG, pa.float64()),
        pa.field(PLANE_REFINED_MM, pa.float64()),
        # how sure the instance's place is: the log-likelihood margin of the estimate over the best
        # scored scene that puts this instance elsewhere (> 2 cm or > 15 deg away), and
        # 1 / (1 + exp(-margin)) (0.5 = a tie, two places explain the depth equally); null for icp
        pa.field(MARGIN, pa.float64()),
        pa.field(CONFIDENCE, pa.float64()),
        # share of the observed points over the table (above the support plane) within 1 cm of the
        # estimated objects' surfaces; the same on every row of the image
        pa.field(EXPLAINED_SHARE, pa.float64()),
        # what the instance rests on in the final physical state (FORMATS.md): the obj_ids of the
        # instances it rests on from above or leans on, 0 for the support plane (a box leaning on
        # box 2 and standing on the table: [0, 2]); null on error rows and where the check did not run
        pa.field(SUPPORTED_BY, pa.list_(pa.int32())),
        # how far (mm) the instance moves in 1 s of plain simulation from the reported pose at rest:
        # ~0 for a physically stable estimate (null where not tested)
        pa.field(DISPLACEMENT_1S_MM, pa.float64()),
        # the instance stays put: displacement_1s_mm within FinalCheckConfig.rest_tol_m (5 mm);
        # False flags a scene that still moves after its re-settling (null where not tested)
        pa.field(AT_REST, pa.bool_()),
        # times the image's estimate, moving more than that, was replaced by where 1 s of plain
        # simulation left it (FinalCheckConfig.resettle_rounds at most; 0: the estimate as the
        # filter found it, always for pf and icp); the reported poses, loglik and score are of the
        # re-settled scene, the same on every row of the image (null where not tested)
        pa.field(RESETTLED, pa.int32()),
        # sequences (FORMATS.md): whether the instance is in the scene in this frame (always true outside
        # sequences; an instance not present has no pose here and no BOP CSV row), and what happened to it
        # since the previous frame: "none", "moved", "added" or "removed" (null on error rows)
        pa.field(PRESENT, pa.bool_()),
        pa.field(EVENT, pa.string()),
        # how sure the event is: 1 / (1 + exp(-margin)), the margin the frame's log-likelihood over the same
        # scene with this instance's change undone (where the last frame had it, or away again); null when the
        # event is "none" or the change was not scored
        pa.field(EVENT_CONFIDENCE, pa.float64()),
        # the instance's reported pose changed past the "moved" rule with no event: the last frame's estimate
        # was corrected (a tracked frame's search of an object the depth did not say had moved); null outside
        # sequences and on error rows
        pa.field(CORRECTED, pa.bool_()),
    ]
)


LIST_LENGTHS = {R_M2C: 9, T_M2C_MM: 3, QUAT_WXYZ: 4}


def validate(table: pa.Table, schema: pa.Schema = ESTIMATES_SCHEMA) -> pa.Table:
    """Check ``table`` against ``schema`` (names, types, non-null fields, list lengths, status
    values); return it unchanged."""
    check_table(table, schema, LIST_LENGTHS)
    status = table.column(STATUS).to_pylist()
    bad = set(status) - {STATUS_OK, STATUS_ERROR}
    if bad:
        raise SchemaError(f"field {STATUS}: unknown values {sorted(bad)}")
    events = set(table.column(EVENT).to_pylist()) - set(EVENTS) - {None}
    if events:
        raise SchemaError(f"field {EVENT}: unknown values {sorted(events)}")
    return table
