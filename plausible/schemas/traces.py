"""Arrow schema of ``OUT/traces/*.parquet``: one row per iteration of an image's estimator (convergence)."""

from __future__ import annotations

import pyarrow as pa

SCENE_ID, IM_ID, METHOD, ITERATION = "scene_id", "im_id", "method", "iteration"
EVALUATIONS = "evaluations"  # cumulative particle evaluations after this iteration
BEST_LOGLIK, ITER_BEST_LOGLIK, ITER_MEAN_LOGLIK = "best_loglik", "iteration_best_loglik", "iteration_mean_loglik"
BEST_STATE = "best_state_world"  # (m * 7) flattened: x, y, z (m), qw, qx, qy, qz per object
BETA, ESS, SIGMA_POS, SIGMA_ROT = "beta", "ess", "sigma_pos_m", "sigma_rot_rad"

TRACES_SCHEMA = pa.schema(
    [
        pa.field(SCENE_ID, pa.int32(), nullable=False),
        pa.field(IM_ID, pa.int32(), nullable=False),
        pa.field(METHOD, pa.string(), nullable=False),
        pa.field(ITERATION, pa.int32(), nullable=False),
        pa.field(EVALUATIONS, pa.int64(), nullable=False),
        pa.field(BEST_LOGLIK, pa.float64(), nullable=False),
        pa.field(ITER_BEST_LOGLIK, pa.float64(), nullable=False),
        pa.field(ITER_MEAN_LOGLIK, pa.float64(), nullable=False),
        pa.field(BEST_STATE, pa.list_(pa.float64()), nullable=False),
        pa.field(BETA, pa.float64(), nullable=False),
        pa.field(ESS, pa.float64(), nullable=False),
        pa.field(SIGMA_POS, pa.float64(), nullable=False),
        pa.field(SIGMA_ROT, pa.float64(), nullable=False),
    ]
)
