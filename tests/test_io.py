"""``plausible.io.read_estimates``: a run's estimates as one Arrow table, rotations as fixed-size lists."""

import numpy as np
import pyarrow as pa
import pytest

from plausible.datasets import results_io
from plausible.datasets.output_store import OutputStore
from plausible.io import read_estimates
from plausible.schemas import estimates as S


def _row(scene, im, status="ok", **kw):
    base = {
        S.SCENE_ID: scene,
        S.IM_ID: im,
        S.STATUS: status,
        S.REASON: "",
        S.METHOD: "pipf",
        S.TIME_S: 1.0,
        S.LATENCY_S: 2.0,
        S.SEED: 0,
    }
    if status == "ok":
        base.update(
            {
                S.OBJ_ID: 1,
                S.INSTANCE: 0,
                S.R_M2C: np.eye(3).reshape(-1).tolist(),
                S.T_M2C_MM: [1.0, 2.0, 3.0],
                S.X_M: 0.0,
                S.Y_M: 0.0,
                S.Z_M: 0.0,
                S.ROLL: 0.0,
                S.PITCH: 0.0,
                S.YAW: 0.0,
                S.QUAT_WXYZ: [1.0, 0.0, 0.0, 0.0],
                S.SCORE: 0.5,
                S.LOGLIK: -3.0,
                S.SETTLED: True,
                S.ITERATIONS: 2,
                S.EVALUATIONS: 10,
                S.CONVERGED: False,
                S.PLANE_ESTIMATED: False,
            }
        )
    else:
        base[S.REASON] = "bad.png: not a PNG"
    return {**base, **kw}


HEADER = {"method": "pipf", "seed": 0, "config_digest": "x", "dataset": "d", "split": "test"}


def _commit(out, *images):
    """Commit each ``(scene, im, status)`` image as its own batch, as the job does."""
    with OutputStore(out, HEADER) as store:
        for scene, im, status in images:
            store.add((scene, im), status, [_row(scene, im, status)], [])
            store.commit()


def test_read_estimates_gives_fixed_size_rotations_and_keeps_error_rows(tmp_path):
    _commit(tmp_path, (2, 0, "ok"), (1, 0, "error"))
    t = read_estimates(tmp_path)
    assert t.num_rows == 2 and t.column(S.SCENE_ID).to_pylist() == [1, 2]
    assert t.schema.field(S.R_M2C).type == pa.list_(pa.float64(), 9)
    assert t.schema.field(S.T_M2C_MM).type == pa.list_(pa.float64(), 3)
    assert t.column(S.R_M2C)[0].as_py() is None and t.column(S.R_M2C)[1].as_py() == np.eye(3).reshape(-1).tolist()
    ok = read_estimates(tmp_path, ok_only=True)
    assert ok.num_rows == 1 and ok.column(S.T_M2C_MM)[0].as_py() == [1.0, 2.0, 3.0]
    R = np.asarray(ok.column(S.R_M2C).combine_chunks().flatten()).reshape(-1, 3, 3)
    assert np.allclose(R[0], np.eye(3))


def test_read_estimates_reads_only_committed_files(tmp_path):
    _commit(tmp_path, (1, 0, "ok"))
    # a file written by a job killed before its manifest line: not part of the run
    results_io.save_estimates(tmp_path / "estimates" / "part-dead-000000.parquet", [_row(9, 0)])
    assert read_estimates(tmp_path).column(S.SCENE_ID).to_pylist() == [1]


def test_read_estimates_names_the_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no estimates"):
        read_estimates(tmp_path)
