"""One catalogue worker: extracts annotated objects end to end and writes their files.

A plain class (the job wraps it in ``ray.remote``): it owns the dataset reader and a small
cache of the last loaded image, calls :func:`plausible.pipeline.catalogue.extraction.extract_object`, writes
the points and mesh PLYs atomically and returns the annotation's catalogue row. It keeps what
the image's Rerun recording needs until :meth:`record` writes it.
"""

from __future__ import annotations

import time
import traceback

import numpy as np

from plausible.datasets import catalogue_io
from plausible.datasets.bop_io import MM_PER_M, DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.pipeline import seeding, support_plane
from plausible.pipeline.catalogue.config import CatalogueConfig
from plausible.pipeline.catalogue.extraction import ExtractionError, extract_object
from plausible.pipeline.catalogue.fused import OtherView
from plausible.pipeline.geometry import mesh
from plausible.pipeline.types import ImageKey
from plausible.schemas import catalogue as S


def annotation_fields(item: dict, strokes: list) -> dict:
    """The fields every catalogue row of an annotation has: what it is, and its strokes by kind
    (``strokes``: ``(kind, points)`` pairs)."""
    return {
        S.ANNOTATION_ID: item["annotation_id"],
        S.SCENE_ID: item["scene_id"],
        S.IM_ID: item["im_id"],
        S.OBJ_ID: item.get("obj_id"),
        S.N_GEOMETRIC: sum(k == "geometric" for k, _ in strokes),
        S.N_SYMMETRY: sum(k == "symmetry" for k, _ in strokes),
    }


def failure_row(item: dict, code: str, reason: str, digest: str, seed: int, wall_s: float = 0.0) -> dict:
    """The catalogue row of an annotation that failed."""
    return {
        **annotation_fields(item, item.get("strokes") or []),
        S.STATUS: S.STATUS_FAILED,
        S.FAILURE: code,
        S.REASON: reason,
        S.WARNINGS: [],
        S.WALL_TIME_S: float(wall_s),
        S.CONFIG_DIGEST: digest,
        S.SEED: int(seed),
    }


class CatalogueWorker:
    """Processes annotations of one dataset into ``OUT/catalogue``.

    Parameters
    ----------
    dataset_root : str
    split : str
    out_dir : str
        The job's OUT directory.
    config : dict
        ``CatalogueConfig.to_dict()``.
    seed : int
        The run's seed.
    keep_for_recording : bool
        Keep what each annotation's recording shows until :meth:`record` (False: keep nothing).
    """

    def __init__(
        self, dataset_root: str, split: str, out_dir: str, config: dict, seed: int, keep_for_recording: bool = True
    ):
        self.dataset = StrokeDataset(dataset_root, split)
        self.out = catalogue_io.catalogue_dir(out_dir)
        self.out_dir = out_dir
        self.cfg = CatalogueConfig.from_dict(config)
        self.digest = self.cfg.digest()
        self.seed = int(seed)
        self._image = None  # (ImageKey, StrokeImage, cloud) of the last image
        self._fused = None  # (fused points (f, 3) m or None, views, other views) of the last image, once asked for
        self._kept: dict[str, dict] = {}  # annotation_id -> what the recording shows
        self.keep = bool(keep_for_recording)

    def _load(self, key: ImageKey):
        if self._image is None or self._image[0] != key:
            im = self.dataset.load_stroke_image(key)
            im = support_plane.resolve_world_frame(im, seeding.image_rng(self.seed, key.scene_id, key.im_id))
            self._image = (key, im, im.organized_cloud())
            self._fused = None
        return self._image[1], self._image[2]

    def _fused_surface(self, key: ImageKey, im):
        """The scene's surface fused from the scene's posed images (up to ``fusion.views`` of them, the
        annotated one first; 0: all), in the annotated camera's frame: ``(points (f, 3) m or None, views
        used, the other views (fused.OtherView) for carving)``; no points when only one view is there (or
        the annotated image has no known pose)."""
        fc = self.cfg.fusion
        if fc.views == 1 or im.plane_estimated or im.T_world_cam is None:
            return None, 1, ()
        if self._fused is None:
            from plausible.workers.fusion import fuse_views

            others = [i for i in self.dataset.posed_views(key.scene_id) if i != key.im_id]
            others = others if fc.views == 0 else others[: fc.views - 1]
            records = [im] + [self.dataset.load_image(ImageKey(key.scene_id, i), require_targets=False) for i in others]
            if len(records) < 2:
                self._fused = (None, 1, ())
            else:
                surface = fuse_views(
                    [r.depth_m for r in records],
                    [r.intrinsics for r in records],
                    [np.linalg.inv(r.T_world_cam) for r in records],
                    im.T_world_cam,
                    fc.voxel_m,
                    fc.sdf_trunc_m,
                    fc.max_depth_m,
                    fc.min_height_m,
                )
                others = tuple(
                    OtherView(r.depth_m, r.intrinsics, np.linalg.inv(r.T_world_cam) @ im.T_world_cam)
                    for r in records[1:]
                )
                self._fused = (surface.points_cam, surface.views, others)
        return self._fused

    def where(self) -> tuple[int, str]:
        """``(process id, Ray node id)`` of the actor (its ping in the job's actor pool)."""
        import os

        import ray

        return os.getpid(), ray.get_runtime_context().get_node_id()

    def process(self, item: dict) -> dict:
        """Extract one annotation and write its PLYs; return its catalogue row (never raises).

        ``item``: ``annotation_id``, ``scene_id``, ``im_id``, ``obj_id``, ``index`` (position in
        its stroke file), ``strokes`` (list of (kind, [[u, v], ...])) and ``problem`` (a reader
        message, or None).
        """
        t0 = time.perf_counter()
        aid = item["annotation_id"]
        failed, shown = self._extract(item, t0)
        if self.keep and shown:
            self._kept[aid] = {k: v for k, v in shown.items() if k != "views"}
        if failed is not None:
            return failed
        ex = shown["extraction"]
        pts_rel, mesh_rel = catalogue_io.points_relpath(aid), catalogue_io.mesh_relpath(aid)
        catalogue_io.save_points(self.out / pts_rel, ex.points_cam, ex.normals_cam, source=ex.points_source)
        catalogue_io.save_mesh(self.out / mesh_rel, ex.mesh_vertices, ex.mesh_faces)
        return self._ok_row(item, shown, pts_rel, mesh_rel, t0)

    def _extract(self, item: dict, t0: float) -> tuple[dict | None, dict]:
        """``(failure row or None, what the recording shows)``: ``strokes_uv`` with ``extraction``
        and ``views`` (the images fused) when it worked, or with ``failure`` when the extraction
        refused the strokes; nothing for the other failures. Writes nothing."""
        if item.get("problem"):
            code = item.get("problem_code") or "bad_annotation"
            return failure_row(item, code, item["problem"], self.digest, self.seed), {}
        key = ImageKey(item["scene_id"], item["im_id"])
        try:
            im, cloud = self._load(key)
            fused_cam, n_views, others = self._fused_surface(key, im)
        except (DatasetError, ValueError) as e:
            return failure_row(item, "bad_image", str(e), self.digest, self.seed, time.perf_counter() - t0), {}
        strokes = [(k, np.asarray(p, np.float64).reshape(-1, 2)) for k, p in item["strokes"]]
        rng = seeding.annotation_rng(self.seed, key.scene_id, key.im_id, item.get("index", 0))
        n, d = im.support_plane_cam
        try:
            ex = extract_object(strokes, cloud, im.intrinsics, n, d, self.cfg, rng, fused_cam=fused_cam, views=others)
        except ExtractionError as e:
            row = failure_row(item, e.code, str(e), self.digest, self.seed, time.perf_counter() - t0)
            return row, {"strokes_uv": strokes, "failure": f"{e.code}: {e}"}
        except Exception as e:  # a bug: recorded, the job goes on
            msg = f"{type(e).__name__}: {e} ({traceback.format_exc(limit=-1).strip().splitlines()[0]})"
            return failure_row(item, "error", msg, self.digest, self.seed, time.perf_counter() - t0), {}
        return None, {"strokes_uv": strokes, "extraction": ex, "views": n_views}

    def _ok_row(self, item: dict, shown: dict, pts_rel: str, mesh_rel: str, t0: float) -> dict:
        """The catalogue row of an extracted annotation (lengths mm, mass kg)."""
        ex, strokes, p, mm = shown["extraction"], shown["strokes_uv"], shown["extraction"].properties, MM_PER_M
        return {
            **annotation_fields(item, strokes),
            S.STATUS: S.STATUS_OK,
            S.FAILURE: None,
            S.REASON: None,
            S.N_SEGMENT: len(ex.segment_cam),
            S.N_REFLECTED: len(ex.reflected_cam),
            S.N_SUPPORT: len(ex.support_cam),
            S.N_POINTS: len(ex.points_cam),
            S.POINTS_PATH: pts_rel,
            S.MESH_PATH: mesh_rel,
            S.MESH_METHOD: ex.mesh_method,
            S.WATERTIGHT: bool(mesh.is_watertight(ex.mesh_faces)),
            S.N_VERTICES: len(ex.mesh_vertices),
            S.N_FACES: len(ex.mesh_faces),
            S.BBOX_MIN_MM: (p.bbox_min_m * mm).tolist(),
            S.BBOX_SIZE_MM: (p.bbox_size_m * mm).tolist(),
            S.OBB_SIZE_MM: (p.obb_size_m * mm).tolist(),
            S.VOLUME_MM3: p.volume_m3 * mm**3,
            S.CENTROID_MM: (p.centroid_m * mm).tolist(),
            S.PRINCIPAL_AXES: p.principal_axes.reshape(-1).tolist(),
            S.PRINCIPAL_MOMENTS: p.principal_moments_kg_m2.tolist(),
            S.MASS_KG: p.mass_kg,
            S.DENSITY: self.cfg.mesh.density_kg_m3,
            S.SYMMETRY_PLANES: [
                {"normal": pl.normal.tolist(), "offset_mm": pl.d * mm, "straight": pl.straight} for pl in ex.planes
            ],
            S.N_PLANES_REJECTED: sum(k == "symmetry" for k, _ in strokes) - len(ex.planes),
            S.SUPPORT_PLANE: ex.support_plane[0].tolist() + [ex.support_plane[1] * mm],
            S.VIEWS: shown["views"],
            S.FUSED_POINTS: int(ex.fused_points),
            S.WARNINGS: list(ex.warnings),
            S.WALL_TIME_S: time.perf_counter() - t0,
            S.CONFIG_DIGEST: self.digest,
            S.SEED: self.seed,
        }

    def record(self, scene_id: int, im_id: int, *rows: dict, items: list[dict] | None = None) -> str | None:
        """Write the image's Rerun recording from what :meth:`process` kept (``rows``: the image's
        catalogue rows); returns its path, or None when the image cannot be read.

        ``items``: the rows' work items. An annotation this worker did not process (its actor died,
        it went to another) is extracted again from its item to be shown, writing nothing; it is
        shown only when that gives its row's outcome again.
        """
        from plausible.jobs.catalogue import recording as catalogue_recording

        key = ImageKey(scene_id, im_id)
        try:
            im, cloud = self._load(key)
        except (DatasetError, ValueError):
            return None
        kept = {r[S.ANNOTATION_ID]: self._kept.pop(r[S.ANNOTATION_ID], None) for r in rows}
        by_id = {it["annotation_id"]: it for it in items or []}
        for r in rows:
            aid = r[S.ANNOTATION_ID]
            if kept[aid] is None:
                kept[aid] = self._shown_again(by_id[aid], r) if aid in by_id else {}
        path = catalogue_io.recording_path(self.out_dir, scene_id, im_id)
        catalogue_recording.write_image_recording(path, key, im, cloud, rows, kept)
        return str(path)

    def _shown_again(self, item: dict, row: dict) -> dict:
        """What the recording shows of an annotation processed elsewhere: extracted again ({} when
        the outcome is not the row's: the row failed for a reason the strokes do not give)."""
        failed, shown = self._extract(item, time.perf_counter())
        same = row[S.STATUS] == S.STATUS_OK if failed is None else row[S.FAILURE] == failed[S.FAILURE]
        return {k: v for k, v in shown.items() if k != "views"} if same else {}
