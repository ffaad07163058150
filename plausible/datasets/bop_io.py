"""Readers and writers of the BOP files of FORMATS.md: JSON, depth/RGB/mask PNG, PLY models.

Every ``load_*`` has its ``save_*``. Readers return metres and numpy arrays; writers take
metres and write millimetres. Bad files raise :class:`DatasetError` naming the file.

Where FORMATS.md is silent the files follow the BOP toolkit's ``docs/bop_datasets_format.md``
(github.com/thodan/bop_toolkit): the dataset-level ``camera.json``, ``models_eval/``, the
instance masks ``mask/`` and ``mask_visib/`` and the ``scene_gt_info.json`` fields of
``scripts/calc_gt_info.py`` (:func:`gt_info_entry`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import atomic

MM_PER_M = 1000.0


class DatasetError(ValueError):
    """A dataset file is missing or malformed; the message names the file and the problem."""


def _read_json(path: Path):
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from e


def _floats(path: Path, where: str, value, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as e:
        raise DatasetError(f"{path}: {where} is not a list of numbers") from e
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise DatasetError(f"{path}: {where} must be {n} finite numbers, got {arr.size}")
    return arr


# --------------------------------------------------------------------------- cameras
@dataclass(frozen=True)
class CameraRecord:
    """One image's entry of ``scene_camera.json``, in metres.

    ``R_w2c`` (3, 3) and ``t_w2c_m`` (3,) are None when the file omits them.
    """

    K: np.ndarray
    depth_scale: float
    R_w2c: np.ndarray | None = None
    t_w2c_m: np.ndarray | None = None

    @property
    def T_cam_world(self) -> np.ndarray | None:
        """(4, 4) world-to-camera transform, or None."""
        if self.R_w2c is None:
            return None
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R_w2c, self.t_w2c_m
        return T


def load_scene_camera(path: str | os.PathLike) -> dict[int, CameraRecord]:
    """Read ``scene_camera.json``: ``{im_id: CameraRecord}``; a bad entry fails the whole file
    (see :func:`load_scene_camera_entries` to fail only its image)."""
    out = {}
    for im_id, rec in load_scene_camera_entries(path).items():
        if isinstance(rec, DatasetError):
            raise rec
        out[im_id] = rec
    return out


def load_scene_camera_entries(path: str | os.PathLike) -> dict[int, CameraRecord | DatasetError]:
    """Read ``scene_camera.json`` entry by entry: ``{im_id: CameraRecord}``, a bad entry's value
    the :class:`DatasetError` saying what is wrong with it (so that it fails its image only)."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object keyed by image id")
    out: dict[int, CameraRecord | DatasetError] = {}
    for key, rec in raw.items():
        try:
            im_id = int(key)
        except ValueError as e:
            raise DatasetError(f"{path}: image id {key!r} is not an integer") from e
        try:
            out[im_id] = _camera_record(path, key, rec)
        except DatasetError as e:
            out[im_id] = e
    return out


def _camera_record(path: Path, key: str, rec) -> CameraRecord:
    """One ``scene_camera.json`` entry, checked: K finite with positive focal lengths."""
    if not isinstance(rec, dict) or "cam_K" not in rec:
        raise DatasetError(f"{path}: image {key} has no cam_K")
    K = _floats(path, f"image {key} cam_K", rec["cam_K"], 9).reshape(3, 3)
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise DatasetError(
            f"{path}: image {key} cam_K has fx = {K[0, 0]:g}, fy = {K[1, 1]:g}: focal lengths must be positive"
        )
    if not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise DatasetError(f"{path}: image {key} cam_K's last row must be 0 0 1, got {K[2].tolist()}")
    try:
        scale = float(rec.get("depth_scale", 1.0))
    except (TypeError, ValueError) as e:
        raise DatasetError(f"{path}: image {key} depth_scale is not a number") from e
    if not (np.isfinite(scale) and scale > 0):
        raise DatasetError(f"{path}: image {key} depth_scale must be positive")
    R = t = None
    if "cam_R_w2c" in rec and "cam_t_w2c" in rec:
        R = _floats(path, f"image {key} cam_R_w2c", rec["cam_R_w2c"], 9).reshape(3, 3)
        t = _floats(path, f"image {key} cam_t_w2c", rec["cam_t_w2c"], 3) / MM_PER_M
    return CameraRecord(K, scale, R, t)


def check_image_size(depth_path: Path, camera_path: Path, im_id: int, K: np.ndarray, width: int, height: int) -> None:
    """Refuse a depth image whose size cannot be the one ``cam_K`` was calibrated for: its
    principal point far from the image centre (outside the middle half), as when the depth is
    of another resolution (320x240 depth, 640x480 ``cam_K``)."""
    cx, cy = float(K[0, 2]), float(K[1, 2])
    if not (0.25 * width <= cx <= 0.75 * width and 0.25 * height <= cy <= 0.75 * height):
        raise DatasetError(
            f"{depth_path}: depth is {width}x{height} px but {camera_path} image {im_id} has cam_K's principal "
            f"point at ({cx:g}, {cy:g}), far from its centre: cam_K is for another image size"
        )


def save_scene_camera(path: str | os.PathLike, cameras: dict[int, CameraRecord]) -> None:
    """Write ``scene_camera.json`` (translations in mm)."""
    raw = {}
    for im_id, cam in sorted(cameras.items()):
        rec = {"cam_K": np.asarray(cam.K, float).reshape(-1).tolist(), "depth_scale": float(cam.depth_scale)}
        if cam.R_w2c is not None:
            rec["cam_R_w2c"] = np.asarray(cam.R_w2c, float).reshape(-1).tolist()
            rec["cam_t_w2c"] = (np.asarray(cam.t_w2c_m, float) * MM_PER_M).tolist()
        raw[str(im_id)] = rec
    atomic.write_json(path, raw)


@dataclass(frozen=True)
class DatasetCamera:
    """The dataset-level ``camera.json`` of BOP: the sensor's intrinsics and image size.

    Per-image intrinsics stay in ``scene_camera.json``; BOP keeps this file for simulating the
    sensor (and its tools read the image size from it).
    """

    K: np.ndarray
    width: int
    height: int
    depth_scale: float


def load_camera_json(path: str | os.PathLike) -> DatasetCamera:
    """Read BOP's ``camera.json``: ``{"cx", "cy", "depth_scale", "fx", "fy", "height", "width"}``."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object")
    try:
        fx, fy, cx, cy = (float(raw[k]) for k in ("fx", "fy", "cx", "cy"))
        width, height = int(raw["width"]), int(raw["height"])
        scale = float(raw.get("depth_scale", 1.0))
    except KeyError as e:
        raise DatasetError(f"{path}: lacks {e}") from e
    except (TypeError, ValueError) as e:
        raise DatasetError(f"{path}: a field is not a number ({e})") from e
    if not (width > 0 and height > 0 and scale > 0):
        raise DatasetError(f"{path}: width, height and depth_scale must be positive")
    return DatasetCamera(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]), width, height, scale)


def save_camera_json(path: str | os.PathLike, cam: DatasetCamera) -> None:
    """Write BOP's ``camera.json`` (pixels; ``depth_scale`` turns stored depth values into mm)."""
    K = np.asarray(cam.K, float).reshape(3, 3)
    atomic.write_json(
        path,
        {
            "cx": float(K[0, 2]),
            "cy": float(K[1, 2]),
            "depth_scale": float(cam.depth_scale),
            "fx": float(K[0, 0]),
            "fy": float(K[1, 1]),
            "height": int(cam.height),
            "width": int(cam.width),
        },
    )


# --------------------------------------------------------------------------- ground truth
@dataclass(frozen=True)
class GtInstance:
    """One object instance of ``scene_gt.json``: model-to-camera pose in metres."""

    obj_id: int
    R_m2c: np.ndarray
    t_m2c_m: np.ndarray

    @property
    def T_cam_obj(self) -> np.ndarray:
        """(4, 4) model-to-camera transform."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R_m2c, self.t_m2c_m
        return T


def load_scene_gt(path: str | os.PathLike) -> dict[int, list[GtInstance]]:
    """Read ``scene_gt.json``: ``{im_id: [GtInstance, ...]}``."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object keyed by image id")
    out = {}
    for key, insts in raw.items():
        if not isinstance(insts, list):
            raise DatasetError(f"{path}: image {key} must hold a list of instances")
        recs = []
        for i, inst in enumerate(insts):
            try:
                obj_id = int(inst["obj_id"])
                R = _floats(path, f"image {key} instance {i} cam_R_m2c", inst["cam_R_m2c"], 9).reshape(3, 3)
                t = _floats(path, f"image {key} instance {i} cam_t_m2c", inst["cam_t_m2c"], 3) / MM_PER_M
            except (KeyError, TypeError) as e:
                raise DatasetError(f"{path}: image {key} instance {i} lacks {e}") from e
            recs.append(GtInstance(obj_id, R, t))
        out[int(key)] = recs
    return out


def save_scene_gt(path: str | os.PathLike, gt: dict[int, list[GtInstance]]) -> None:
    """Write ``scene_gt.json`` (translations in mm)."""
    raw = {
        str(im_id): [
            {
                "obj_id": int(g.obj_id),
                "cam_R_m2c": np.asarray(g.R_m2c, float).reshape(-1).tolist(),
                "cam_t_m2c": (np.asarray(g.t_m2c_m, float) * MM_PER_M).tolist(),
            }
            for g in insts
        ]
        for im_id, insts in sorted(gt.items())
    }
    atomic.write_json(path, raw)


def load_scene_gt_info(path: str | os.PathLike) -> dict[int, list[dict]]:
    """Read BOP's ``scene_gt_info.json`` (``visib_fract``, ``px_count_visib``, ...), as is."""
    path = Path(path)
    raw = _read_json(path)
    return {int(k): list(v) for k, v in raw.items()}


def save_scene_gt_info(path: str | os.PathLike, info: dict[int, list[dict]]) -> None:
    """Write BOP's ``scene_gt_info.json``."""
    atomic.write_json(path, {str(k): v for k, v in sorted(info.items())})


def bbox_xywh(mask: np.ndarray, offset: tuple[int, int] = (0, 0)) -> list[int]:
    """BOP's 2D bounding box ``[x, y, w, h]`` (px) of a (h, w) mask's pixels; ``[-1, -1, -1, -1]``
    for an empty mask.

    As ``bop_toolkit_lib/misc.py::calc_2d_bbox``: ``(x, y)`` is the top-left pixel and
    ``w = x_max - x_min``, ``h = y_max - y_min`` (a one-pixel mask has w = h = 0), not clipped
    to the image. ``offset`` = ``(u0, v0)``, the image position of the mask's top-left pixel
    (a mask on a canvas larger than the image).
    """
    vs, us = np.nonzero(np.asarray(mask))
    if us.size == 0:
        return [-1, -1, -1, -1]
    u0, v0 = int(us.min()), int(vs.min())
    return [u0 - offset[0], v0 - offset[1], int(us.max()) - u0, int(vs.max()) - v0]


def gt_info_entry(
    mask: np.ndarray,
    mask_visib: np.ndarray,
    depth_valid: np.ndarray,
    mask_full: np.ndarray | None = None,
    full_offset: tuple[int, int] = (0, 0),
) -> dict:
    """One instance's ``scene_gt_info.json`` entry, as ``bop_toolkit`` ``scripts/calc_gt_info.py``.

    ``mask``: the object's silhouette in the image, (h, w) bool (what ``mask/`` holds);
    ``mask_visib``: its visible part (``mask_visib/``); ``depth_valid``: the image's pixels with
    a non-zero depth value. ``mask_full``: the whole silhouette including any part beyond the
    image border, on a larger canvas where image pixel ``(u, v)`` is canvas pixel
    ``(u + full_offset[0], v + full_offset[1])``; omit it when the silhouette lies inside the image.

    Fields: ``px_count_all`` (silhouette pixels, truncated part included), ``px_count_valid``
    (silhouette pixels in the image with a depth reading), ``px_count_visib``, ``visib_fract`` =
    px_count_visib / px_count_all (0 when px_count_all is 0), ``bbox_obj`` (box of the whole
    silhouette) and ``bbox_visib`` (box of the visible part). As in calc_gt_info.py both boxes
    are ``[-1, -1, -1, -1]`` when no pixel is visible.
    """
    mask = np.asarray(mask, bool)
    mask_visib = np.asarray(mask_visib, bool)
    full = mask if mask_full is None else np.asarray(mask_full, bool)
    n_all, n_visib = int(full.sum()), int(mask_visib.sum())
    n_valid = int((mask & np.asarray(depth_valid, bool)).sum())
    visible = n_visib > 0
    return {
        "px_count_all": n_all,
        "px_count_valid": n_valid,
        "px_count_visib": n_visib,
        "visib_fract": n_visib / n_all if n_all else 0.0,
        "bbox_obj": bbox_xywh(full, full_offset if mask_full is not None else (0, 0)) if visible else [-1] * 4,
        "bbox_visib": bbox_xywh(mask_visib) if visible else [-1] * 4,
    }


# --------------------------------------------------------------------------- targets
MAX_INST_COUNT = 20  # instances of one object in one image: more is taken as a bad entry


def load_targets(path: str | os.PathLike) -> list[dict]:
    """Read ``test_targets_bop19.json``: a list of ``{scene_id, im_id, obj_id, inst_count}``
    (``inst_count`` unchecked here: :func:`check_inst_count` fails only its image)."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, list):
        raise DatasetError(f"{path}: expected a list of targets")
    out = []
    for i, t in enumerate(raw):
        try:
            out.append({k: int(t[k]) for k in ("scene_id", "im_id", "obj_id", "inst_count")})
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{path}: target {i} lacks or has a bad {e}") from e
    return out


def check_inst_count(path: str | os.PathLike, target: dict) -> None:
    """Refuse an ``inst_count`` that is not a positive integer up to ``MAX_INST_COUNT``."""
    n = target["inst_count"]
    if not 1 <= n <= MAX_INST_COUNT:
        raise DatasetError(
            f"{path}: scene {target['scene_id']} image {target['im_id']} obj_id {target['obj_id']}: "
            f"inst_count {n} must be a positive integer of at most {MAX_INST_COUNT}"
        )


def save_targets(path: str | os.PathLike, targets: list[dict]) -> None:
    """Write ``test_targets_bop19.json``."""
    atomic.write_json(
        path, [{k: int(t[k]) for k in ("scene_id", "im_id", "obj_id", "inst_count")} for t in targets], indent=None
    )


# --------------------------------------------------------------------------- models
def load_models_info(path: str | os.PathLike) -> dict[int, dict]:
    """Read ``models_info.json`` as is (values in mm): ``{obj_id: {...}}``."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object keyed by obj_id")
    return {int(k): v for k, v in raw.items()}


def save_models_info(path: str | os.PathLike, info: dict[int, dict]) -> None:
    """Write ``models_info.json`` (values in mm)."""
    atomic.write_json(path, {str(k): v for k, v in sorted(info.items())})


def load_models_physics(path: str | os.PathLike) -> dict[int, dict]:
    """Read ``models_physics.json``; an absent file is an empty mapping."""
    path = Path(path)
    if not path.exists():
        return {}
    raw = _read_json(path)
    return {int(k): v for k, v in raw.items()}


def save_models_physics(path: str | os.PathLike, physics: dict[int, dict]) -> None:
    """Write ``models_physics.json``."""
    atomic.write_json(path, {str(k): v for k, v in sorted(physics.items())})


def load_mesh(path: str | os.PathLike):
    """Read a PLY triangle mesh in mm; returns a ``trimesh.Trimesh`` in metres."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds
        raise DatasetError(f"{path}: not a readable mesh ({e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise DatasetError(f"{path}: holds no triangles")
    mesh.apply_scale(1.0 / MM_PER_M)
    return mesh


def save_mesh(path: str | os.PathLike, mesh_m) -> None:
    """Write a ``trimesh.Trimesh`` given in metres as a binary PLY in mm."""
    mesh = mesh_m.copy()
    mesh.apply_scale(MM_PER_M)
    with atomic.atomic_path(path) as tmp:
        mesh.export(tmp, file_type="ply")


MODELS_DIR = "models"
MODELS_EVAL_DIR = "models_eval"


def model_path(dataset_dir: str | os.PathLike, obj_id: int, models_dir: str = MODELS_DIR) -> Path:
    """``models/obj_<obj_id:06d>.ply`` (``models_dir="models_eval"``: the evaluation model)."""
    return Path(dataset_dir) / models_dir / f"obj_{obj_id:06d}.ply"


def save_models_eval(dataset_dir: str | os.PathLike) -> list[int]:
    """Write ``models_eval/``, BOP's models for computing pose errors, from ``models/``: the same
    PLY files (mm) and ``models_info.json``, copied byte for byte; returns the obj_ids.

    BOP resamples its models "uniformly" for evaluation; ours are the models themselves (box
    corners suffice for the max-distance errors MSSD/MSPD of a convex box, and the stroke
    generator's meshes are fine already).
    """
    root = Path(dataset_dir)
    info_path = root / MODELS_DIR / "models_info.json"
    ids = sorted(load_models_info(info_path))
    atomic.write_bytes(root / MODELS_EVAL_DIR / "models_info.json", info_path.read_bytes())
    for obj_id in ids:
        src = model_path(root, obj_id)
        if not src.is_file():
            raise DatasetError(f"{src}: file not found")
        atomic.write_bytes(model_path(root, obj_id, MODELS_EVAL_DIR), src.read_bytes())
    return ids


# --------------------------------------------------------------------------- images
def _read_image(path: str | os.PathLike, what: str, mode: str | None = None) -> np.ndarray:
    """An image file's pixels (converted to ``mode`` when given); DatasetError naming the file when
    it is missing or unreadable (``what``: "PNG", "image")."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        with Image.open(path) as im:
            return np.array(im.convert(mode) if mode else im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as e:
        raise DatasetError(f"{path}: not a readable {what} ({e})") from e


def load_depth(path: str | os.PathLike, depth_scale: float) -> np.ndarray:
    """Read a uint16 depth PNG; returns (h, w) float32 metres, 0 = no reading."""
    arr = _read_image(path, "PNG")
    if arr.ndim != 2 or arr.dtype.kind not in "ui":
        raise DatasetError(f"{path}: depth must be a single-channel integer image, got {arr.dtype} {arr.shape}")
    return (arr.astype(np.float64) * depth_scale / MM_PER_M).astype(np.float32)


def save_depth(path: str | os.PathLike, depth_m: np.ndarray, depth_scale: float) -> None:
    """Write (h, w) depth in metres as a uint16 PNG with ``value = depth_mm / depth_scale``."""
    from PIL import Image

    vals = np.round(np.asarray(depth_m, np.float64) * MM_PER_M / depth_scale)
    if vals.max(initial=0) > 65535:
        raise ValueError(f"{path}: depth exceeds the uint16 range at depth_scale {depth_scale}")
    with atomic.atomic_path(path) as tmp:
        Image.fromarray(vals.astype(np.uint16)).save(tmp, format="PNG")


def load_rgb(path: str | os.PathLike) -> np.ndarray:
    """Read an 8-bit RGB PNG/JPEG: (h, w, 3) uint8."""
    return _read_image(path, "image", "RGB")


def save_rgb(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write (h, w, 3) uint8 as PNG."""
    from PIL import Image

    with atomic.atomic_path(path) as tmp:
        Image.fromarray(np.asarray(rgb, np.uint8)).save(tmp, format="PNG")


def mask_path(scene_dir: str | os.PathLike, im_id: int, inst: int, visib: bool = False) -> Path:
    """BOP's instance mask ``mask/<im_id:06d>_<inst:06d>.png`` (``visib``: ``mask_visib/...``), where
    ``inst`` is the instance's index in the image's ``scene_gt.json`` list."""
    return Path(scene_dir) / ("mask_visib" if visib else "mask") / f"{im_id:06d}_{inst:06d}.png"


def load_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a BOP mask PNG: (h, w) bool, True where the value is non-zero."""
    arr = _read_image(path, "PNG")
    if arr.ndim != 2:
        raise DatasetError(f"{path}: a mask must be a single-channel image, got shape {arr.shape}")
    return arr > 0


def save_mask(path: str | os.PathLike, mask: np.ndarray) -> None:
    """Write a (h, w) bool mask as BOP does (``scripts/calc_gt_masks.py``): 8-bit grey PNG, 255 = in."""
    from PIL import Image

    arr = np.asarray(mask)
    if arr.ndim != 2:
        raise ValueError(f"{path}: a mask must be (h, w), got shape {arr.shape}")
    with atomic.atomic_path(path) as tmp:
        Image.fromarray(np.where(arr.astype(bool), 255, 0).astype(np.uint8)).save(tmp, format="PNG")
