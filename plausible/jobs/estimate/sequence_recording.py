"""One Rerun recording per scene of a sequence, on the ``frame`` timeline: ``OUT/recordings/<scene>_sequence.rrd``.

Frame by frame (``frame`` = ``im_id``): the observed points above the table (grey), the camera, the
estimate's boxes of the instances present (red, labelled ``obj <id>``), the last search round's
scenes (faint blue: the particles the frame's estimate was chosen from), the frame's events in a
text log (``frame 4: obj 3 moved``), and plots of the estimate's log-likelihood and of the
evaluations each frame cost. The per-image recordings (:mod:`plausible.jobs.estimate.recording`)
still show each frame's search in full.

The driver keeps a small summary of every finished frame (:class:`SceneTimeline`) and writes a
scene's recording, atomically, when its last frame of the run is in; a rerun that resumes a scene
records the frames it estimates.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from plausible.datasets import atomic
from plausible.jobs.common.rerun_views import LABEL_COLOR
from plausible.jobs.estimate.recording import APPLICATION_ID, ESTIMATE_COLOR, PARTICLE_COLORS, _boxes, _in_scene

FRAME = "frame"  # the timeline
CLOUD, ESTIMATE, LABELS = "world/observed_cloud", "world/estimate", "world/estimate/labels"
PARTICLES = "world/particles"
CAMERA, EVENTS, LOGLIK, EVALUATIONS = "world/camera", "events", "stats/loglik", "stats/evaluations"
MAX_PARTICLE_SCENES = 24  # the last round's scenes drawn per frame


def sequence_recording_path(out_dir: str | os.PathLike, scene_id: int) -> Path:
    """``OUT/recordings/<scene_id:06d>_sequence.rrd``."""
    return Path(out_dir) / "recordings" / f"{scene_id:06d}_sequence.rrd"


@dataclass(frozen=True)
class FrameSummary:
    """What a scene's recording shows of one frame (world frame of that frame, m)."""

    im_id: int
    T_world_cam: np.ndarray  # (4, 4)
    intrinsics: object  # camera.Intrinsics
    points_world: np.ndarray  # (k, 3) observed points above the table
    states: np.ndarray  # (m, 7) the estimate
    present: np.ndarray  # (m,) bool: the instances in the scene
    half: np.ndarray  # (m, 3) the instances' half sizes
    labels: list  # "obj <id>" per instance
    events: list  # per instance
    particles: np.ndarray  # (p, m, 7) the last search round's scenes
    loglik: float
    evaluations: int

    @classmethod
    def of(cls, result) -> FrameSummary:
        """The summary of an ``ok`` result of a sequence frame."""
        history = result.history
        last = history[-1].particles if history else np.zeros((0,) + np.shape(result.states_world))
        return cls(
            im_id=result.key.im_id,
            T_world_cam=np.asarray(result.record.T_world_cam),
            intrinsics=result.record.intrinsics,
            points_world=np.asarray(result.points_world),
            states=np.asarray(result.states_world),
            present=np.asarray(result.present, bool),
            half=np.asarray(result.half_extents),
            labels=[f"obj {o}" for o in result.obj_ids],
            events=list(result.events or ["none"] * len(result.obj_ids)),
            particles=np.asarray(last)[:MAX_PARTICLE_SCENES],
            loglik=float(result.loglik),
            evaluations=int(result.evaluations),
        )


class SceneTimeline:
    """The frames of each scene in flight, until the scene's last frame of the run is in.

    Parameters
    ----------
    out_dir : path
        The job's OUT.
    run_name : str
        Recording ids are ``<run_name>-<scene>``.
    last_frames : dict
        ``scene_id -> the last im_id`` the run estimates.
    """

    def __init__(self, out_dir, run_name: str, last_frames: dict[int, int]):
        self.out, self.name, self.last = Path(out_dir), run_name, dict(last_frames)
        self.frames: dict[int, list[FrameSummary]] = {}

    def add(self, result) -> Path | None:
        """Keep a finished frame; write its scene's recording when it was the last (returns its path)."""
        s = result.key.scene_id
        if result.status == "ok":
            self.frames.setdefault(s, []).append(FrameSummary.of(result))
        if result.key.im_id != self.last.get(s) or not self.frames.get(s):
            return None
        path = sequence_recording_path(self.out, s)
        write_sequence_recording(path, f"{self.name}-{s:06d}", self.frames.pop(s))
        return path


def _blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin="world"),
            rrb.Vertical(
                rrb.TextLogView(name="events", origin=EVENTS),
                rrb.TimeSeriesView(name="log-likelihood", origin=LOGLIK),
                rrb.TimeSeriesView(name="evaluations per frame", origin=EVALUATIONS),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed"),
        collapse_panels=True,
    )


def write_sequence_recording(path: str | os.PathLike, recording_id: str, frames: list[FrameSummary]) -> None:
    """Write a scene's recording of ``frames`` (in time order; layout: the module's docstring)."""
    frames = sorted(frames, key=lambda f: f.im_id)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    with atomic.atomic_path(path) as tmp:
        rec.save(str(tmp))
        rec.send_blueprint(_blueprint(), make_active=True, make_default=True)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(LOGLIK, rr.SeriesLines(colors=ESTIMATE_COLOR, names="estimate"), static=True)
        rec.log(EVALUATIONS, rr.SeriesPoints(colors=PARTICLE_COLORS["filter"][:3], names="evaluations"), static=True)
        for f in frames:
            _log_frame(rec, f)
        rec.flush()
        rec.disconnect()


def _log_frame(rec: rr.RecordingStream, f: FrameSummary) -> None:
    rec.set_time(FRAME, sequence=f.im_id)
    here = f.present
    rec.log(CLOUD, rr.Points3D(f.points_world, colors=[150, 150, 150], radii=0.001))
    rec.log(ESTIMATE, _boxes(f.states[here], f.half[here], ESTIMATE_COLOR, radius=0.0018))
    tops = f.states[here, :3] + np.c_[np.zeros((here.sum(), 2)), f.half[here].max(axis=1) + 0.01]
    labels = [lab for lab, h in zip(f.labels, here) if h]
    rec.log(LABELS, rr.Points3D(tops, colors=LABEL_COLOR, radii=0.002, labels=labels, show_labels=True))
    n = len(f.particles)
    if n:
        half = np.tile(f.half, (n, 1))
        rec.log(PARTICLES, _in_scene(f.particles.reshape(-1, 7), half, PARTICLE_COLORS["filter"], 0.0004))
    T = f.T_world_cam  # the camera may move from frame to frame
    rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    rec.log(
        CAMERA,
        rr.Pinhole(
            image_from_camera=f.intrinsics.K,
            resolution=[f.intrinsics.width, f.intrinsics.height],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.1,
        ),
    )
    changed = [f"{lab} {e}" for lab, e in zip(f.labels, f.events) if e != "none"]
    text = f"frame {f.im_id}: " + (", ".join(changed) if changed else "no change")
    rec.log(EVENTS, rr.TextLog(text, level=rr.TextLogLevel.WARN if changed else rr.TextLogLevel.INFO))
    rec.log(LOGLIK, rr.Scalars(f.loglik))
    rec.log(EVALUATIONS, rr.Scalars(float(f.evaluations)))
