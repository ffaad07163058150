"""Collision shapes of object models: boxes, convex hulls, and V-HACD convex parts of other meshes.

A :class:`BodySpec` is what :class:`plausible.workers.physics.world.PhysicsWorld` builds a body
from. :class:`CollisionShapes` makes them from models, decomposing a concave mesh (a mug) once
per mesh and settings for its owner (each world holds one), into ``cache_dir`` when given (kept
across runs) or into a temporary folder of its own, removed at :meth:`CollisionShapes.close`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.pipeline.geometry.raycast import CORNER_SIGNS
from plausible.workers.physics.bullet import pb, quiet


@dataclass(frozen=True)
class BodySpec:
    """Collision geometry and dynamics of one object instance (metres, kilograms)."""

    half_extents: np.ndarray | None  # (3,) for a box, else None
    hull_vertices: np.ndarray | None  # (k, 3) convex hull in the model frame, for non-boxes
    com: np.ndarray  # (3,) centre of mass in the model frame
    mass_kg: float
    friction: float
    restitution: float
    collision_obj: str | None = None  # an OBJ of convex parts (V-HACD), m: the shape instead of the hull


@dataclass(frozen=True)
class VhacdConfig:
    """Settings of pybullet's V-HACD convex decomposition (V-HACD's own defaults)."""

    resolution: int = 100_000  # voxels of the decomposition (V-HACD's default): keeps a mug's 3-4 mm wall
    concavity: float = 0.0025  # largest concavity left in a part (share of the object's size)
    max_vertices_per_hull: int = 64  # vertices per convex part
    min_volume_per_hull: float = 0.0001  # adaptive sampling of the parts' hulls


@dataclass(frozen=True)
class ConvexDecomposition:
    """An object's collision shape as convex parts (model frame, m)."""

    path: Path  # OBJ file of the parts (one ``o`` group each), m, as pybullet loads it
    parts: tuple  # of (k_i, 3) float64 vertices of each part


CONVEX_VOLUME_SLACK = 0.02  # a closed mesh whose hull is at most this much larger is taken as convex


def mesh_digest(vertices_m: np.ndarray, faces: np.ndarray, config: VhacdConfig = VhacdConfig()) -> str:
    """16 hex digits naming a mesh and the decomposition settings (cache key)."""
    h = hashlib.sha1(np.ascontiguousarray(vertices_m, np.float64).round(7).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(repr(config).encode())
    return h.hexdigest()[:16]


def read_convex_parts(path: str | os.PathLike) -> tuple:
    """The parts of a V-HACD OBJ: a tuple of (k_i, 3) float64 vertex arrays (file units)."""
    parts: list[list] = []
    for line in Path(path).read_text().splitlines():
        if line.startswith("o ") or (line.startswith("v ") and not parts):
            parts.append([])
        if line.startswith("v "):
            parts[-1].append([float(x) for x in line.split()[1:4]])
    return tuple(np.asarray(p, np.float64) for p in parts if len(p) >= 4)


class CollisionShapes:
    """Body specs of models, with the convex decompositions they need made once for this owner.

    Parameters
    ----------
    cache_dir : path, optional
        Where decompositions are kept across runs as ``<name>_<digest>.obj`` (a job's
        ``OUT/cache/collision``, never the dataset); read when present, else written
        atomically. Without it, a temporary folder of this object holds them until :meth:`close`
        (keep the object while the specs it made are built into worlds).
    config : VhacdConfig
    """

    def __init__(self, cache_dir: str | os.PathLike | None = None, config: VhacdConfig = VhacdConfig()):
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.config = config
        self._temp: Path | None = None
        self._remove: weakref.finalize | None = None
        self._made: dict[str, ConvexDecomposition] = {}  # digest -> decomposition

    def body_spec(self, model) -> BodySpec:
        """A :class:`BodySpec` from a ``plausible.pipeline.types.ObjectModel``.

        Boxes become exact box shapes, convex meshes (hull volume within ``CONVEX_VOLUME_SLACK``
        of the mesh's) their hull; any other mesh its V-HACD convex parts (:meth:`decomposition`),
        so a mug's cavity stays hollow. ``hull_vertices`` is the parts' vertices (their hull is the
        object's)."""
        if model.is_box:
            return BodySpec(
                model.half_extents.copy(), None, np.zeros(3), model.mass_kg, model.friction, model.restitution
            )
        import trimesh

        mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
        hull = mesh.convex_hull
        com = np.asarray(mesh.center_mass if mesh.is_watertight else hull.center_mass, dtype=np.float64)
        dynamics = (model.mass_kg, model.friction, model.restitution)
        if mesh.is_watertight and hull.volume <= (1.0 + CONVEX_VOLUME_SLACK) * abs(mesh.volume):  # a can, a ball
            return BodySpec(None, np.asarray(hull.vertices, np.float64), com, *dynamics)
        dec = self.decomposition(model.vertices, model.faces, f"obj_{model.obj_id:06d}")
        points = np.concatenate(dec.parts)
        return BodySpec(None, points, com, *dynamics, str(dec.path))

    def decomposition(self, vertices_m: np.ndarray, faces: np.ndarray, name: str = "mesh") -> ConvexDecomposition:
        """V-HACD convex parts of a (possibly concave) mesh (``vertices_m`` (k, 3) model frame, m;
        ``faces`` (f, 3) int), made once per mesh and settings; ``name`` prefixes the file name
        (``obj_000003``)."""
        digest = mesh_digest(vertices_m, faces, self.config)
        known = self._made.get(digest)
        if known is not None and known.path.is_file():
            return known
        path = self._folder() / f"{name}_{digest}.obj"
        if not path.is_file():
            _run_vhacd(vertices_m, faces, path, self.config)
        parts = read_convex_parts(path)
        if not parts:
            raise ValueError(f"{path}: V-HACD gave no convex part")
        self._made[digest] = ConvexDecomposition(path, parts)
        return self._made[digest]

    def _folder(self) -> Path:
        if self.cache_dir is not None:
            return self.cache_dir
        if self._temp is None:
            self._temp = Path(tempfile.mkdtemp(prefix="plausible-collision-"))
            self._remove = weakref.finalize(self, shutil.rmtree, self._temp, True)  # at close, collection or exit
        return self._temp

    def close(self) -> None:
        """Remove the temporary folder (specs made from it can no longer be built)."""
        if self._temp is not None:
            self._remove()
            self._temp = None
        self._made.clear()


def _run_vhacd(vertices_m: np.ndarray, faces: np.ndarray, path: Path, config: VhacdConfig) -> None:
    """Decompose into ``path`` (atomically: a reader never sees a half-written file). V-HACD needs
    no physics client."""
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".vhacd-") as tmp:
        src, dst = Path(tmp) / "in.obj", Path(tmp) / "out.obj"
        trimesh.Trimesh(vertices_m, faces, process=False).export(src)
        with quiet((1, 2)):
            pb.vhacd(
                str(src),
                str(dst),
                str(Path(tmp) / "log.txt"),
                resolution=config.resolution,
                concavity=config.concavity,
                maxNumVerticesPerCH=config.max_vertices_per_hull,
                minVolumePerCH=config.min_volume_per_hull,
            )
        if not dst.is_file():
            raise ValueError(f"V-HACD wrote no decomposition for {path.name}")
        os.replace(dst, path)


def spec_key(s: BodySpec) -> tuple:
    """A hashable key of everything a body is built from."""
    arrays = (s.half_extents, s.hull_vertices, s.com)
    return tuple(None if a is None else np.asarray(a, np.float64).tobytes() for a in arrays) + (
        float(s.mass_kg),
        float(s.friction),
        float(s.restitution),
        s.collision_obj,
    )


def extreme_points(spec: BodySpec) -> np.ndarray:
    """(k, 3) float64 model-frame points whose hull is the body's collision shape: a box's 8
    corners, or the hull's vertices."""
    if spec.half_extents is not None:
        return CORNER_SIGNS * np.asarray(spec.half_extents, np.float64)
    return np.asarray(spec.hull_vertices, np.float64)


def create_shape(spec: BodySpec, client: int) -> int:
    """The pybullet collision shape of ``spec`` in ``client``: a box, the parts of its OBJ (a
    compound shape, one convex hull per part) or its hull."""
    if spec.half_extents is not None:
        return pb.createCollisionShape(pb.GEOM_BOX, halfExtents=spec.half_extents.tolist(), physicsClientId=client)
    if spec.collision_obj is not None:
        return pb.createCollisionShape(pb.GEOM_MESH, fileName=spec.collision_obj, physicsClientId=client)
    return pb.createCollisionShape(pb.GEOM_MESH, vertices=spec.hull_vertices.tolist(), physicsClientId=client)
