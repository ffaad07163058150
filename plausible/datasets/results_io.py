"""Result files of the pose-estimation job: per-image estimates Parquet and the BOP results CSV.

Each reader is paired with its writer. On disk translations are mm (BOP); rows are plain
dicts keyed by the field names of :mod:`plausible.schemas.estimates`.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from plausible.datasets import atomic
from plausible.schemas import estimates as S


def estimates_path(out_dir: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``OUT/estimates/<scene_id:06d>_<im_id:06d>.parquet``."""
    return Path(out_dir) / "estimates" / f"{scene_id:06d}_{im_id:06d}.parquet"


def save_estimates(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write one image's rows as Parquet, validated against the schema, atomically."""
    columns = {f.name: [r.get(f.name) for r in rows] for f in S.ESTIMATES_SCHEMA}
    table = S.validate(
        pa.table(
            {f.name: pa.array(columns[f.name], type=f.type) for f in S.ESTIMATES_SCHEMA}, schema=S.ESTIMATES_SCHEMA
        )
    )
    with atomic.atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def load_estimates(path: str | os.PathLike) -> list[dict]:
    """Read one image's rows (validated against the schema)."""
    table = S.validate(pq.read_table(path))
    return table.to_pylist()


def load_all_estimates(out_dir: str | os.PathLike) -> list[dict]:
    """Rows of every ``OUT/estimates/*.parquet``, sorted by file name."""
    rows = []
    for p in sorted((Path(out_dir) / "estimates").glob("*.parquet")):
        rows += load_estimates(p)
    return rows


def traces_path(out_dir: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``OUT/traces/<scene_id:06d>_<im_id:06d>.parquet``."""
    return Path(out_dir) / "traces" / f"{scene_id:06d}_{im_id:06d}.parquet"


def save_traces(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write one image's per-iteration rows (plausible.schemas.traces), atomically."""
    from plausible.schemas.traces import TRACES_SCHEMA

    table = pa.table(
        {f.name: pa.array([r[f.name] for r in rows], type=f.type) for f in TRACES_SCHEMA}, schema=TRACES_SCHEMA
    )
    with atomic.atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def load_traces(path: str | os.PathLike) -> list[dict]:
    """Read one image's per-iteration rows."""
    from plausible.schemas.traces import TRACES_SCHEMA

    table = pq.read_table(path)
    if not table.schema.equals(TRACES_SCHEMA, check_metadata=False):
        raise ValueError(f"{path}: schema {table.schema} is not the traces schema")
    return table.to_pylist()


BOP_HEADER = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def _letters_and_digits(text: str) -> str:
    return "".join(c for c in text if c.isalnum())


def bop_dataset_name(dataset: str) -> str:
    """The dataset's name as it stands in a BOP result file name: the folder name with every
    character other than letters and digits dropped (FORMATS.md), ``my_boxes-v2`` -> ``myboxesv2``.

    The BOP toolkit (``bop_toolkit_lib/inout.py::parse_result_filename``) splits the name at
    ``.``, then ``_``, then ``-``; a name holding none of letters or digits becomes ``dataset``.
    """
    return _letters_and_digits(dataset) or "dataset"


def bop_split_name(split: str) -> str:
    """The split as it stands in a BOP result file name: a split folder ``<split>_<type>`` (BOP's
    ``test_primesense``) is written ``<split>-<type>``, as the toolkit parses it; each part keeps
    only its letters and digits. ``test`` stays ``test``."""
    parts = [_letters_and_digits(p) for p in split.split("_", 1)]
    return "-".join(p for p in parts if p) or "split"


def bop_csv_path(out_dir: str | os.PathLike, method: str, dataset: str, split: str) -> Path:
    """``OUT/bop/<method>_<dataset>-<split>.csv``, with the names BOP tools can parse:
    ``dataset`` (the DATASET folder's name) through :func:`bop_dataset_name` and ``split``
    through :func:`bop_split_name`; ``my_boxes-1``, ``test`` -> ``pipf_myboxes1-test.csv``."""
    return Path(out_dir) / "bop" / f"{method.lower()}_{bop_dataset_name(dataset)}-{bop_split_name(split)}.csv"


def save_bop_csv(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write the BOP results CSV of the ``ok`` rows, atomically (R: 9 numbers, t: 3 numbers in mm)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(BOP_HEADER)
    for r in rows:
        if r[S.STATUS] != S.STATUS_OK:
            continue
        w.writerow(
            [
                r[S.SCENE_ID],
                r[S.IM_ID],
                r[S.OBJ_ID],
                f"{r[S.SCORE]:.6f}",
                " ".join(f"{v:.8f}" for v in r[S.R_M2C]),
                " ".join(f"{v:.4f}" for v in r[S.T_M2C_MM]),
                f"{r[S.TIME_S]:.3f}",
            ]
        )
    atomic.write_text(path, buf.getvalue())


def load_bop_csv(path: str | os.PathLike) -> list[dict]:
    """Read a BOP results CSV: dicts with ``scene_id``, ``im_id``, ``obj_id``, ``score``,
    ``R`` (3, 3), ``t_m`` (3,) in metres, ``time``."""
    path = Path(path)
    out = []
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != BOP_HEADER:
            raise ValueError(f"{path}: header {reader.fieldnames} is not {BOP_HEADER}")
        for i, rec in enumerate(reader, start=2):
            try:
                R = np.array(rec["R"].split(), dtype=np.float64).reshape(3, 3)
                t = np.array(rec["t"].split(), dtype=np.float64).reshape(3) / 1000.0
            except ValueError as e:
                raise ValueError(f"{path}:{i}: bad R or t ({e})") from e
            out.append(
                {
                    "scene_id": int(rec["scene_id"]),
                    "im_id": int(rec["im_id"]),
                    "obj_id": int(rec["obj_id"]),
                    "score": float(rec["score"]),
                    "R": R,
                    "t_m": t,
                    "time": float(rec["time"]),
                }
            )
    return out
