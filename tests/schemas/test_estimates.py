import pyarrow as pa
import pytest

from plausible.datasets import results_io
from plausible.schemas import estimates as S


def test_writer_rejects_rows_that_break_the_schema(tmp_path):
    good = [
        {
            S.SCENE_ID: 1,
            S.IM_ID: 0,
            S.STATUS: "error",
            S.REASON: "x",
            S.METHOD: "pipf",
            S.TIME_S: 0.1,
            S.LATENCY_S: 0.2,
            S.SEED: 0,
        }
    ]
    results_io.save_estimates(tmp_path / "a.parquet", good)
    assert results_io.load_estimates(tmp_path / "a.parquet")[0][S.REASON] == "x"
    with pytest.raises(S.SchemaError):
        results_io.save_estimates(tmp_path / "b.parquet", [dict(good[0], status="maybe")])
    with pytest.raises((S.SchemaError, pa.ArrowInvalid, pa.ArrowTypeError, TypeError)):
        results_io.save_estimates(tmp_path / "c.parquet", [dict(good[0], R_m2c=[1.0, 2.0])])
    assert not (tmp_path / "b.parquet").exists() and not (tmp_path / "c.parquet").exists()
    assert not list(tmp_path.glob("*.tmp"))


def test_validate_names_the_field():
    t = pa.table({"scene_id": pa.array([1], pa.int64())})
    with pytest.raises(S.SchemaError, match="fields"):
        S.validate(t)
