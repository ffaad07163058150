"""Rerun recordings of the pose-estimation job: one ``.rrd`` per image, written atomically.

Each recording carries its own blueprint (panels collapsed, the time bar following the last
iteration), so it opens ready to read:

* left, large: the 3D scene (``world``), its eye framed on the objects from about the camera's
  side: the observed point cloud (in the image's colours when the dataset has RGB, finer around
  the objects), the estimate's boxes (red, each labelled ``obj <id>`` above its top face), the
  ground-truth boxes when known (green, no labels), and on the ``iteration`` timeline the
  scored particles (blue in the filter, violet in the refinement and the sweep, no labels) and the
  iteration's best scene (orange); the camera frustum with the RGB on its image plane is just
  behind the eye (zoom out);
* right, top: the RGB image (the observed depth when there is none) with the estimate's box
  edges projected with the intrinsics and its labels, zoomed on the objects;
* right, middle: observed depth, the estimate's rendered depth (drawn as the evaluator scores:
  boxes and cylinders ray cast exactly, other meshes with open3d; same colour range) and their residual
  (rendered - observed; blue = rendered nearer, red = rendered farther, white = agree, saturating
  at 3 cm; grey = one of them has no depth), same zoom;
* right, bottom: one log-likelihood plot (best so far as a line, iteration best as dots,
  iteration mean as a line, a diamond where the refinement starts; its initial range shows the
  first two in full) beside the phase log (one entry per phase change, the stage's name or
  its line: ``filter``, ``refinement``, ``object-wise sweep``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from plausible.datasets import atomic
from plausible.datasets.dataset import load_dataset_rgb
from plausible.jobs.common.rerun_views import (
    LABEL_COLOR,
    cloud_pixels,
    eye_on,
    image_bounds,
    log_camera,
)
from plausible.pipeline.geometry import camera, raycast
from plausible.pipeline.types import ObjectModel

APPLICATION_ID = "plausible"
RESIDUAL_RANGE_M = 0.03  # the residual's colour scale saturates at +-3 cm

ESTIMATE_COLOR = [255, 50, 50]
GT_COLOR = [40, 230, 90]
ITERATION_BEST_COLOR = [255, 170, 0]
PARTICLE_COLORS = {
    "assignment": [255, 170, 60, 60],
    "filter": [90, 140, 255, 45],
    "refinement": [200, 110, 255, 70],
    "sweep": [200, 110, 255, 70],
}
MEAN_COLOR = [90, 140, 255]
CLOUD_COLOR = [150, 150, 150]
# Corner k of a box has signs raycast.CORNER_SIGNS[k] (x slowest, z fastest); _OUTLINE visits all 12
# edges in one polyline (four of them twice), so each box is one strip with one label.
_OUTLINE = [0, 2, 6, 4, 0, 1, 3, 7, 5, 1, 3, 2, 6, 7, 5, 4]

# Entity paths (the blueprint and the tests name them).
CAMERA = "world/camera"
IMAGE = f"{CAMERA}/image"  # RGB, when the dataset has it
OUTLINE = f"{CAMERA}/estimate_outline"
OUTLINE_LABELS = f"{CAMERA}/estimate_labels"
DEPTH = f"{CAMERA}/depth"
RENDERED = f"{CAMERA}/rendered_depth"
RESIDUAL = f"{CAMERA}/residual"
CLOUD = "world/observed_cloud"
GROUND_TRUTH = "world/ground_truth"
ESTIMATE = "world/estimate"
ESTIMATE_LABELS = "world/estimate/labels"
PARTICLES = "world/particles"
ITERATION_BEST = "world/iteration_best"
LOGLIK = "loglik"
PHASE = "phase"


def recording_path(out_dir: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``OUT/recordings/<scene_id:06d>_<im_id:06d>.rrd``."""
    return Path(out_dir) / "recordings" / f"{scene_id:06d}_{im_id:06d}.rrd"


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    # the project's quaternions are (w, x, y, z); rerun's are (x, y, z, w)
    q = np.asarray(q_wxyz, dtype=np.float64).reshape(-1, 4)
    return q[:, [1, 2, 3, 0]]


def _boxes(states: np.ndarray, half_extents: np.ndarray, color, labels=None, radius=None) -> rr.Boxes3D:
    states = np.asarray(states).reshape(-1, 7)
    return rr.Boxes3D(
        centers=states[:, :3],
        half_sizes=np.asarray(half_extents).reshape(-1, 3),
        quaternions=[rr.Quaternion(xyzw=q) for q in _xyzw(states[:, 3:])],
        colors=color,
        radii=radius,
        labels=labels,
        show_labels=labels is not None,
        fill_mode="MajorWireframe",
    )


def _in_scene(states: np.ndarray, half_extents: np.ndarray, color, radius: float) -> rr.Boxes3D:
    """The boxes of ``states`` (k, 7) that are in the scene (a sequence's objects away are not drawn)."""
    from plausible.pipeline.pose.parking import is_parked

    states, half = np.asarray(states).reshape(-1, 7), np.asarray(half_extents).reshape(-1, 3)
    here = ~is_parked(states)
    return _boxes(states[here], half[here], color, radius=radius)


def box_corners(T: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the box of half sizes ``half_extents`` centred on frame ``T`` (4, 4)."""
    return (raycast.CORNER_SIGNS * np.asarray(half_extents, np.float64)) @ T[:3, :3].T + T[:3, 3]


def box_outlines_uv(T_cam_obj: np.ndarray, half_extents: np.ndarray, intr: camera.Intrinsics) -> list:
    """Per box, its 12 edges projected into the image as one (16, 2) polyline, or None when a
    corner is behind the camera."""
    out = []
    for T, h in zip(np.asarray(T_cam_obj).reshape(-1, 4, 4), np.asarray(half_extents).reshape(-1, 3)):
        c = box_corners(T, h)
        out.append(None if np.any(c[:, 2] <= 1e-3) else camera.project(c[_OUTLINE], intr))
    return out


def top_centres(T_cam_obj: np.ndarray, half_extents: np.ndarray, up_cam: np.ndarray, lift_m: float = 0.004):
    """(m, 3) camera-frame centres of each box's upward face (the face whose normal is closest to
    ``up_cam``, the world's +z in the camera frame), lifted by ``lift_m``: where labels go."""
    up = np.asarray(up_cam, np.float64) / np.linalg.norm(up_cam)
    out = []
    for T, h in zip(np.asarray(T_cam_obj).reshape(-1, 4, 4), np.asarray(half_extents).reshape(-1, 3)):
        dots = T[:3, :3].T @ up
        k = int(np.argmax(np.abs(dots)))
        out.append(T[:3, 3] + np.sign(dots[k]) * h[k] * T[:3, k] + lift_m * up)
    return np.array(out).reshape(-1, 3)


def rendered_depth(record, models: list, T_cam_obj: np.ndarray) -> np.ndarray:
    """Depth (h, w) float32 m of ``models`` at ``T_cam_obj`` (m, 4, 4, camera frame, shape frames) on
    the table of ``record`` at the image's full resolution, drawn the way the evaluator scores
    (:class:`plausible.workers.rendering.ObjectDepth`: boxes and cylinders ray cast exactly, other
    meshes with open3d)."""
    from plausible.workers.rendering import ObjectDepth

    depth = ObjectDepth()
    try:
        view = depth.view(models, record.intrinsics, record.T_world_cam)
        return depth.draw(view, record.T_world_cam @ np.asarray(T_cam_obj, np.float64))
    finally:
        depth.close()


def residual_image(rendered_m: np.ndarray, observed_m: np.ndarray, range_m: float = RESIDUAL_RANGE_M) -> np.ndarray:
    """(h, w, 3) uint8 diverging colouring of ``rendered - observed``: blue where the rendering is
    nearer, red where it is farther, white where they agree (saturating at ``range_m``); grey
    where one of the two has no depth, black where neither has."""
    r, o = np.asarray(rendered_m, np.float64), np.asarray(observed_m, np.float64)
    has_r, has_o = r > 0, o > 0
    s = np.clip((r - o) / range_m, -1.0, 1.0)[..., None]
    white = np.array([255.0, 255.0, 255.0])
    red, blue = np.array([200.0, 20.0, 30.0]), np.array([30.0, 70.0, 210.0])
    col = np.where(s >= 0, white + s * (red - white), white - s * (blue - white))
    col[~(has_r & has_o)] = 110.0
    col[~has_r & ~has_o] = 0.0
    return col.astype(np.uint8)


def _depth_range(depth_m: np.ndarray, bounds: tuple | None) -> list[float] | None:
    """Colour range of the depth views: the valid depths inside the zoomed window, 2 cm wider."""
    window = depth_m
    if bounds is not None:
        u0, u1, v0, v1 = bounds
        window = depth_m[max(int(v0), 0) : int(v1) + 1, max(int(u0), 0) : int(u1) + 1]
    d = window[window > 0]
    if len(d) == 0:
        d = depth_m[depth_m > 0]
    if len(d) == 0:
        return None
    return [float(np.percentile(d, 1)) - 0.02, float(np.percentile(d, 99)) + 0.02]


def blueprint(
    *,
    has_rgb: bool,
    eye: rrb.EyeControls3D | None,
    bounds: tuple | None,
    loglik_range: tuple | None = None,
    residual_range_m: float = RESIDUAL_RANGE_M,
) -> rrb.Blueprint:
    """The layout of a pose recording (see the module's docstring); ``bounds``: ``(u0, u1, v0, v1)``
    pixels the 2D views show, None for the whole image; ``loglik_range``: the plot's initial
    vertical range, None for all the data."""
    if bounds is not None:
        bounds = rrb.VisualBounds2D(x_range=bounds[:2], y_range=bounds[2:])
    scene = rrb.Spatial3DView(
        name="scene: estimate (red), ground truth (green), particles",
        origin="world",
        # depth images under the pinhole would be drawn as dense clouds: only the RGB goes in the frustum
        contents=["+ world/**", f"- {DEPTH}", f"- {RENDERED}", f"- {RESIDUAL}"],
        eye_controls=eye,
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1, color=[255, 255, 255, 40]),
    )
    image = rrb.Spatial2DView(
        name="RGB + estimate" if has_rgb else "observed depth + estimate",
        origin=CAMERA,
        contents=[f"+ {IMAGE if has_rgb else DEPTH}", f"+ {OUTLINE}", f"+ {OUTLINE_LABELS}"],
        visual_bounds=bounds,
    )
    depth_views = [
        rrb.Spatial2DView(name="observed depth", origin=CAMERA, contents=[f"+ {DEPTH}"], visual_bounds=bounds),
        rrb.Spatial2DView(name="rendered depth", origin=CAMERA, contents=[f"+ {RENDERED}"], visual_bounds=bounds),
        rrb.Spatial2DView(
            name=f"residual ±{residual_range_m * 100:.0f} cm",
            origin=CAMERA,
            contents=[f"+ {RESIDUAL}"],
            visual_bounds=bounds,
        ),
    ]
    plots = rrb.Horizontal(
        rrb.TimeSeriesView(
            name="log-likelihood per iteration",
            origin=LOGLIK,
            plot_legend=rrb.PlotLegend(corner="RightBottom"),
            axis_y=rrb.ScalarAxis(range=loglik_range) if loglik_range is not None else None,
        ),
        rrb.TextLogView(
            name="phase",
            origin=PHASE,
            columns=rrb.TextLogColumns(timeline_columns=["iteration"], text_log_columns=["Body"]),
        ),
        column_shares=[2, 1],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            scene,
            rrb.Vertical(image, rrb.Horizontal(*depth_views), plots, row_shares=[5, 3, 4]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="iteration", play_state="Following"),
        auto_views=False,
    )


def write_image_recording(
    path: str | os.PathLike,
    recording_id: str,
    result,
    models: list,
    *,
    rgb: np.ndarray | None = None,
    dataset_root: str | os.PathLike | None = None,
    split: str = "test",
) -> None:
    """Write the recording of one finished image (layout: the module's docstring).

    Parameters
    ----------
    path : path
        ``OUT/recordings/<scene_id:06d>_<im_id:06d>.rrd``.
    recording_id : str
    result : estimation.ImageResult
        An ``ok`` result, its ``record`` with its depth.
    models : list of ObjectModel
        The image's instances (``result.obj_ids``), in their shapes' frames.
    rgb : (h, w, 3) uint8, optional
        The image's colour; else read from ``dataset_root`` when given and the dataset has it.
    dataset_root : path, optional
        The BOP dataset directory, for ``<split>/<scene>/rgb/<im>.png``.
    split : str
    """
    record = result.record
    depth = np.asarray(record.depth_m, np.float32)
    rgb = _image_rgb(rgb, record, depth.shape, dataset_root, split)
    boxes = _SceneBoxes.of(result, models)
    eye, bounds, cam_dist = _framing(record, result.points_world, boxes)
    rendered = rendered_depth(record, models, result.T_cam_obj)
    depth_range = _depth_range(depth, bounds)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    with atomic.atomic_path(path) as tmp:
        rec.save(str(tmp))
        layout = blueprint(
            has_rgb=rgb is not None,
            eye=eye,
            bounds=bounds,
            loglik_range=loglik_range(result.history),
        )
        rec.send_blueprint(layout, make_active=True, make_default=True)
        _log_camera_images(rec, record, depth, rgb, depth_range, cam_dist)
        tops_cam = _log_outlines(rec, record, boxes)
        rec.log(RENDERED, rr.DepthImage(rendered, meter=1.0, depth_range=depth_range), static=True)
        rec.log(RESIDUAL, rr.Image(residual_image(rendered, depth)), static=True)
        _log_cloud(rec, record, depth, rgb, bounds)
        _log_scene_boxes(rec, record, boxes, np.asarray(result.states_world)[present_mask(result)], tops_cam)
        # particles hold every instance
        _log_history(rec, result.history, np.asarray(result.half_extents), result.n_pixels, result.phases)
        rec.flush()
        rec.disconnect()


def _image_rgb(rgb, record, shape: tuple[int, int], dataset_root, split: str) -> np.ndarray | None:
    """The image's colour: ``rgb`` when it has the depth's ``shape`` (h, w), else the dataset's
    (when ``dataset_root`` is given and it has one of that size), else None."""
    if rgb is not None and np.asarray(rgb).shape[:2] != shape:
        rgb = None
    if rgb is None and dataset_root is not None:
        rgb = load_dataset_rgb(dataset_root, split, record.key, shape)
    return rgb


@dataclass(frozen=True)
class _SceneBoxes:
    """The boxes a recording draws, in the shapes' frames: the estimate's (camera frame) with
    their labels, and the ground truth's."""

    half: np.ndarray  # (m, 3) m, the estimate's half sizes
    labels: list[str]  # "obj <id>" per estimated object
    T_cam_est: np.ndarray  # (m, 4, 4) the estimate, camera frame
    gt_T: list[np.ndarray]  # (4, 4) per ground-truth instance, camera frame, its shape's frame
    gt_half: list[np.ndarray]  # (3,) m per ground-truth instance

    @classmethod
    def of(cls, result, models: list) -> _SceneBoxes:
        """The boxes of the estimate ``result`` (the instances present; ``models`` theirs) and of its
        image's ground truth."""
        gt_models = [instance_model(models, g.obj_id) for g in result.record.gt]
        here = present_mask(result)
        return cls(
            half=np.array([m.half_extents for m, p in zip(models, here) if p]).reshape(-1, 3),
            labels=[f"obj {m.obj_id}" for m, p in zip(models, here) if p],
            T_cam_est=np.asarray(result.T_cam_obj).reshape(-1, 4, 4)[here],
            gt_T=[m.T_model_to_shape(g.T_cam_obj) for m, g in zip(gt_models, result.record.gt)],
            gt_half=[m.half_extents for m in gt_models],
        )


def present_mask(result) -> np.ndarray:
    """(m,) bool: the instances of ``result`` in the scene (its ``present``: all but those away in a
    sequence's frame)."""
    return np.asarray(result.present, bool)


def _framing(record, points_world: np.ndarray, boxes: _SceneBoxes) -> tuple[rrb.EyeControls3D, tuple | None, float]:
    """The 3D eye on the estimate and ground-truth boxes (and the object points ``points_world`` (k, 3)),
    the 2D views' pixel bounds ``(u0, u1, v0, v1)`` on them (None when all are behind the camera), and
    the camera's distance to them (m)."""
    T = record.T_world_cam
    corners_cam = np.concatenate(
        [box_corners(Tc, h) for Tc, h in zip(list(boxes.T_cam_est) + boxes.gt_T, list(boxes.half) + boxes.gt_half)]
        + [np.asarray(points_world) @ record.T_cam_world[:3, :3].T + record.T_cam_world[:3, 3]]
    )
    eye = eye_on(corners_cam @ T[:3, :3].T + T[:3, 3], T[:3, 3])
    in_front = corners_cam[corners_cam[:, 2] > 1e-3]
    bounds = image_bounds(camera.project(in_front, record.intrinsics), record.intrinsics) if len(in_front) else None
    cam_dist = float(np.linalg.norm(T[:3, 3] - np.mean(corners_cam @ T[:3, :3].T + T[:3, 3], axis=0)))
    return eye, bounds, cam_dist


def _log_camera_images(rec, record, depth: np.ndarray, rgb, depth_range, cam_dist: float) -> None:
    """The world's up axis, the camera (its frustum's image plane at 15% of ``cam_dist``, at least
    3 cm), the RGB when there is one and the observed depth."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    log_camera(rec, CAMERA, CAMERA, record.T_world_cam, record.intrinsics, max(0.15 * cam_dist, 0.03))
    depth_img = rr.DepthImage(depth, meter=1.0, depth_range=depth_range)
    if rgb is not None:
        rec.log(IMAGE, rr.Image(rgb), static=True)
    rec.log(DEPTH, depth_img, static=True)


def _log_outlines(rec, record, boxes: _SceneBoxes) -> np.ndarray:
    """The estimate's box edges and labels projected into the image (boxes wholly in front of the
    camera only); returns the (m, 3) camera-frame label anchors above each box's top face."""
    intr = record.intrinsics
    outlines = box_outlines_uv(boxes.T_cam_est, boxes.half, intr)
    tops_cam = top_centres(boxes.T_cam_est, boxes.half, record.T_cam_world[:3, 2])
    shown = [i for i, o in enumerate(outlines) if o is not None]
    if shown:
        rec.log(
            OUTLINE,
            rr.LineStrips2D(
                [outlines[i] for i in shown],
                colors=ESTIMATE_COLOR,
                radii=rr.Radius.ui_points(1.5),
                draw_order=10.0,
            ),
            static=True,
        )
        rec.log(
            OUTLINE_LABELS,
            rr.Points2D(
                camera.project(tops_cam[shown], intr),
                colors=LABEL_COLOR,
                radii=rr.Radius.ui_points(2.5),
                labels=[boxes.labels[i] for i in shown],
                show_labels=True,
                draw_order=11.0,
            ),
            static=True,
        )
    return tops_cam


def _log_cloud(rec, record, depth: np.ndarray, rgb, bounds: tuple | None) -> None:
    """The observed point cloud in the world frame, in the image's colours when there are some,
    denser inside ``bounds``."""
    T = record.T_world_cam
    pix = cloud_pixels(depth > 0, bounds)
    cloud = camera.organized_cloud(depth, record.intrinsics).reshape(-1, 3)[pix]
    colors = np.asarray(rgb).reshape(-1, 3)[pix] if rgb is not None else CLOUD_COLOR
    rec.log(CLOUD, rr.Points3D(cloud @ T[:3, :3].T + T[:3, 3], colors=colors, radii=0.0008), static=True)


def _log_scene_boxes(rec, record, boxes: _SceneBoxes, states_world: np.ndarray, tops_cam: np.ndarray) -> None:
    """The ground-truth boxes (when known, unlabelled), the estimate's boxes (``states_world``
    (m, 7)) and their labels above their top faces, in the world frame."""
    from plausible.pipeline.geometry.transforms import matrix_to_pose7

    T = record.T_world_cam
    if record.gt:
        gt_states = np.stack([matrix_to_pose7(T @ g) for g in boxes.gt_T])
        rec.log(GROUND_TRUTH, _boxes(gt_states, np.array(boxes.gt_half), GT_COLOR, radius=0.0012), static=True)
    rec.log(ESTIMATE, _boxes(states_world, boxes.half, ESTIMATE_COLOR, radius=0.0018), static=True)
    rec.log(
        ESTIMATE_LABELS,
        rr.Points3D(
            tops_cam @ T[:3, :3].T + T[:3, 3],
            colors=LABEL_COLOR,
            radii=rr.Radius.ui_points(2.5),
            labels=boxes.labels,
            show_labels=True,
        ),
        static=True,
    )


def loglik_range(history: list, margin: float = 0.08) -> tuple | None:
    """The plot's vertical range: the best and iteration-best series in full (the iteration mean
    of the first, spread-out iterations may fall below it)."""
    values = [v for it in history for v in (it.best_loglik, float(np.max(it.loglik))) if np.isfinite(v)]
    if not values:
        return None
    lo, hi = min(values), max(values)
    pad = max(margin * (hi - lo), 1.0)
    return lo - pad, hi + pad


def _log_history(
    rec: rr.RecordingStream, history: list, half: np.ndarray, n_pixels: int, phase_text: dict | None = None
) -> None:
    """The ``iteration`` timeline: particles, the iteration's best scene, the log-likelihood
    series and the phase (a log entry, ``phase_text``'s line for it or else its name, and a plot
    marker where it changes; ``phase_text``: the estimator's ``phases``)."""
    phase_text = phase_text or {}
    rec.log(
        f"{LOGLIK}/best_so_far", rr.SeriesLines(colors=ESTIMATE_COLOR, names="best so far", widths=2.5), static=True
    )
    rec.log(
        f"{LOGLIK}/iteration_best",
        rr.SeriesPoints(colors=ITERATION_BEST_COLOR, names="iteration best", markers="Circle", marker_sizes=3.0),
        static=True,
    )
    rec.log(
        f"{LOGLIK}/iteration_mean", rr.SeriesLines(colors=MEAN_COLOR, names="iteration mean", widths=1.5), static=True
    )
    rec.log(
        f"{LOGLIK}/refinement_starts",
        rr.SeriesPoints(
            colors=PARTICLE_COLORS["refinement"][:3], names="refinement starts", markers="Diamond", marker_sizes=6.0
        ),
        static=True,
    )
    phase = None
    for it in history:
        rec.set_time("iteration", sequence=it.iteration)
        it_phase = getattr(it, "phase", "filter")
        if it_phase != phase:
            rec.log(
                PHASE,
                rr.TextLog(
                    phase_text.get(it_phase, it_phase),
                    level=rr.TextLogLevel.INFO if phase is None else rr.TextLogLevel.WARN,
                ),
            )
            if phase is not None and it_phase == "refinement":
                rec.log(f"{LOGLIK}/refinement_starts", rr.Scalars(it.best_loglik))
            phase = it_phase
        n = it.particles.shape[0]
        color = PARTICLE_COLORS.get(it_phase, PARTICLE_COLORS["filter"])
        rec.log(PARTICLES, _in_scene(it.particles.reshape(-1, 7), np.tile(half, (n, 1)), color, 0.0004))
        best = it.particles[int(np.argmax(it.loglik))]
        rec.log(ITERATION_BEST, _in_scene(best, half, ITERATION_BEST_COLOR, 0.0008))
        rec.log(f"{LOGLIK}/best_so_far", rr.Scalars(it.best_loglik))
        rec.log(f"{LOGLIK}/iteration_best", rr.Scalars(float(np.max(it.loglik))))
        rec.log(f"{LOGLIK}/iteration_mean", rr.Scalars(float(np.mean(it.loglik))))
        rec.log("stats/best_loglik_per_pixel", rr.Scalars(it.best_loglik / n_pixels))


_UNKNOWN = ObjectModel(0, np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.full(3, 0.02), 0.035, True, 0.0, 0.0, 0.0)


def instance_model(models: list, obj_id: int) -> ObjectModel:
    """``obj_id``'s model among the image's ``models`` (ground truth may list objects in another order,
    or objects the targets do not: those are drawn as 2 cm cubes)."""
    for m in models:
        if m.obj_id == obj_id:
            return m
    return _UNKNOWN
