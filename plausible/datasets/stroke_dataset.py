"""A stroke-annotated BOP dataset: the :class:`plausible.datasets.dataset.Dataset` plus its ``strokes/`` and the
colour images, camera and support plane that the catalogue job needs per annotated image.

Unlike pose estimation, an annotated image needs no targets (``test_targets_bop19.json`` or
``scene_gt.json``): the strokes say which objects to extract.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import bop_io, strokes_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.dataset import Dataset
from plausible.pipeline.geometry import camera
from plausible.pipeline.types import ImageKey


@dataclass
class StrokeImage:
    """One annotated image, in metres and the camera frame.

    Attributes
    ----------
    key : ImageKey
    rgb : (h, w, 3) uint8
    depth_m : (h, w) float32, 0 = no reading
    intrinsics : Intrinsics
    T_world_cam : (4, 4) float64, or None
        The dataset's world frame; None when it has no ``cam_R_w2c`` (the driver estimates it
        with :func:`plausible.pipeline.support_plane.resolve_world_frame`).
    plane_estimated : bool
        True when the world frame (hence the support plane) came from the depth's dominant plane.
    """

    key: ImageKey
    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: camera.Intrinsics
    T_world_cam: np.ndarray | None
    plane_estimated: bool

    @property
    def support_plane_cam(self) -> tuple[np.ndarray, float]:
        """The table (world z = 0) in the camera frame: ``n . x + d = 0``, ``n`` = world +z."""
        T = self.T_world_cam
        # z_world = R_wc[2] . x_cam + t_wc[2]
        return T[2, :3].copy(), float(T[2, 3])

    def organized_cloud(self) -> np.ndarray:
        """(h, w, 3) float64 camera-frame points, NaN where there is no reading."""
        return camera.organized_cloud(self.depth_m, self.intrinsics)


class StrokeDataset(Dataset):
    """A dataset directory with a ``strokes/`` folder (FORMATS.md)."""

    def stroke_files(self) -> list[Path]:
        """Every stroke file, sorted by scene and image."""
        return strokes_io.list_stroke_files(self.root)

    def load_stroke_image(self, key: ImageKey) -> StrokeImage:
        """Colour, depth, camera and world frame (None when the dataset has none) of an annotated image.

        Raises
        ------
        DatasetError
        """
        record = self.load_image(key, require_targets=False)
        sdir = self.scene_dir(key.scene_id)
        rgb_path = sdir / "rgb" / f"{key.im_id:06d}.png"
        if not rgb_path.is_file() and (sdir / "rgb" / f"{key.im_id:06d}.jpg").is_file():
            rgb_path = sdir / "rgb" / f"{key.im_id:06d}.jpg"
        rgb = bop_io.load_rgb(rgb_path)
        if rgb.shape[:2] != record.depth_m.shape:
            raise DatasetError(
                f"{rgb_path}: size {rgb.shape[1]}x{rgb.shape[0]} differs from the depth's "
                f"{record.depth_m.shape[1]}x{record.depth_m.shape[0]}"
            )
        return StrokeImage(key, rgb, record.depth_m, record.intrinsics, record.T_world_cam, record.plane_estimated)

    def posed_views(self, scene_id: int) -> list[int]:
        """The scene's image ids whose camera has a known pose (``cam_R_w2c``) and whose depth exists, sorted.

        Raises
        ------
        DatasetError
        """
        sdir = self.scene_dir(scene_id)
        cams = bop_io.load_scene_camera(sdir / "scene_camera.json")
        return sorted(
            i for i, c in cams.items() if c.T_cam_world is not None and (sdir / "depth" / f"{i:06d}.png").is_file()
        )

    def kind_of(self, obj_id: int | None) -> str:
        """An object's kind for reports: its ``models_physics.json`` name, else ``obj_<id>``."""
        if obj_id is None:
            return "unknown"
        try:
            name = self.models_physics.get(obj_id, {}).get("name")
        except DatasetError:
            name = None
        return str(name) if name else f"obj_{obj_id:06d}"
