"""Rerun recordings of the pose-estimation job: one ``.rrd`` per image, written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr

from plausible.datasets import atomic
from plausible.pipeline import camera

APPLICATION_ID = "plausible"
MAX_CLOUD_POINTS = 30000


def recording_path(out_dir: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``OUT/recordings/<scene_id:06d>_<im_id:06d>.rrd``."""
    return Path(out_dir) / "recordings" / f"{scene_id:06d}_{im_id:06d}.rrd"


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    # the project's quaternions are (w, x, y, z); rerun's are (x, y, z, w)
    q = np.asarray(q_wxyz, dtype=np.float64).reshape(-1, 4)
    return q[:, [1, 2, 3, 0]]


def _boxes(states: np.ndarray, half_extents: np.ndarray, color, labels=None) -> rr.Boxes3D:
    states = np.asarray(states).reshape(-1, 7)
    return rr.Boxes3D(
        centers=states[:, :3],
        half_sizes=np.asarray(half_extents).reshape(-1, 3),
        quaternions=[rr.Quaternion(xyzw=q) for q in _xyzw(states[:, 3:])],
        colors=color,
        labels=labels,
    )


def write_image_recording(path: str | os.PathLike, recording_id: str, job, result) -> None:
    """Write the recording of one finished image.

    It holds the observed depth under a pinhole camera, the observed point cloud, the
    ground-truth boxes when the dataset has them, and on the ``iteration`` timeline the
    scored particles, the best estimate so far and the log-likelihood series.
    """
    from plausible.pipeline.poses import matrix_to_pose7

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    with atomic.atomic_path(path) as tmp:
        rec.save(str(tmp))
        record = job.record
        intr = record.intrinsics
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        T = record.T_world_cam
        rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        rec.log(
            "world/camera",
            rr.Pinhole(
                image_from_camera=intr.K, resolution=[intr.width, intr.height], camera_xyz=rr.ViewCoordinates.RDF
            ),
            static=True,
        )
        rec.log("world/camera/depth", rr.DepthImage(record.depth_m, meter=1.0), static=True)
        cloud = camera.valid_points(record.depth_m, intr)
        if len(cloud) > MAX_CLOUD_POINTS:
            cloud = cloud[:: int(np.ceil(len(cloud) / MAX_CLOUD_POINTS))]
        cloud_w = cloud @ T[:3, :3].T + T[:3, 3]
        rec.log("world/observed_cloud", rr.Points3D(cloud_w, colors=[150, 150, 150], radii=0.002), static=True)
        half = np.array([m.half_extents for m in job.models])
        labels = [f"obj {m.obj_id}" for m in job.models]
        if record.gt:
            gt_states = np.stack([matrix_to_pose7(T @ g.T_cam_obj) for g in record.gt])
            gt_half = np.array([job_half(job, g.obj_id) for g in record.gt])
            rec.log(
                "world/ground_truth",
                _boxes(gt_states, gt_half, [40, 200, 40], [f"gt {g.obj_id}" for g in record.gt]),
                static=True,
            )
        n_pixels = max(int(np.count_nonzero(job.context.observed_depth_m)), 1)
        for it in job.estimator.history:
            rec.set_time("iteration", sequence=it.iteration)
            n, m, _ = it.particles.shape
            rec.log("world/particles", _boxes(it.particles.reshape(-1, 7), np.tile(half, (n, 1)), [90, 140, 255, 60]))
            best = it.particles[int(np.argmax(it.loglik))]
            rec.log("world/iteration_best", _boxes(best, half, [255, 160, 0], labels))
            rec.log("loglik/best_so_far", rr.Scalars(it.best_loglik))
            rec.log("loglik/iteration_best", rr.Scalars(float(np.max(it.loglik))))
            rec.log("loglik/iteration_mean", rr.Scalars(float(np.mean(it.loglik))))
            rec.log("loglik/per_pixel_best", rr.Scalars(it.best_loglik / n_pixels))
        rec.log("world/estimate", _boxes(result.states_world, half, [255, 40, 40], labels), static=True)
        rec.flush()
        rec.disconnect()


def job_half(job, obj_id: int) -> np.ndarray:
    """Half extents of ``obj_id`` among the image's models (ground truth may list objects in another order)."""
    for m in job.models:
        if m.obj_id == obj_id:
            return m.half_extents
    return np.full(3, 0.01)
