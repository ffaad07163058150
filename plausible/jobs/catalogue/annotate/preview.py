"""The page's "extract": one annotation through the catalogue job's own worker, and its mesh rendered.

:class:`Preview` builds the work item with :func:`plausible.jobs.catalogue.job.collect_items` from
the stroke file as it would be saved (same annotation index, hence the same random stream) and
runs :meth:`plausible.jobs.catalogue.worker.CatalogueWorker.process` with the job's default
configuration and seed, writing into a private preview folder. The mesh it wrote is rendered
with the project's pyrender :class:`plausible.workers.rendering.Renderer` from three viewpoints.
Everything runs on one thread (the EGL context is bound to it).
"""

from __future__ import annotations

import base64
import io
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from plausible.datasets import catalogue_io, strokes_io
from plausible.datasets.bop_io import MM_PER_M
from plausible.jobs.catalogue.job import collect_items
from plausible.jobs.catalogue.worker import CatalogueWorker
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.pipeline.geometry import camera
from plausible.pipeline.types import ImageKey
from plausible.schemas import catalogue as S

VIEW_PX = 320  # side of each square render (px)
VIEW_FOV_DEG = 35.0
MAX_POINTS_SHOWN = 6000  # selected points sent to the page (a random subset beyond)
MESH_RGB = (0.35, 0.62, 0.92)


class _OneStrokeFile:
    """What :func:`collect_items` reads from a dataset: here, one stroke file."""

    def __init__(self, path: Path):
        self._path = path

    def stroke_files(self) -> list[Path]:
        return [self._path]


def look_at(eye: np.ndarray, target: np.ndarray, down: np.ndarray) -> np.ndarray:
    """(4, 4) pose ``T_frame_cam`` of an OpenCV camera (x right, y down, z forward) at ``eye`` (m) looking
    at ``target``, with ``down`` (a direction) pointing down the image as far as it can."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(down, z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0]), z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def view_poses(vertices_cam: np.ndarray, n_table_cam: np.ndarray) -> dict[str, np.ndarray]:
    """Three camera poses framing the mesh: as the annotator saw it, from the side (a quarter turn
    about the table normal) and from above.

    Parameters
    ----------
    vertices_cam : (k, 3) float64
        The mesh in the annotated camera's frame (m).
    n_table_cam : (3,) float64
        The table's upward normal in that frame.

    Returns
    -------
    dict of name -> (4, 4) float64
        ``T_cam_view`` poses of OpenCV cameras in the annotated camera's frame.
    """
    lo, hi = vertices_cam.min(axis=0), vertices_cam.max(axis=0)
    c = (lo + hi) / 2
    r = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    dist = 1.15 * r / np.sin(np.radians(VIEW_FOV_DEG) / 2)
    up = n_table_cam / np.linalg.norm(n_table_cam)
    front = -c / np.linalg.norm(c)  # toward the annotated camera
    side = np.cross(up, front)
    side = side / max(np.linalg.norm(side), 1e-9)
    return {
        "camera": look_at(c + dist * front, c, -up),
        "side": look_at(c + dist * side, c, -up),
        "top": look_at(c + dist * up, c, front),  # the side facing the annotated camera at the bottom
    }


def png_data_url(rgb: np.ndarray) -> str:
    """``data:image/png;base64,...`` of an (h, w, 3|4) uint8 image."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


class Preview:
    """Extraction and renders for the page, on one background thread.

    Parameters
    ----------
    dataset_root : str
    split : str
    seed : int
        The catalogue run's seed the preview reproduces (``make run-catalogue``'s default 0).
    config : CatalogueConfig
        The catalogue configuration (the job's default).
    """

    def __init__(self, dataset_root: str, split: str, seed: int = 0, config: CatalogueConfig = CatalogueConfig()):
        self.tmp = Path(tempfile.mkdtemp(prefix="plausible-preview-"))
        self.worker = CatalogueWorker(dataset_root, split, str(self.tmp), config.to_dict(), seed, False)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="preview")
        self._renderer = None

    def close(self) -> None:
        """Stop the thread, release the EGL context and remove the preview folder."""
        self._pool.submit(self._close_renderer).result()
        self._pool.shutdown()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def extract(self, sf: strokes_io.StrokeFile, index: int) -> dict:
        """Extract annotation ``index`` of the stroke file ``sf`` (as validated for saving); see :meth:`_extract`."""
        return self._pool.submit(self._extract, sf, index).result()

    def item(self, sf: strokes_io.StrokeFile, index: int) -> dict:
        """The catalogue job's work item for annotation ``index`` of ``sf``, built by the job's own
        :func:`collect_items` from the file as :func:`strokes_io.save_strokes` writes it."""
        path = strokes_io.strokes_path(self.tmp / "items", sf.scene_id, sf.im_id)
        strokes_io.save_strokes(path, sf)
        items, unreadable = collect_items(_OneStrokeFile(path))
        if unreadable:
            raise ValueError(unreadable[0]["problem"])
        return items[index]

    def _extract(self, sf: strokes_io.StrokeFile, index: int) -> dict:
        """The catalogue row's summary, and for a success the selected points (pixels), the three
        renders (PNG data URLs) and the mesh file's path in the preview folder."""
        it = self.item(sf, index)
        row = self.worker.process(it)
        out = {
            "annotation_id": row[S.ANNOTATION_ID],
            "status": row[S.STATUS],
            "failure": row[S.FAILURE],
            "reason": row[S.REASON],
            "wall_time_s": round(float(row[S.WALL_TIME_S]), 3),
        }
        if row[S.STATUS] != S.STATUS_OK:
            return out
        cat = catalogue_io.catalogue_dir(self.tmp)
        mesh = catalogue_io.load_mesh(cat / row[S.MESH_PATH])
        cloud = catalogue_io.load_points(cat / row[S.POINTS_PATH])
        out.update(summary(row))
        out["mesh_path"] = str(cat / row[S.MESH_PATH])
        out["points_uv"] = self._selected_uv(ImageKey(sf.scene_id, sf.im_id), cloud)
        n_table = np.asarray(row[S.SUPPORT_PLANE][:3], np.float64)
        out["views"] = self._render(mesh, n_table)
        return out

    def _selected_uv(self, key: ImageKey, cloud) -> list:
        """The observed (selected) points of the completed cloud projected to pixels, rounded to 0.1 px."""
        intr = self.worker.dataset.load_image(key, require_targets=False).intrinsics
        pts = cloud.points_m if cloud.source is None else cloud.points_m[cloud.source == 0]
        if len(pts) > MAX_POINTS_SHOWN:
            pts = pts[np.random.default_rng(0).choice(len(pts), MAX_POINTS_SHOWN, replace=False)]
        return np.round(camera.project(pts, intr), 1).tolist()

    def _render(self, mesh, n_table_cam: np.ndarray) -> dict[str, str]:
        from plausible.workers.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(VIEW_PX, VIEW_PX)
        f = VIEW_PX / 2 / np.tan(np.radians(VIEW_FOV_DEG) / 2)
        intr = camera.Intrinsics(f, f, (VIEW_PX - 1) / 2, (VIEW_PX - 1) / 2, VIEW_PX, VIEW_PX)
        views = {}
        for name, T in view_poses(np.asarray(mesh.vertices), n_table_cam).items():
            scene = self._renderer.make_scene([mesh], intr, T, with_table=False, colors=[MESH_RGB])
            rgb, depth = self._renderer.render_rgbd(scene, np.eye(4)[None])
            rgb = np.where((depth > 0)[..., None], rgb, np.uint8(245))
            views[name] = png_data_url(rgb.astype(np.uint8))
        return views


def summary(row: dict) -> dict:
    """What the page shows of an ok catalogue row: size (mm), volume (cm^3), mass, planes, mesh."""
    return {
        "bbox_size_mm": [round(x, 1) for x in row[S.BBOX_SIZE_MM]],
        "obb_size_mm": [round(x, 1) for x in row[S.OBB_SIZE_MM]],
        "volume_cm3": round(row[S.VOLUME_MM3] / 1e3, 2),
        "mass_kg": round(row[S.MASS_KG], 4),
        "mesh_method": row[S.MESH_METHOD],
        "watertight": bool(row[S.WATERTIGHT]),
        "n_vertices": row[S.N_VERTICES],
        "n_faces": row[S.N_FACES],
        "n_points": row[S.N_POINTS],
        "planes": [
            {
                "normal": [round(x, 3) for x in p["normal"]],
                "offset_mm": round(p["offset_mm"], 1),
                "straight": bool(p["straight"]),
            }
            for p in row[S.SYMMETRY_PLANES]
        ],
        "n_planes_rejected": row[S.N_PLANES_REJECTED],
        "warnings": list(row[S.WARNINGS]),
        "centroid_mm": [round(x, 1) for x in row[S.CENTROID_MM]],
        "mm_per_m": MM_PER_M,
    }
