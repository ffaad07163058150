"""Rerun recordings of the catalogue job: one ``.rrd`` per annotated image, written atomically.

Each holds the image (colour and depth under a pinhole camera), the observed cloud, and per
annotation: its strokes in 2D (on the image) and lifted to 3D, the selected segment, the points
added by reflection, on the support footprint and by closure, the completed cloud and the
closed mesh, or the reason it failed.

Each recording carries its own blueprint, so it opens ready to read:

* left, large: the 3D view framed on the extracted objects: the observed cloud in the image's
  colours, each object's mesh (translucent), its strokes in 3D and its points by source (blue =
  selected segment, green = reflected, orange = support footprint, violet = closure); the
  completed cloud is there but hidden (toggle it in the blueprint panel); one label per object;
* right, top: the RGB image with the strokes (red = geometric, cyan = symmetry) and one label
  per annotation, zoomed on the strokes;
* right, middle: the depth image with the strokes, same zoom;
* right, bottom: a table of the annotations (status, points, mesh, volume, mass, or why it failed).
"""

from __future__ import annotations

import os

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from plausible.datasets import atomic
from plausible.jobs.common.rerun_views import LABEL_COLOR, cloud_pixels, eye_on, image_bounds, log_camera
from plausible.schemas import catalogue as S

APPLICATION_ID = "plausible_catalogue"
MAX_CLOUD_POINTS = 60000
KIND_COLORS = {"geometric": [255, 60, 60], "symmetry": [40, 220, 255]}
SOURCE_COLORS = {
    "segment": [60, 110, 255],
    "reflected": [60, 220, 90],
    "support": [255, 160, 30],
    "closure": [200, 80, 200],
    "completed": [240, 240, 240],
}
MESH_COLORS = [[230, 200, 110], [130, 200, 230], [220, 140, 200], [150, 220, 140], [240, 160, 110]]

# Entity paths (the blueprint and the tests name them).
CAMERA = "world/camera"
IMAGE = f"{CAMERA}/image"
RGB = f"{IMAGE}/rgb"
DEPTH = f"{IMAGE}/depth"
STROKES = f"{IMAGE}/strokes"
IMAGE_LABELS = f"{IMAGE}/labels"
CLOUD = f"{CAMERA}/cloud"
OBJECTS = f"{CAMERA}/objects"
SUMMARY = "annotations"


def _points(arr: np.ndarray, color, radius: float = 0.0012) -> rr.Points3D:
    return rr.Points3D(np.asarray(arr, np.float64).reshape(-1, 3), colors=color, radii=radius)


def short_id(annotation_id: str, key) -> str:
    """The annotation id without its image's ``<scene>_<im>_`` prefix (the image is the recording)."""
    prefix = f"{key.name}_"
    return annotation_id[len(prefix) :] if annotation_id.startswith(prefix) else annotation_id


def _fmt(value, scale: float = 1.0, digits: int = 1) -> str:
    return "–" if value is None else f"{value * scale:.{digits}f}"


def summary_markdown(rows: list[dict], key) -> str:
    """The annotations of an image as a Markdown table, then the colour legend."""
    lines = [
        "| annotation | obj | status | points | mesh | volume cm³ | mass g |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        aid = short_id(row[S.ANNOTATION_ID], key)
        obj = "–" if row.get(S.OBJ_ID) is None else str(row[S.OBJ_ID])
        if row[S.STATUS] == S.STATUS_OK:
            mesh = f"{row.get(S.MESH_METHOD) or '–'}{'' if row.get(S.WATERTIGHT) else ' (open)'}"
            lines.append(
                f"| {aid} | {obj} | ok | {row.get(S.N_POINTS) or 0} | {mesh} | "
                f"{_fmt(row.get(S.VOLUME_MM3), 1e-3)} | {_fmt(row.get(S.MASS_KG), 1e3)} |"
            )
        else:
            reason = str(row.get(S.REASON) or "").replace("|", "/").replace("\n", " ")
            lines.append(f"| {aid} | {obj} | **failed**: {row.get(S.FAILURE)} — {reason} | | | | |")
    lines += [
        "",
        "Strokes: red = geometric, cyan = symmetry. Points: blue = selected segment, green = reflected, "
        "orange = support footprint, violet = closure; the completed cloud (white) is hidden in the 3D view "
        "(show it from the blueprint panel).",
    ]
    return "\n".join(lines)


def blueprint(*, eye: rrb.EyeControls3D | None, bounds: tuple | None, completed: list[str]) -> rrb.Blueprint:
    """The layout of a catalogue recording (see the module's docstring); ``bounds``:
    ``(u0, u1, v0, v1)`` pixels the 2D views show; ``completed``: entity paths hidden in 3D."""
    vb = None if bounds is None else rrb.VisualBounds2D(x_range=bounds[:2], y_range=bounds[2:])
    scene = rrb.Spatial3DView(
        name="objects: mesh, strokes, points by source",
        origin="world",
        contents=["+ world/**", f"- {DEPTH}"],
        eye_controls=eye,
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.1, color=[255, 255, 255, 40]),
        overrides={p: rrb.EntityBehavior(visible=False) for p in completed},
    )
    rgb = rrb.Spatial2DView(
        name="RGB + strokes",
        origin=IMAGE,
        contents=[f"+ {RGB}", f"+ {STROKES}/**", f"+ {IMAGE_LABELS}"],
        visual_bounds=vb,
    )
    depth = rrb.Spatial2DView(
        name="depth + strokes", origin=IMAGE, contents=[f"+ {DEPTH}", f"+ {STROKES}/**"], visual_bounds=vb
    )
    table = rrb.TextDocumentView(name="annotations", origin=SUMMARY)
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Vertical(rgb, depth, table, row_shares=[4, 3, 2]), column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="hidden"),
        auto_views=False,
    )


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
    T = image.T_world_cam if image.T_world_cam is not None else np.eye(4)
    up_cam = T[2, :3]  # the world's +z in the camera frame
    bounds, eye, plane_distance = _framing(image, T, kept)
    completed = [f"{OBJECTS}/{short_id(r[S.ANNOTATION_ID], key)}/completed" for r in rows]
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"catalogue_{key.name}")
    with atomic.atomic_path(path) as tmp:
        rec.save(str(tmp))
        rec.send_blueprint(blueprint(eye=eye, bounds=bounds, completed=completed), make_active=True, make_default=True)
        _log_image(rec, image, T, plane_distance, cloud_cam, bounds)
        rec.log(SUMMARY, rr.TextDocument(summary_markdown(rows, key), media_type="text/markdown"), static=True)
        label_uv, label_text = [], []
        for i, row in enumerate(rows):
            sid = short_id(row[S.ANNOTATION_ID], key)
            info = kept.get(row[S.ANNOTATION_ID], {})
            text = f"{sid}" if row[S.STATUS] == S.STATUS_OK else f"{sid} failed"
            uv = _log_strokes_2d(rec, sid, info.get("strokes_uv", []))
            if uv is not None:
                label_uv.append(uv)
                label_text.append(text)
            if info.get("extraction") is not None:
                _log_extraction(
                    rec, f"{OBJECTS}/{sid}", info["extraction"], MESH_COLORS[i % len(MESH_COLORS)], text, up_cam
                )
        if label_uv:
            rec.log(
                IMAGE_LABELS,
                rr.Points2D(
                    np.array(label_uv),
                    colors=LABEL_COLOR,
                    radii=rr.Radius.ui_points(2.0),
                    labels=label_text,
                    show_labels=True,
                    draw_order=11.0,
                ),
                static=True,
            )
        rec.flush()
        rec.disconnect()


def _framing(image, T: np.ndarray, kept: dict[str, dict]) -> tuple:
    """What frames the views: ``(bounds, eye, plane_distance)``: the 2D views' pixel bounds on
    the strokes (None without strokes), the 3D eye on the extracted objects and the camera's
    image plane distance (m) from them (both None without any)."""
    all_uv = [
        np.asarray(uv, np.float64).reshape(-1, 2) for info in kept.values() for _, uv in info.get("strokes_uv", [])
    ]
    bounds = image_bounds(np.concatenate(all_uv), image.intrinsics, pad=0.6) if all_uv else None
    objects_cam = [
        np.asarray(info["extraction"].points_cam, np.float64).reshape(-1, 3)
        for info in kept.values()
        if info.get("extraction") is not None
    ]
    if not objects_cam:
        return bounds, None, None
    pts_w = np.concatenate(objects_cam) @ T[:3, :3].T + T[:3, 3]
    plane_distance = max(0.15 * float(np.linalg.norm(np.mean(np.concatenate(objects_cam), axis=0))), 0.05)
    return bounds, eye_on(pts_w, T[:3, 3]), plane_distance


def _log_image(rec, image, T: np.ndarray, plane_distance: float | None, cloud_cam: np.ndarray, bounds) -> None:
    """The world's up axis (when the image has a world pose), the camera at ``T`` (world from
    camera), its RGB and depth, and the observed cloud in the image's colours (denser in ``bounds``)."""
    if image.T_world_cam is not None:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    log_camera(rec, CAMERA, IMAGE, T, image.intrinsics, plane_distance)
    rec.log(RGB, rr.Image(image.rgb), static=True)
    rec.log(DEPTH, rr.DepthImage(image.depth_m, meter=1.0), static=True)
    pix = cloud_pixels(np.isfinite(cloud_cam[..., 2]), bounds, MAX_CLOUD_POINTS)
    pts, cols = cloud_cam.reshape(-1, 3)[pix], np.asarray(image.rgb).reshape(-1, 3)[pix]
    rec.log(CLOUD, rr.Points3D(pts, colors=cols, radii=0.0006), static=True)


def _log_strokes_2d(rec, sid: str, strokes: list) -> np.ndarray | None:
    """An annotation's strokes (list of (kind, (k, 2) px)) on the image, coloured by kind; returns
    where its label goes (6 px above the topmost stroke point), None without strokes."""
    if not strokes:
        return None
    uvs = [np.asarray(uv, np.float64).reshape(-1, 2) for _, uv in strokes]
    rec.log(
        f"{STROKES}/{sid}",
        rr.LineStrips2D(
            uvs,
            colors=[KIND_COLORS.get(k, [255, 255, 255]) for k, _ in strokes],
            radii=rr.Radius.ui_points(1.5),
            draw_order=10.0,
        ),
        static=True,
    )
    all_pts = np.concatenate(uvs)
    return all_pts[int(np.argmin(all_pts[:, 1]))] - [0.0, 6.0]


def _log_extraction(rec, base: str, ex, mesh_color: list[int], text: str, up_cam: np.ndarray) -> None:
    """One extracted object under ``base``: its strokes in 3D, its points by source, the completed
    cloud, the closed mesh (``mesh_color``, translucent) and its label ``text`` above it
    (``up_cam``: the world's up in the camera frame)."""
    strips = [p for s in ex.strokes for p in s.pieces if len(p) > 1]
    colors = [KIND_COLORS[s.kind] for s in ex.strokes for p in s.pieces if len(p) > 1]
    if strips:
        rec.log(f"{base}/strokes_3d", rr.LineStrips3D(strips, colors=colors, radii=0.0012), static=True)
    rec.log(f"{base}/segment", _points(ex.segment_cam, SOURCE_COLORS["segment"], 0.0005), static=True)
    rec.log(f"{base}/reflected", _points(ex.reflected_cam, SOURCE_COLORS["reflected"], 0.0005), static=True)
    rec.log(f"{base}/support", _points(ex.support_cam, SOURCE_COLORS["support"], 0.0005), static=True)
    rec.log(f"{base}/closure", _points(ex.closure_cam, SOURCE_COLORS["closure"], 0.0005), static=True)
    rec.log(f"{base}/completed", _points(ex.points_cam, SOURCE_COLORS["completed"], 0.0005), static=True)
    rec.log(
        f"{base}/mesh",
        rr.Mesh3D(vertex_positions=ex.mesh_vertices, triangle_indices=ex.mesh_faces, albedo_factor=mesh_color + [190]),
        static=True,
    )
    pts = np.asarray(ex.points_cam, np.float64).reshape(-1, 3)
    if len(pts):
        height = pts @ up_cam
        anchor = pts.mean(axis=0) + (height.max() - pts.mean(axis=0) @ up_cam + 0.01) * up_cam
        rec.log(
            f"{base}/label",
            rr.Points3D(
                anchor[None], colors=LABEL_COLOR, radii=rr.Radius.ui_points(2.5), labels=[text], show_labels=True
            ),
            static=True,
        )
