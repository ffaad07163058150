"""What every generator writes per image of a BOP scene, in one place.

Per image: the depth (``depth/``, uint16 at ``DEPTH_SCALE``), the colour image (``rgb/``), each
object's silhouette and visible mask (``mask/``, ``mask_visib/``); per scene, once its images are
written: ``scene_camera.json`` (the intrinsics and the extrinsics a generator chooses to write),
``scene_gt.json`` (model-to-camera poses from the true camera) and ``scene_gt_info.json``
(:func:`image_gt_info`, counted on the stored depth's readings, as the BOP toolkit's
``scripts/calc_gt_info.py``). The per-object masks every generator renders come from
:func:`object_masks`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import bop_io
from plausible.datasets.bop_io import CameraRecord, GtInstance
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import invert_transform

DEPTH_SCALE = 0.1  # stored value = depth_mm / 0.1


def object_masks(renderer, meshes, intr, T_world_cam, T_world_obj, full_depth) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per object: its silhouette (the object rendered alone) and its visible mask (where the
    alone depth is the full scene's ``full_depth``, to 1 mm), each (h, w) bool.

    Parameters
    ----------
    renderer : plausible.workers.rendering.Renderer
    meshes : list of trimesh.Trimesh (m), each in its own frame
    intr : Intrinsics
    T_world_cam : (4, 4) float64
    T_world_obj : (k, 4, 4) float64
        Each mesh's pose.
    full_depth : (h, w) float, m
        The clean depth of the whole scene.
    """
    out = []
    for mesh, T in zip(meshes, T_world_obj):
        alone = renderer.render_depth(renderer.make_scene([mesh], intr, T_world_cam, with_table=False), T[None])
        sil = alone > 0
        out.append((sil, sil & (np.abs(full_depth - alone) < 1e-3)))
    return out


def _cut_by_border(mask: np.ndarray) -> bool:
    """Whether a silhouette may go on beyond the image border: it reaches the border, or it is
    not in the image at all."""
    return bool(not mask.any() or mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def whole_silhouette(renderer, mesh, intr, T_world_cam, T_world_obj) -> tuple[np.ndarray, tuple[int, int]]:
    """The whole silhouette of an object that the image border cuts, on a canvas three times the
    image's size with the image in its middle (as the BOP toolkit's ``scripts/calc_gt_info.py``),
    and the canvas position of the image's top-left pixel."""
    big = camera.Intrinsics(
        intr.fx, intr.fy, intr.cx + intr.width, intr.cy + intr.height, 3 * intr.width, 3 * intr.height
    )
    alone = renderer.render_depth(renderer.make_scene([mesh], big, T_world_cam, with_table=False), T_world_obj[None])
    return alone > 0, (int(intr.width), int(intr.height))


def image_gt_info(renderer, meshes, intr, T_world_cam, T_world_obj, masks, depth_valid) -> list[dict]:
    """``scene_gt_info.json`` entries of one image (see :func:`plausible.datasets.bop_io.gt_info_entry`):
    ``masks`` holds each object's (silhouette, visible mask) in the image; an object the image
    border may cut is rendered again on a larger canvas (:func:`whole_silhouette`)."""
    out = []
    for mesh, T, (sil, vis) in zip(meshes, T_world_obj, masks):
        full, offset = None, (0, 0)
        if _cut_by_border(sil):
            full, offset = whole_silhouette(renderer, mesh, intr, T_world_cam, T)
        out.append(bop_io.gt_info_entry(sil, vis, depth_valid, full, offset))
    return out


@dataclass(frozen=True)
class SceneImage:
    """One rendered image of a scene and its ground truth: what :meth:`BopScene.write_image` writes.

    Attributes
    ----------
    rgb : (h, w, 3) uint8
    depth_m : (h, w) float, m
        The depth as the sensor gives it (noisy), 0 = no reading.
    T_world_cam : (4, 4) float64
        The true camera pose (the ground truth's camera).
    T_world_cam_written : (4, 4) float64 or None
        The camera pose ``scene_camera.json`` gives (a calibration's error on it, or the truth);
        None: no extrinsics are written.
    obj_ids : list of int
        Each listed instance's model, in ``scene_gt.json`` order.
    meshes : list of trimesh.Trimesh (m)
        Each instance's mesh in its own frame (the gt info renders cut objects whole).
    T_world_obj : (k, 4, 4) float64
        Each mesh's pose.
    masks : list of ((h, w) bool, (h, w) bool)
        Each instance's silhouette and visible mask (:func:`object_masks`).
    T_obj_model : list of (4, 4) float64, optional
        Each instance's model frame in its mesh's frame, when they differ (models written turned
        against the meshes); None: the mesh's frame is the model's.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    T_world_cam: np.ndarray
    T_world_cam_written: np.ndarray | None
    obj_ids: list
    meshes: list
    T_world_obj: np.ndarray
    masks: list
    T_obj_model: list | None = None

    def ground_truth(self) -> list[GtInstance]:
        """The image's ``scene_gt.json`` entries: each model's pose in the true camera's frame."""
        T_cam_world = invert_transform(self.T_world_cam)
        if self.T_obj_model is None:
            T_cam_model = [T_cam_world @ T for T in self.T_world_obj]
        else:
            T_cam_model = [T_cam_world @ T @ T_om for T, T_om in zip(self.T_world_obj, self.T_obj_model)]
        return [GtInstance(i, T[:3, :3], T[:3, 3]) for i, T in zip(self.obj_ids, T_cam_model)]


def camera_record(K: np.ndarray, T_world_cam_written: np.ndarray | None, depth_scale: float = DEPTH_SCALE):
    """The ``scene_camera.json`` entry of an image: ``K`` (3, 3) and, unless None, the world-to-camera
    extrinsics of ``T_world_cam_written`` (4, 4)."""
    if T_world_cam_written is None:
        return CameraRecord(K, depth_scale)
    T_cw = invert_transform(T_world_cam_written)
    return CameraRecord(K, depth_scale, T_cw[:3, :3], T_cw[:3, 3])


class BopScene:
    """The files of one scene folder, written image by image (:meth:`write_image`), then the
    scene's json files (:meth:`write_json`).

    Parameters
    ----------
    scene_dir : Path
        ``<dataset>/<split>/<scene_id:06d>``.
    K : (3, 3) float64
        The images' intrinsics (``scene_camera.json``).
    renderer : plausible.workers.rendering.Renderer
        For the whole silhouettes of objects the image border cuts (:func:`image_gt_info`).
    intr : Intrinsics
        The images' intrinsics, as the renderer takes them.
    """

    def __init__(self, scene_dir: Path, K: np.ndarray, renderer, intr: camera.Intrinsics):
        self.dir = Path(scene_dir)
        self.K, self.renderer, self.intr = K, renderer, intr
        self.cameras: dict[int, CameraRecord] = {}
        self.gt: dict[int, list[GtInstance]] = {}
        self.gt_info: dict[int, list[dict]] = {}

    def write_image(self, im_id: int, image: SceneImage) -> None:
        """Write image ``im_id``'s depth, colour and masks; keep its camera, ground truth and gt
        info (counted on the stored depth's readings) for :meth:`write_json`."""
        depth_path = self.dir / "depth" / f"{im_id:06d}.png"
        bop_io.save_depth(depth_path, image.depth_m, DEPTH_SCALE)
        depth_valid = bop_io.load_depth(depth_path, DEPTH_SCALE) > 0  # the stored image's readings
        bop_io.save_rgb(self.dir / "rgb" / f"{im_id:06d}.png", image.rgb)
        for k, (sil, vis) in enumerate(image.masks):
            bop_io.save_mask(bop_io.mask_path(self.dir, im_id, k), sil)
            bop_io.save_mask(bop_io.mask_path(self.dir, im_id, k, visib=True), vis)
        self.cameras[im_id] = camera_record(self.K, image.T_world_cam_written)
        self.gt[im_id] = image.ground_truth()
        self.gt_info[im_id] = image_gt_info(
            self.renderer, image.meshes, self.intr, image.T_world_cam, image.T_world_obj, image.masks, depth_valid
        )

    def write_json(self) -> None:
        """Write ``scene_camera.json``, ``scene_gt.json`` and ``scene_gt_info.json`` of the images written."""
        bop_io.save_scene_camera(self.dir / "scene_camera.json", self.cameras)
        bop_io.save_scene_gt(self.dir / "scene_gt.json", self.gt)
        bop_io.save_scene_gt_info(self.dir / "scene_gt_info.json", self.gt_info)
