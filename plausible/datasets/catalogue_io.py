"""Files of the catalogue job: ``catalogue.parquet`` and the per-annotation point and mesh PLYs.

Each reader is paired with its writer. On disk lengths are mm (camera frame of the annotated
image); in memory metres. Rows are plain dicts keyed by :mod:`plausible.schemas.catalogue` field names.

While a job runs, the rows committed since ``catalogue.parquet`` was last written are in its
journal (:class:`CatalogueWriter`), one JSON line each; the journal is gone when the job ends,
and a killed job's is replayed by the next (:func:`read_journal`).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from plausible.datasets import atomic, bop_io
from plausible.datasets.bop_io import MM_PER_M, DatasetError
from plausible.schemas import catalogue as S


def catalogue_dir(out_dir: str | os.PathLike) -> Path:
    """``OUT/catalogue``."""
    return Path(out_dir) / "catalogue"


def catalogue_path(out_dir: str | os.PathLike) -> Path:
    """``OUT/catalogue/catalogue.parquet``."""
    return catalogue_dir(out_dir) / "catalogue.parquet"


def points_relpath(annotation_id: str) -> str:
    """``points/<annotation_id>.ply`` (relative to ``OUT/catalogue``)."""
    return f"points/{annotation_id}.ply"


def mesh_relpath(annotation_id: str) -> str:
    """``meshes/<annotation_id>.ply`` (relative to ``OUT/catalogue``)."""
    return f"meshes/{annotation_id}.ply"


def journal_path(out_dir: str | os.PathLike) -> Path:
    """``OUT/catalogue/catalogue.journal.jsonl``: rows committed since ``catalogue.parquet`` was written."""
    return catalogue_dir(out_dir) / "catalogue.journal.jsonl"


def recording_path(out_dir: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``OUT/catalogue/recordings/<scene_id:06d>_<im_id:06d>.rrd``."""
    return catalogue_dir(out_dir) / "recordings" / f"{scene_id:06d}_{im_id:06d}.rrd"


# --------------------------------------------------------------------------- catalogue.parquet
def rows_to_table(rows: list[dict]) -> pa.Table:
    """A validated table of rows (missing keys are null)."""
    cols = {f.name: pa.array([r.get(f.name) for r in rows], type=f.type) for f in S.CATALOGUE_SCHEMA}
    return S.validate(pa.table(cols, schema=S.CATALOGUE_SCHEMA))


def save_catalogue(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write the catalogue (rows sorted by annotation id), validated, atomically."""
    rows = sorted(rows, key=lambda r: r[S.ANNOTATION_ID])
    table = rows_to_table(rows)
    with atomic.atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def load_catalogue(path: str | os.PathLike) -> list[dict]:
    """Read the catalogue's rows (validated); :class:`DatasetError` naming the file if it is bad."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise DatasetError(f"{path}: not a readable Parquet file ({e})") from e
    try:
        S.validate(table)
    except S.SchemaError as e:
        raise DatasetError(f"{path}: {e}") from e
    return table.to_pylist()


def canonical_row(row: dict) -> dict:
    """``row`` validated and as ``catalogue.parquet`` gives it back (plain Python values, every field)."""
    return rows_to_table([row]).to_pylist()[0]


def read_journal(path: str | os.PathLike) -> list[dict]:
    """The rows of a journal, oldest first ([] when there is none); a line that does not parse (the
    torn last line of a killed job) is left out."""
    path = Path(path)
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(canonical_row(json.loads(line)))
        except (ValueError, TypeError, KeyError, pa.ArrowException, S.SchemaError):
            continue
    return rows


class CatalogueWriter:
    """``catalogue.parquet`` and its journal, committing rows one by one.

    A row is committed when its line is in the journal (its PLYs were written before, atomically):
    a killed job leaves whole annotations, and the next one reads them back from
    ``catalogue.parquet`` and the journal. ``catalogue.parquet`` is rewritten (atomically, the
    journal emptied after) at most every ``save_every_s`` and by :meth:`close`, which removes the
    journal.

    Parameters
    ----------
    out_dir : path
        The job's OUT.
    rows : dict
        ``annotation_id -> row`` already in the catalogue (written at once).
    save_every_s : float
    """

    def __init__(self, out_dir: str | os.PathLike, rows: dict[str, dict], save_every_s: float):
        self.path, self.journal = catalogue_path(out_dir), journal_path(out_dir)
        self.rows = dict(rows)
        self.save_every_s = save_every_s
        self.journal.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.journal, "w", encoding="utf-8")  # noqa: SIM115 (held for the run)
        self.save()

    def commit(self, row: dict) -> None:
        """Commit one annotation's row (its files already written)."""
        row = canonical_row(row)
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()
        self.rows[row[S.ANNOTATION_ID]] = row
        if time.perf_counter() - self._saved > self.save_every_s:
            self.save()

    def save(self) -> None:
        """Rewrite ``catalogue.parquet`` from every committed row, then empty the journal."""
        save_catalogue(self.path, list(self.rows.values()))
        self._file.seek(0)
        self._file.truncate()
        self._file.flush()
        self._saved = time.perf_counter()

    def close(self) -> None:
        """Write ``catalogue.parquet`` a last time and remove the journal."""
        self.save()
        self._file.close()
        self.journal.unlink(missing_ok=True)


# --------------------------------------------------------------------------- point clouds
@dataclass(frozen=True)
class PointCloud:
    """A point cloud read back from PLY (metres).

    Attributes
    ----------
    points_m : (k, 3) float64
    normals : (k, 3) float64 or None
    colors : (k, 3) uint8 or None
    source : (k,) uint8 or None
        Where each point came from (``plausible.pipeline.catalogue.extraction.SOURCE_*``).
    """

    points_m: np.ndarray
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    source: np.ndarray | None = None


def save_points(
    path: str | os.PathLike,
    points_m: np.ndarray,
    normals: np.ndarray | None = None,
    colors: np.ndarray | None = None,
    source: np.ndarray | None = None,
) -> None:
    """Write a point cloud as binary little-endian PLY in mm, atomically.

    Parameters
    ----------
    points_m : (k, 3) float64, m
    normals : (k, 3) float64, optional (unit)
    colors : (k, 3) uint8, optional
    source : (k,) uint8, optional
        Written as the vertex property ``source``.
    """
    pts = np.asarray(points_m, np.float64).reshape(-1, 3)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if source is not None:
        fields += [("source", "u1")]
    rec = np.zeros(len(pts), dtype=fields)
    for i, c in enumerate("xyz"):
        rec[c] = pts[:, i] * MM_PER_M
    if normals is not None:
        n = np.asarray(normals, np.float64).reshape(-1, 3)
        for i, c in enumerate(("nx", "ny", "nz")):
            rec[c] = n[:, i]
    if colors is not None:
        col = np.asarray(colors, np.uint8).reshape(-1, 3)
        for i, c in enumerate(("red", "green", "blue")):
            rec[c] = col[:, i]
    if source is not None:
        rec["source"] = np.asarray(source, np.uint8).reshape(-1)
    ply_type = {"<f4": "float", "u1": "uchar"}
    header = "ply\nformat binary_little_endian 1.0\ncomment units mm, camera frame\n"
    header += f"element vertex {len(pts)}\n"
    header += "".join(f"property {ply_type[t]} {name}\n" for name, t in fields)
    header += "end_header\n"
    atomic.write_bytes(path, header.encode("ascii") + rec.tobytes())


def load_points(path: str | os.PathLike) -> PointCloud:
    """Read a point-cloud PLY in mm (as :func:`save_points` writes, or any vertex PLY)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise DatasetError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        # Other encodings: let trimesh parse them.
        import trimesh

        pc = trimesh.load(path, process=False)
        return PointCloud(np.asarray(pc.vertices, np.float64) / MM_PER_M)
    types = {
        "float": "<f4",
        "double": "<f8",
        "uchar": "u1",
        "int": "<i4",
        "uint": "<u4",
        "short": "<i2",
        "ushort": "<u2",
    }
    n, fields, in_vertex = 0, [], False
    for line in header:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            n, in_vertex = int(parts[2]), True
        elif parts[:1] == ["element"]:
            in_vertex = False
        elif parts[:1] == ["property"] and in_vertex:
            if parts[1] not in types:
                raise DatasetError(f"{path}: unsupported vertex property type {parts[1]}")
            fields.append((parts[2], types[parts[1]]))
    dtype = np.dtype(fields)
    body = data[end + len(b"end_header\n") :]
    if len(body) < n * dtype.itemsize:
        raise DatasetError(f"{path}: truncated ({len(body)} bytes for {n} vertices)")
    rec = np.frombuffer(body[: n * dtype.itemsize], dtype=dtype)
    names = dtype.names
    if not all(c in names for c in "xyz"):
        raise DatasetError(f"{path}: vertices lack x, y, z")
    pts = np.stack([rec[c] for c in "xyz"], axis=1).astype(np.float64) / MM_PER_M
    nrm = np.stack([rec[c] for c in ("nx", "ny", "nz")], axis=1).astype(np.float64) if "nx" in names else None
    col = np.stack([rec[c] for c in ("red", "green", "blue")], axis=1).astype(np.uint8) if "red" in names else None
    src = rec["source"].astype(np.uint8) if "source" in names else None
    return PointCloud(pts, nrm, col, src)


# --------------------------------------------------------------------------- meshes
def save_mesh(path: str | os.PathLike, vertices_m: np.ndarray, faces: np.ndarray) -> None:
    """Write a triangle mesh given in metres as PLY in mm, atomically."""
    import trimesh

    bop_io.save_mesh(
        path, trimesh.Trimesh(np.asarray(vertices_m, np.float64), np.asarray(faces, np.int64), process=False)
    )


def load_mesh(path: str | os.PathLike):
    """Read a mesh PLY in mm: a ``trimesh.Trimesh`` in metres."""
    return bop_io.load_mesh(path)
