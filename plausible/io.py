"""Reading a run's outputs from Python: ``plausible.io.read_estimates(OUT)``.

    >>> from plausible.io import read_estimates
    >>> table = read_estimates("out/run")               # every image's rows, a pyarrow.Table
    >>> ok = read_estimates("out/run", ok_only=True)    # the estimated instances only
    >>> ok.column("R_m2c")[0]                           # 9 numbers, row-major, camera frame
    >>> ok.to_pandas()                                  # with pandas installed

The columns are those of :data:`plausible.schemas.estimates.ESTIMATES_SCHEMA` (units in the
names: ``t_m2c_mm`` in mm, ``x_m`` in m, angles in rad), except that ``R_m2c``,
``t_m2c_mm`` and ``quat_wxyz_world`` are fixed-size lists of 9, 3 and 4 numbers.
"""

from __future__ import annotations

import os
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from plausible.datasets import results_io
from plausible.schemas import estimates as S


def _fixed_size(column: pa.ChunkedArray, size: int) -> pa.Array:
    """A variable-size list column (each non-null list of ``size`` numbers) as a fixed-size list."""
    lists = column.combine_chunks()
    valid = pc.is_valid(lists)
    filled = pc.fill_null(lists, pa.scalar([float("nan")] * size, lists.type))
    return pa.FixedSizeListArray.from_arrays(pc.list_flatten(filled), size, mask=pc.invert(valid))


def read_estimates(out_dir: str | os.PathLike, ok_only: bool = False) -> pa.Table:
    """Every committed estimates row of a pose-estimation run's ``OUT/estimates/`` (the files its
    ``manifest.jsonl`` names), sorted by scene and image.

    Parameters
    ----------
    out_dir : path
        The job's OUT directory.
    ok_only : bool
        Keep only the estimated instances (drop the error rows of failed images).

    Returns
    -------
    pyarrow.Table
        ``R_m2c`` a fixed-size list of 9, ``t_m2c_mm`` of 3, ``quat_wxyz_world`` of 4.

    Raises
    ------
    FileNotFoundError
        When ``OUT/estimates/`` holds no estimates.
    """
    table = results_io.estimates_table(out_dir)
    if table.num_rows == 0:
        folder = Path(out_dir) / "estimates"
        raise FileNotFoundError(f"{folder}: no estimates (run `plausible estimate --out {out_dir}` first)")
    if ok_only:
        table = table.filter(pc.equal(table.column(S.STATUS), S.STATUS_OK))
    for name, size in S.LIST_LENGTHS.items():
        i = table.schema.get_field_index(name)
        table = table.set_column(i, pa.field(name, pa.list_(pa.float64(), size)), _fixed_size(table.column(name), size))
    return table
