"""Files of the catalogue job: ``catalogue.parquet`` and the per-annotation point and mesh PLYs.

Each reader is paired with its writer. On disk lengths are mm (camera frame of the annotated
image); in memory metres. Rows are plain dicts keyed by :mod:`plausible.schemas.catalogue` field names.
"""

from __future__ import annotations

import os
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
