"""Schema checks shared by every table the jobs write: names, types, nulls, list lengths."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)


class SchemaError(ValueError):
    """A table does not match its schema."""


def check_table(table: pa.Table, schema: pa.Schema, list_lengths: dict[str, int]) -> None:
    """Raise :class:`SchemaError` unless ``table`` has ``schema``'s fields, in order, with their
    types, no nulls in non-nullable fields, and lists of the given lengths (nulls allowed)."""
    if table.schema.names != schema.names:
        raise SchemaError(f"fields {table.schema.names} != {schema.names}")
    for f in schema:
        col = table.column(f.name)
        if col.type != f.type:
            raise SchemaError(f"field {f.name}: type {col.type} != {f.type}")
        if not f.nullable and col.null_count:
            raise SchemaError(f"field {f.name}: {col.null_count} nulls in a non-nullable field")
    for name, n in list_lengths.items():
        if name in schema.names:
            lengths = pa.compute.list_value_length(table.column(name)).to_pylist()
            bad_len = [x for x in lengths if x is not None and x != n]
            if bad_len:
                raise SchemaError(f"field {name}: lists must hold {n} numbers, found {bad_len[0]}")
