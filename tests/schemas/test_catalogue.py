"""The catalogue schema: field names, types and the ok/failed invariants."""

import pyarrow as pa
import pytest

from plausible.schemas import catalogue as S


def _table(**cols):
    base = {f.name: pa.array([None], type=f.type) for f in S.CATALOGUE_SCHEMA}
    base.update(
        {
            S.ANNOTATION_ID: pa.array(["a"]),
            S.SCENE_ID: pa.array([1], pa.int32()),
            S.IM_ID: pa.array([0], pa.int32()),
            S.STATUS: pa.array([S.STATUS_FAILED]),
            S.FAILURE: pa.array(["empty_segment"]),
            S.REASON: pa.array(["few points"]),
            S.N_GEOMETRIC: pa.array([1], pa.int32()),
            S.N_SYMMETRY: pa.array([0], pa.int32()),
            S.WALL_TIME_S: pa.array([0.1]),
            S.CONFIG_DIGEST: pa.array(["d"]),
            S.SEED: pa.array([0], pa.int64()),
        }
    )
    base.update(cols)
    return pa.table(base, schema=S.CATALOGUE_SCHEMA)


def test_a_failed_row_validates():
    assert S.validate(_table()).num_rows == 1


def test_field_order_and_types_are_checked():
    t = _table()
    with pytest.raises(S.SchemaError, match="fields"):
        S.validate(t.drop_columns([S.SEED]))
    bad = t.set_column(t.schema.get_field_index(S.SEED), S.SEED, pa.array([0], pa.int32()))
    with pytest.raises(S.SchemaError, match="type"):
        S.validate(bad)


def test_failed_rows_without_reason_or_with_unknown_codes_are_refused():
    with pytest.raises(S.SchemaError):
        S.validate(_table(**{S.REASON: pa.array([None], pa.string())}))
    with pytest.raises(S.SchemaError):
        S.validate(_table(**{S.FAILURE: pa.array(["nope"])}))


def test_the_pipeline_failure_codes_are_all_known():
    from plausible.pipeline.catalogue.extraction import FAILURES

    assert set(FAILURES) <= set(S.FAILURE_CODES)
