"""A BOP-format dataset directory: which images to process, their camera, depth, targets and models."""

from __future__ import annotations

import dataclasses
import os
from functools import cached_property
from pathlib import Path

import numpy as np

from plausible.datasets import bop_io
from plausible.datasets.bop_io import DatasetError
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import invert_transform
from plausible.pipeline.types import ImageKey, ImageRecord, ObjectModel

DEFAULT_FRICTION = 0.5  # FORMATS.md defaults for absent models_physics.json entries
DEFAULT_RESTITUTION = 0.0
DEFAULT_DENSITY_KG_M3 = 500.0
MIN_VALID_DEPTH_FRACTION = 0.05  # below this share of readings an image is rejected


def _mesh_is_box(mesh) -> bool:
    extents = mesh.bounds[1] - mesh.bounds[0]
    box_volume = float(np.prod(extents))
    try:
        hull_volume = float(mesh.convex_hull.volume)
    except Exception:
        return False
    return box_volume > 0 and abs(hull_volume - box_volume) < 1e-3 * box_volume


def _mesh_cylinder_axis(mesh) -> int:
    """The model axis of a mesh that is a solid cylinder centred on its origin (its convex hull
    within 3 % of the cylinder's volume and its bounding box centred), else -1."""
    lo, hi = mesh.bounds
    extents = hi - lo
    if np.any(extents <= 0) or np.linalg.norm((lo + hi) / 2) > 1e-3 * np.linalg.norm(extents):
        return -1
    try:
        hull_volume = float(mesh.convex_hull.volume)
    except Exception:
        return -1
    for axis in range(3):
        p, q = [k for k in range(3) if k != axis]
        if abs(extents[p] - extents[q]) > 0.01 * extents[p]:
            continue
        r = (extents[p] + extents[q]) / 4
        if abs(hull_volume - np.pi * r * r * extents[axis]) < 0.03 * hull_volume and not _mesh_is_box(mesh):
            return axis
    return -1


class Dataset:
    """A dataset directory as FORMATS.md lays it out. Nothing is ever written into it."""

    def __init__(self, root: str | os.PathLike, split: str = "test"):
        self.root = Path(root)
        self.split = split
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: dataset directory not found")
        if not (self.root / split).is_dir():
            raise DatasetError(f"{self.root / split}: split '{split}' not found")

    @property
    def name(self) -> str:
        """The dataset folder's name (used in BOP result file names)."""
        return self.root.resolve().name

    def scene_dir(self, scene_id: int) -> Path:
        """``<split>/<scene_id:06d>``."""
        return self.root / self.split / f"{scene_id:06d}"

    # ------------------------------------------------------------------ image list
    @cached_property
    def _targets_by_image(self) -> dict[ImageKey, list]:
        path = self.root / "test_targets_bop19.json"
        out: dict[ImageKey, list] = {}
        if path.exists():
            for t in bop_io.load_targets(path):
                key = ImageKey(t["scene_id"], t["im_id"])
                if self.scene_dir(key.scene_id).is_dir():
                    out.setdefault(key, []).append((t["obj_id"], t["inst_count"]))
        return out

    def image_keys(self) -> list[ImageKey]:
        """Every image to process, sorted: the targets' images, else every image with depth."""
        if self._targets_by_image:
            return sorted(self._targets_by_image, key=lambda k: (k.scene_id, k.im_id))
        keys = []
        for sdir in sorted((self.root / self.split).iterdir()):
            if sdir.is_dir() and sdir.name.isdigit():
                for png in sorted((sdir / "depth").glob("*.png")):
                    if png.stem.isdigit():
                        keys.append(ImageKey(int(sdir.name), int(png.stem)))
        return keys

    def _scene_gt(self, scene_id: int) -> dict:
        path = self.scene_dir(scene_id) / "scene_gt.json"
        return bop_io.load_scene_gt(path) if path.exists() else {}

    def targets(self, key: ImageKey) -> list[tuple[int, int]]:
        """``[(obj_id, inst_count)]`` of an image: from the targets file, else from its ground truth."""
        if self._targets_by_image:
            path = self.root / "test_targets_bop19.json"
            for obj_id, n in self._targets_by_image.get(key, []):
                bop_io.check_inst_count(
                    path, {"scene_id": key.scene_id, "im_id": key.im_id, "obj_id": obj_id, "inst_count": n}
                )
            return list(self._targets_by_image.get(key, []))
        counts: dict[int, int] = {}
        for g in self._scene_gt(key.scene_id).get(key.im_id, []):
            counts[g.obj_id] = counts.get(g.obj_id, 0) + 1
        if not counts:
            raise DatasetError(
                f"{self.scene_dir(key.scene_id)}: image {key.im_id} has no targets "
                "(no test_targets_bop19.json entry and no scene_gt.json instances)"
            )
        return sorted(counts.items())

    # ------------------------------------------------------------------ one image
    def load_image(self, key: ImageKey, require_targets: bool = True) -> ImageRecord:
        """Load an image's depth, camera, world frame, targets and ground truth.

        The world frame is the dataset's (``cam_R_w2c``, ``cam_t_w2c``); without them
        ``T_world_cam`` is None, and the driver estimates it from the depth
        (:func:`plausible.pipeline.support_plane.resolve_world_frame`).
        With ``require_targets=False`` an image without targets has an empty target list
        instead of being an error (stroke annotations say which objects to take).
        """
        sdir = self.scene_dir(key.scene_id)
        cam_path = sdir / "scene_camera.json"
        cams = bop_io.load_scene_camera_entries(cam_path)  # a bad entry fails its image only
        if key.im_id not in cams:
            raise DatasetError(f"{cam_path}: no camera for image {key.im_id}")
        cam = cams[key.im_id]
        if isinstance(cam, DatasetError):
            raise cam
        depth_path = sdir / "depth" / f"{key.im_id:06d}.png"
        depth_m = bop_io.load_depth(depth_path, cam.depth_scale)
        h, w = depth_m.shape
        bop_io.check_image_size(depth_path, cam_path, key.im_id, cam.K, w, h)
        if np.count_nonzero(depth_m) < MIN_VALID_DEPTH_FRACTION * depth_m.size:
            raise DatasetError(f"{depth_path}: fewer than {MIN_VALID_DEPTH_FRACTION:.0%} of pixels have depth")
        intr = camera.Intrinsics.from_K(cam.K, w, h)
        try:
            targets = self.targets(key)
        except DatasetError:
            if require_targets:
                raise
            targets = []
        gt = self._scene_gt(key.scene_id).get(key.im_id, [])
        T_world_cam = None if cam.T_cam_world is None else invert_transform(cam.T_cam_world)
        return ImageRecord(key, depth_m, intr, T_world_cam, False, targets, gt)

    # ------------------------------------------------------------------ models
    @cached_property
    def models_info(self) -> dict[int, dict]:
        """``models/models_info.json`` (mm)."""
        return bop_io.load_models_info(self.root / "models" / "models_info.json")

    @cached_property
    def models_physics(self) -> dict[int, dict]:
        """``models/models_physics.json``, empty when absent."""
        return bop_io.load_models_physics(self.root / "models" / "models_physics.json")

    def load_model(self, obj_id: int) -> ObjectModel:
        """An object's mesh (m), physics and symmetries."""
        return load_object_model(self.root, obj_id, self.models_info, self.models_physics)

    def load_shape_model(self, obj_id: int) -> ObjectModel:
        """The model in its shape's own frame when it is a box or a cylinder whose axes are not
        the model frame's (:func:`in_shape_frame`): what the estimator works with."""
        return in_shape_frame(self.load_model(obj_id))


def in_shape_frame(model: ObjectModel) -> ObjectModel:
    """``model`` with its vertices in the frame of its oriented bounding box when that makes it a
    box or a cylinder it is not in its own frame (a box model whose frame is turned against its
    sides, or off its centre); ``T_model_shape`` says where that frame is. Other models, and boxes
    and cylinders already aligned, are returned unchanged."""
    import trimesh

    if model.is_box or model.cylinder_axis >= 0:
        return model
    mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
    try:
        obb = mesh.bounding_box_oriented.primitive
    except Exception:
        return model
    T_model_shape = np.asarray(obb.transform, dtype=np.float64)
    T_shape_model = invert_transform(T_model_shape)
    vertices = model.vertices @ T_shape_model[:3, :3].T + T_shape_model[:3, 3]
    shape_mesh = trimesh.Trimesh(vertices, model.faces, process=False)
    is_box, axis = _mesh_is_box(shape_mesh), _mesh_cylinder_axis(shape_mesh)
    if not is_box and axis < 0:
        return model
    syms = tuple(T_shape_model @ S @ T_model_shape for S in model.symmetries)
    return dataclasses.replace(
        model,
        vertices=vertices,
        size=np.asarray(shape_mesh.bounds[1] - shape_mesh.bounds[0], dtype=np.float64),
        is_box=is_box,
        cylinder_axis=axis,
        symmetries=syms,
        T_model_shape=T_model_shape,
    )


def load_object_model(root: Path, obj_id: int, models_info: dict, models_physics: dict) -> ObjectModel:
    """Build an :class:`ObjectModel` from a dataset's model files, applying FORMATS.md defaults."""
    info_path = Path(root) / "models" / "models_info.json"
    return model_from_files(bop_io.model_path(root, obj_id), info_path, obj_id, models_info, models_physics)


def model_from_files(
    mesh_path: Path, info_path: Path, obj_id: int, models_info: dict, models_physics: dict
) -> ObjectModel:
    """An :class:`ObjectModel` (m) from a model's mesh file (mm) and its ``models_info.json`` and
    ``models_physics.json`` entries, with FORMATS.md's defaults; boxes and cylinders recognised."""
    if obj_id not in models_info:
        raise DatasetError(f"{info_path}: unknown obj_id {obj_id}")
    mesh = bop_io.load_mesh(mesh_path)
    info = models_info[obj_id]
    phys = models_physics.get(obj_id, {})
    size = mesh.bounds[1] - mesh.bounds[0]
    if "mass_kg" in phys:
        mass = float(phys["mass_kg"])
    else:
        volume = mesh.volume if mesh.is_watertight else mesh.convex_hull.volume
        mass = float(abs(volume)) * DEFAULT_DENSITY_KG_M3
    syms = []
    for s in info.get("symmetries_discrete", []):
        T = np.asarray(s, dtype=np.float64).reshape(4, 4).copy()
        T[:3, 3] /= bop_io.MM_PER_M
        syms.append(T)
    diameter = float(info["diameter"]) / bop_io.MM_PER_M if "diameter" in info else float(np.linalg.norm(size))
    return ObjectModel(
        obj_id=obj_id,
        vertices=np.asarray(mesh.vertices, dtype=np.float64),
        faces=np.asarray(mesh.faces, dtype=np.int64),
        size=np.asarray(size, dtype=np.float64),
        diameter=diameter,
        is_box=_mesh_is_box(mesh),
        cylinder_axis=_mesh_cylinder_axis(mesh),
        mass_kg=mass,
        friction=float(phys.get("friction", DEFAULT_FRICTION)),
        restitution=float(phys.get("restitution", DEFAULT_RESTITUTION)),
        symmetries=tuple(syms),
        name=str(phys.get("name", f"obj_{obj_id:06d}")),
    )


def load_dataset_rgb(dataset_root, split: str, key, shape: tuple[int, int]) -> np.ndarray | None:
    """``DATASET/<split>/<scene:06d>/rgb/<im:06d>.png`` (or ``.jpg``), None when the dataset has
    none, it cannot be read, or it is not ``shape`` (h, w) like the depth."""
    rgb_dir = Path(dataset_root) / split / f"{key.scene_id:06d}" / "rgb"
    for ext in (".png", ".jpg", ".jpeg"):
        path = rgb_dir / f"{key.im_id:06d}{ext}"
        if path.is_file():
            try:
                rgb = bop_io.load_rgb(path)
            except bop_io.DatasetError:
                return None
            return rgb if rgb.shape[:2] == tuple(shape) else None
    return None
