"""Result files of the pose-estimation job: the estimates and traces Parquet datasets and the BOP CSV.

The job writes the Parquet files through :mod:`plausible.datasets.output_store` (many images
per file, committed by its manifest); the readers here read the committed files only. On disk
translations are mm (BOP); rows are plain dicts keyed by the field names of
:mod:`plausible.schemas.estimates`.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)
import pyarrow.parquet as pq

from plausible.datasets import atomic
from plausible.datasets.output_store import committed_estimates_in_order, committed_parts
from plausible.datasets.output_store import estimates_table as _estimates_table
from plausible.schemas import estimates as S


def save_estimates(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write estimates rows as one Parquet file, validated against the schema, atomically."""
    with atomic.atomic_path(path) as tmp:
        pq.write_table(_estimates_table(rows), tmp)


def load_estimates(path: str | os.PathLike) -> list[dict]:
    """Read one Parquet file's estimates rows (validated against the schema)."""
    table = S.validate(pq.read_table(path))
    return table.to_pylist()


def _read_committed(
    out_dir: str | os.PathLike, folder: str, schema: pa.Schema, columns: list[str] | None = None
) -> pa.Table:
    """The committed files of ``OUT/<folder>/`` as one table (``columns`` only, when given),
    sorted (stably) by scene and image."""
    import pyarrow.dataset as pds

    files = [str(p) for p in committed_parts(out_dir, folder)]
    if not files:
        table = schema.empty_table()
        return table.select(columns) if columns else table
    table = pds.dataset(files, schema=schema, format="parquet").to_table(columns=columns)
    return table.sort_by([(S.SCENE_ID, "ascending"), (S.IM_ID, "ascending")])


def estimates_table(out_dir: str | os.PathLike) -> pa.Table:
    """Every committed estimates row of a run's OUT (one manifest read, then its files), validated,
    sorted by scene and image (each image's rows in their written order)."""
    return S.validate(_read_committed(out_dir, "estimates", S.ESTIMATES_SCHEMA))


def load_all_estimates(out_dir: str | os.PathLike) -> list[dict]:
    """The rows of :func:`estimates_table` as dicts."""
    return estimates_table(out_dir).to_pylist()


def estimates_by_image(out_dir: str | os.PathLike) -> dict[tuple[int, int], list[dict]]:
    """``{(scene_id, im_id): rows}`` of a run's committed estimates."""
    out: dict[tuple[int, int], list[dict]] = {}
    for r in load_all_estimates(out_dir):
        out.setdefault((r[S.SCENE_ID], r[S.IM_ID]), []).append(r)
    return out


def load_all_traces(out_dir: str | os.PathLike) -> list[dict]:
    """Every committed per-iteration row (plausible.schemas.traces), sorted by scene and image."""
    from plausible.schemas.traces import TRACES_SCHEMA

    return _read_committed(out_dir, "traces", TRACES_SCHEMA).to_pylist()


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


def save_bop_csv(path: str | os.PathLike, rows: Iterable[dict]) -> None:
    """Write the BOP results CSV of the ``ok`` rows of instances present (all but those away in a sequence's
    frame), atomically (R: 9 numbers, t: 3 numbers in mm)."""
    with atomic.atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(BOP_HEADER)
        for r in rows:
            if r[S.STATUS] != S.STATUS_OK or r.get(S.PRESENT) is False:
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


CSV_COLUMNS = (S.SCENE_ID, S.IM_ID, S.STATUS, S.OBJ_ID, S.SCORE, S.R_M2C, S.T_M2C_MM, S.TIME_S, S.PRESENT)


def rebuild_bop_csv(out_dir: str | os.PathLike, path: str | os.PathLike, batch_rows: int = 2048) -> int:
    """Write the BOP CSV at ``path`` from the committed estimates of ``out_dir``, sorted by scene
    and image, in one pass over the committed files
    (:func:`plausible.datasets.output_store.committed_estimates_in_order`) turning ``batch_rows``
    rows at a time into dicts: the memory it takes does not grow with the run. Returns the
    number of rows written."""
    written = 0

    def rows() -> Iterator[dict]:
        nonlocal written
        for table in committed_estimates_in_order(out_dir, list(CSV_COLUMNS)):
            ok = pa.compute.equal(table.column(S.STATUS), S.STATUS_OK)
            away = pa.compute.fill_null(pa.compute.equal(table.column(S.PRESENT), False), False)
            table = table.filter(pa.compute.and_(ok, pa.compute.invert(away)))  # an instance away has no row
            written += table.num_rows
            for batch in table.to_batches(max_chunksize=batch_rows):
                yield from batch.to_pylist()

    save_bop_csv(path, rows())
    return written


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
