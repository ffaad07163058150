"""Fusion of a scene's depth images with known camera poses into one surface (open3d's TSDF volume).

A scene may hold several images of the same, unmoved objects, each with its ``cam_R_w2c`` /
``cam_t_w2c`` (FORMATS.md). Their depth is integrated into a truncated signed distance volume
(:class:`open3d.pipelines.integration.ScalableTSDFVolume`, world frame), whose zero crossing is
the fused surface: averaged over the views, so less noisy than any one of them, and covering
what each single view misses (an object's back). The surface comes back as points with normals
in the camera frame of the annotated image, where the catalogue's extraction works and its
outputs stay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import camera


@dataclass(frozen=True)
class FusedSurface:
    """The fused surface, in the annotated image's camera frame.

    Attributes
    ----------
    points_cam : (n, 3) float64, m
    normals_cam : (n, 3) float64, unit
    views : int
        Images integrated.
    """

    points_cam: np.ndarray
    normals_cam: np.ndarray
    views: int


def above_table(depth_m: np.ndarray, intr: camera.Intrinsics, T_cam_world: np.ndarray, min_height_m: float):
    """(h, w) float32 m, C-contiguous: ``depth_m`` with 0 where the reading lies lower than ``min_height_m``
    above the table (world z = 0; ``T_cam_world`` maps world to camera)."""
    cloud = camera.organized_cloud(depth_m, intr)
    T_wc = np.linalg.inv(np.asarray(T_cam_world, np.float64))
    z_world = np.nan_to_num(cloud @ T_wc[2, :3] + T_wc[2, 3], nan=-1.0)
    return np.ascontiguousarray(np.where(z_world > min_height_m, depth_m, 0.0).astype(np.float32))


def fuse_views(
    depths_m: list[np.ndarray],
    intrinsics: list[camera.Intrinsics],
    T_cam_world: list[np.ndarray],
    T_world_annotated_cam: np.ndarray,
    voxel_m: float = 0.003,
    sdf_trunc_m: float = 0.009,
    max_depth_m: float = 3.0,
    min_height_m: float = 0.003,
) -> FusedSurface:
    """Integrate depth images into a TSDF volume; return its surface in the annotated camera's frame.

    Parameters
    ----------
    depths_m : list of (h, w) float32, m
        Depth of each view, 0 = no reading.
    intrinsics : list of Intrinsics
        Each view's pinhole camera.
    T_cam_world : list of (4, 4) float64
        World-to-camera transform of each view (m): ``x_cam = T @ x_world`` (``cam_R_w2c``, ``cam_t_w2c``).
    T_world_annotated_cam : (4, 4) float64
        Camera-to-world transform of the annotated image: the output frame.
    voxel_m, sdf_trunc_m : float, m
        TSDF voxel size and truncation distance (a few times the depth noise).
    max_depth_m : float
        Readings farther than this are ignored.
    min_height_m : float
        Readings lower than this above the table (world z = 0) are ignored: the table is most of each
        image, and the extraction drops it anyway.
    """
    import open3d as o3d

    vol = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=float(voxel_m),
        sdf_trunc=float(sdf_trunc_m),
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor,
    )
    for depth, intr, T in zip(depths_m, intrinsics, T_cam_world):
        d = above_table(np.asarray(depth, np.float32), intr, T, min_height_m)
        h, w = d.shape
        colour = o3d.geometry.Image(np.zeros((h, w, 3), np.uint8))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            colour,
            o3d.geometry.Image(d),
            depth_scale=1.0,
            depth_trunc=float(max_depth_m),
            convert_rgb_to_intensity=False,
        )
        pin = o3d.camera.PinholeCameraIntrinsic(w, h, intr.fx, intr.fy, intr.cx, intr.cy)
        vol.integrate(rgbd, pin, np.asarray(T, np.float64))
    pcd = vol.extract_point_cloud()
    pts_w = np.asarray(pcd.points, np.float64)
    nrm_w = np.asarray(pcd.normals, np.float64) if pcd.has_normals() else np.zeros_like(pts_w)
    T_ac_w = np.linalg.inv(np.asarray(T_world_annotated_cam, np.float64))
    pts = pts_w @ T_ac_w[:3, :3].T + T_ac_w[:3, 3]
    nrm = nrm_w @ T_ac_w[:3, :3].T
    return FusedSurface(pts, nrm, len(depths_m))
