"""A BOP ``models/`` folder on its own: writing one (meshes, ``models_info.json``,
``models_physics.json``) and reading it, with the continuous symmetries, in place of a
dataset's models.

Everything on disk is in mm (FORMATS.md); everything returned or taken is in metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io
from plausible.datasets.bop_io import MM_PER_M, DatasetError
from plausible.datasets.dataset import DEFAULT_FRICTION, DEFAULT_RESTITUTION, Dataset, model_from_files
from plausible.pipeline.types import ObjectModel

INFO_FILE, PHYSICS_FILE = "models_info.json", "models_physics.json"
SOURCES_FILE = "models_sources.json"  # extension: which catalogue annotation each model came from


@dataclass(frozen=True)
class ModelEntry:
    """One model to write: its mesh in its model frame and what ``models_*.json`` say of it."""

    obj_id: int
    vertices_m: np.ndarray  # (k, 3) float64, model frame, m
    faces: np.ndarray  # (f, 3) int64
    name: str
    mass_kg: float
    friction: float = DEFAULT_FRICTION
    restitution: float = DEFAULT_RESTITUTION
    symmetries_discrete: tuple = ()  # (4, 4) float64 transforms of the model frame, t in m
    symmetries_continuous: tuple = ()  # ((3,) unit axis, (3,) offset m) pairs
    source: dict = field(default_factory=dict)  # provenance written to models_sources.json


def _diameter_m(vertices: np.ndarray) -> float:
    from scipy.spatial import ConvexHull
    from scipy.spatial.distance import pdist

    hull = vertices[ConvexHull(vertices).vertices]
    return float(pdist(hull).max())


def info_entry(e: ModelEntry) -> dict:
    """The ``models_info.json`` entry of a model (mm)."""
    v = np.asarray(e.vertices_m, np.float64)
    lo, size = v.min(axis=0) * MM_PER_M, (v.max(axis=0) - v.min(axis=0)) * MM_PER_M
    out = {
        "diameter": _diameter_m(v) * MM_PER_M,
        **{f"min_{a}": float(lo[i]) for i, a in enumerate("xyz")},
        **{f"size_{a}": float(size[i]) for i, a in enumerate("xyz")},
    }
    if e.symmetries_discrete:
        mats = []
        for T in e.symmetries_discrete:
            T = np.array(T, np.float64)
            T[:3, 3] *= MM_PER_M
            mats.append([float(x) for x in T.reshape(-1)])
        out["symmetries_discrete"] = mats
    if e.symmetries_continuous:
        out["symmetries_continuous"] = [
            {"axis": [float(x) for x in a], "offset": [float(x) * MM_PER_M for x in o]}
            for a, o in e.symmetries_continuous
        ]
    return out


def save_models(models_dir: str | os.PathLike, entries: list[ModelEntry]) -> None:
    """Write ``obj_XXXXXX.ply`` (mm), ``models_info.json``, ``models_physics.json`` and
    ``models_sources.json`` into ``models_dir``, each file atomically."""
    import trimesh

    d = Path(models_dir)
    for e in entries:
        bop_io.save_mesh(d / f"obj_{e.obj_id:06d}.ply", trimesh.Trimesh(e.vertices_m, e.faces, process=False))
    bop_io.save_models_info(d / INFO_FILE, {e.obj_id: info_entry(e) for e in entries})
    bop_io.save_models_physics(
        d / PHYSICS_FILE,
        {
            e.obj_id: {"name": e.name, "mass_kg": e.mass_kg, "friction": e.friction, "restitution": e.restitution}
            for e in entries
        },
    )
    atomic.write_json(d / SOURCES_FILE, {str(e.obj_id): e.source for e in sorted(entries, key=lambda e: e.obj_id)})


def continuous_symmetries(info: dict) -> tuple:
    """``symmetries_continuous`` of a ``models_info.json`` entry: ((3,) unit axis, (3,) offset m) pairs."""
    out = []
    for s in info.get("symmetries_continuous", []):
        axis = np.asarray(s["axis"], np.float64)
        out.append((axis / np.linalg.norm(axis), np.asarray(s.get("offset", [0, 0, 0]), np.float64) / MM_PER_M))
    return tuple(out)


def load_model(models_dir: str | os.PathLike, obj_id: int, info: dict, physics: dict) -> ObjectModel:
    """An :class:`ObjectModel` (m) from a models folder, with FORMATS.md's defaults (as
    :func:`plausible.datasets.dataset.load_object_model` reads a dataset's, boxes and cylinders
    recognised the same way).

    Parameters
    ----------
    models_dir : path
        The folder holding ``obj_XXXXXX.ply`` and ``models_info.json``.
    obj_id : int
    info, physics : dict
        ``models_info.json`` and ``models_physics.json`` as :func:`plausible.datasets.bop_io.load_models_info`
        reads them.
    """
    d = Path(models_dir)
    return model_from_files(d / f"obj_{obj_id:06d}.ply", d / INFO_FILE, obj_id, info, physics)


def load_models(models_dir: str | os.PathLike) -> dict[int, ObjectModel]:
    """Every model of a models folder, by obj_id."""
    d = Path(models_dir)
    info = bop_io.load_models_info(d / INFO_FILE)
    physics = bop_io.load_models_physics(d / PHYSICS_FILE)
    return {i: load_model(d, i, info, physics) for i in sorted(info)}


class DatasetWithModels(Dataset):
    """A dataset whose models come from another folder (the catalogue's): images, cameras and
    targets from ``root``, meshes, physics and symmetries from ``models_dir``."""

    def __init__(self, root: str | os.PathLike, split: str, models_dir: str | os.PathLike):
        super().__init__(root, split)
        self.models_dir = Path(models_dir)
        if not (self.models_dir / INFO_FILE).is_file():
            raise DatasetError(f"{self.models_dir / INFO_FILE}: file not found (is {self.models_dir} a models folder?)")

    @cached_property
    def models_info(self) -> dict[int, dict]:
        """``models_dir/models_info.json`` (mm)."""
        return bop_io.load_models_info(self.models_dir / INFO_FILE)

    @cached_property
    def models_physics(self) -> dict[int, dict]:
        """``models_dir/models_physics.json``, empty when absent."""
        return bop_io.load_models_physics(self.models_dir / PHYSICS_FILE)

    def load_model(self, obj_id: int) -> ObjectModel:
        """The model of ``obj_id`` from ``models_dir``."""
        return load_model(self.models_dir, obj_id, self.models_info, self.models_physics)


def with_models(dataset: Dataset, models_dir: str | os.PathLike | None) -> Dataset:
    """``dataset`` itself, or the same images with the models of ``models_dir``."""
    if models_dir is None:
        return dataset
    return DatasetWithModels(dataset.root, dataset.split, models_dir)
