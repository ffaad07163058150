"""The domain types every layer shares: an image's key, an object model, a loaded image."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import invert_transform


@dataclass(frozen=True)
class ObjectModel:
    """An object's geometry and physics, in metres and kilograms (model frame = bbox centre)."""

    obj_id: int
    vertices: np.ndarray  # (k, 3) float64, m
    faces: np.ndarray  # (f, 3) int64
    size: np.ndarray  # (3,) float64, bounding-box extents, m
    diameter: float  # m
    is_box: bool  # the mesh is its own bounding box (a cuboid)
    mass_kg: float
    friction: float
    restitution: float
    symmetries: tuple = ()  # discrete symmetry transforms, each (4, 4) with t in m
    name: str = ""
    cylinder_axis: int = -1  # a solid cylinder about this model axis, centred (0, 1, 2); -1: not one
    # (4, 4) T_model_shape: where the frame these vertices are in (the shape's own: centred, along
    # its box or cylinder axes) sits in the dataset's model frame; None: they are the same frame
    T_model_shape: np.ndarray | None = None

    def T_shape_to_model(self, T_x_shape: np.ndarray) -> np.ndarray:
        """Poses (..., 4, 4) of the shape frame turned into poses of the dataset's model frame."""
        if self.T_model_shape is None:
            return np.asarray(T_x_shape)
        return np.asarray(T_x_shape) @ invert_transform(self.T_model_shape)

    def T_model_to_shape(self, T_x_model: np.ndarray) -> np.ndarray:
        """Poses (..., 4, 4) of the dataset's model frame turned into poses of the shape frame."""
        if self.T_model_shape is None:
            return np.asarray(T_x_model)
        return np.asarray(T_x_model) @ self.T_model_shape

    @property
    def ray_shape(self) -> tuple | None:
        """How :func:`plausible.pipeline.geometry.raycast.shapes_depth` draws it exactly (m), or None
        (a mesh that only a rasteriser draws)."""
        if self.is_box:
            return ("box", self.half_extents)
        if self.cylinder_axis >= 0:
            h = self.half_extents
            return (
                "cylinder",
                float(h[(self.cylinder_axis + 1) % 3]),
                float(h[self.cylinder_axis]),
                self.cylinder_axis,
            )
        return None

    @property
    def half_extents(self) -> np.ndarray:
        """(3,) float64 half sizes of the bounding box, m."""
        return 0.5 * self.size


@dataclass(frozen=True)
class ImageKey:
    """Identifies one image of a split."""

    scene_id: int
    im_id: int

    @property
    def name(self) -> str:
        """``<scene_id:06d>_<im_id:06d>``: the stem of this image's output files."""
        return f"{self.scene_id:06d}_{self.im_id:06d}"


@dataclass
class ImageRecord:
    """What the estimator needs of one image, in metres and the camera / world frames."""

    key: ImageKey
    depth_m: np.ndarray  # (h, w) float32, 0 = no reading
    intrinsics: camera.Intrinsics
    T_world_cam: np.ndarray | None  # (4, 4); None until estimated when the dataset gives no cam_R_w2c
    plane_estimated: bool  # True when the world frame came from the depth's support plane
    targets: list  # [(obj_id, inst_count)]
    gt: list = field(default_factory=list)  # [bop_io.GtInstance], camera frame
    plane_refined: tuple | None = None  # (angle_deg, offset_m) when the given frame was moved onto the observed table

    @property
    def T_cam_world(self) -> np.ndarray:
        """(4, 4) world-to-camera transform."""
        return invert_transform(self.T_world_cam)
