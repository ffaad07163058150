"""Rerun recordings of the catalogue job: one ``.rrd`` per annotated image, written atomically.

Each holds the image (colour and depth under a pinhole camera), the observed cloud, and per
annotation: its strokes in 2D (on the image) and lifted to 3D, the selected segment, the points
added by reflection, on the support footprint and by closure, the completed cloud and the
closed mesh, or the reason it failed.
"""

from __future__ import annotations

import os

import numpy as np
import rerun as rr

from plausible.datasets import atomic
from plausible.schemas import catalogue as S

APPLICATION_ID = "plausible_catalogue"
MAX_CLOUD_POINTS = 40000
KIND_COLORS = {"geometric": [255, 60, 60], "symmetry": [40, 220, 255]}


def _points(arr: np.ndarray, color, radius: float = 0.0012) -> rr.Points3D:
    return rr.Points3D(np.asarray(arr, np.float64).reshape(-1, 3), colors=color, radii=radius)


def write_image_recording(
    path: str | os.PathLike, key, image, cloud_cam: np.ndarray, rows: list[dict], kept: dict[str, dict]
) -> None:
    """Write the recording of one image.

    Parameters
    ----------
    path : path
        ``OUT/catalogue/recordings/<scene_id:06d>_<im_id:06d>.rrd``.
    key : ImageKey
    image : StrokeImage
    cloud_cam : (h, w, 3) float64, m
    rows : list of dict
        The image's catalogue rows.
    kept : dict
        Per annotation id: ``strokes_uv`` (list of (kind, (k, 2))) and ``extraction`` (an
        ``Extraction``) or ``failure`` (text); may be empty for an annotation.
    """
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"catalogue_{key.name}")
    with atomic.atomic_path(path) as tmp:
        rec.save(str(tmp))
        intr = image.intrinsics
        T = image.T_world_cam
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        rec.log(
            "world/camera/image",
            rr.Pinhole(
                image_from_camera=intr.K, resolution=[intr.width, intr.height], camera_xyz=rr.ViewCoordinates.RDF
            ),
            static=True,
        )
        rec.log("world/camera/image/rgb", rr.Image(image.rgb), static=True)
        rec.log("world/camera/image/depth", rr.DepthImage(image.depth_m, meter=1.0), static=True)
        valid = np.isfinite(cloud_cam[..., 2])
        pts, cols = cloud_cam[valid], image.rgb[valid]
        step = max(1, int(np.ceil(len(pts) / MAX_CLOUD_POINTS)))
        rec.log("world/camera/cloud", rr.Points3D(pts[::step], colors=cols[::step], radii=0.001), static=True)
        for row in rows:
            aid = row[S.ANNOTATION_ID]
            info = kept.get(aid, {})
            base = f"world/camera/objects/{aid}"
            strokes = info.get("strokes_uv", [])
            if strokes:
                rec.log(
                    f"world/camera/image/strokes/{aid}",
                    rr.LineStrips2D(
                        [np.asarray(uv, np.float64) for _, uv in strokes],
                        colors=[KIND_COLORS.get(k, [255, 255, 255]) for k, _ in strokes],
                        radii=0.8,
                    ),
                    static=True,
                )
            status = row[S.STATUS] if row[S.STATUS] == S.STATUS_OK else f"failed ({row[S.FAILURE]}): {row[S.REASON]}"
            rec.log(f"{base}/status", rr.TextDocument(f"{aid}: {status}"), static=True)
            ex = info.get("extraction")
            if ex is None:
                continue
            strips = [p for s in ex.strokes for p in s.pieces if len(p) > 1]
            colors = [KIND_COLORS[s.kind] for s in ex.strokes for p in s.pieces if len(p) > 1]
            if strips:
                rec.log(f"{base}/strokes_3d", rr.LineStrips3D(strips, colors=colors, radii=0.0012), static=True)
            rec.log(f"{base}/segment", _points(ex.segment_cam, [60, 110, 255]), static=True)
            rec.log(f"{base}/reflected", _points(ex.reflected_cam, [60, 220, 90]), static=True)
            rec.log(f"{base}/support", _points(ex.support_cam, [255, 160, 30]), static=True)
            rec.log(f"{base}/closure", _points(ex.closure_cam, [200, 80, 200]), static=True)
            rec.log(f"{base}/completed", _points(ex.points_cam, [240, 240, 240], 0.0008), static=True)
            rec.log(
                f"{base}/mesh",
                rr.Mesh3D(
                    vertex_positions=ex.mesh_vertices,
                    triangle_indices=ex.mesh_faces,
                    albedo_factor=[200, 200, 120, 160],
                ),
                static=True,
            )
        rec.flush()
        rec.disconnect()
