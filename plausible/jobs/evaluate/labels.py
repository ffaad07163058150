"""The evaluation's checks against evaluation-only labels (:mod:`plausible.datasets.eval_labels_io`).

- **2D boxes**: in a scene with ``boxes2d_eval_only.json``, each estimated instance's model is
  rendered at its estimated pose, the nearest instance wins each pixel (the overlay's
  silhouettes, :func:`plausible.jobs.evaluate.overlay.instance_labels`), and the box around each
  instance's visible silhouette is compared with the labelled box of its ``obj_id``
  (:mod:`plausible.pipeline.evaluation.boxes2d`): IoU per instance, and per image the labelled
  objects on their box (IoU >= 0.5) and the lowest IoU.
- **Relations**: ``dataset_info.json``'s ``relations`` against each estimate row's
  ``supported_by`` (:mod:`plausible.pipeline.evaluation.relations`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from plausible.datasets import eval_labels_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate.overlay import instance_labels, trimesh_of
from plausible.pipeline.evaluation import boxes2d, relations
from plausible.pipeline.geometry.transforms import make_transform


class LabelChecks:
    """The 2D-box and relation checks of one dataset's images; renders (pyrender) only where a
    scene has labelled boxes. ``model_of(obj_id)`` gives the dataset's model (its model frame)."""

    def __init__(self, ds: Dataset, model_of: Callable):
        self.split_dir = ds.root / ds.split
        self.relations = eval_labels_io.load_relations(ds.root / "dataset_info.json")
        self.model_of = model_of
        self._boxes: dict[int, dict | None] = {}
        self._meshes: dict = {}
        self._renderer = None

    def boxes_of(self, scene_id: int) -> dict | None:
        """The scene's labelled boxes by im_id, None when it has none (read once)."""
        if scene_id not in self._boxes:
            self._boxes[scene_id] = eval_labels_io.scene_boxes2d(self.split_dir, scene_id)
        return self._boxes[scene_id]

    def silhouettes(self, rec, est: list[dict]) -> np.ndarray:
        """(h, w) int: the index into ``est`` (BOP CSV rows, camera frame) of the nearest estimate
        at each pixel of image ``rec``, -1 where none is."""
        from plausible.workers.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer()
        for e in est:
            if e["obj_id"] not in self._meshes:
                self._meshes[e["obj_id"]] = trimesh_of(self.model_of(e["obj_id"]))
        T = np.array([make_transform(np.asarray(e["R"]), np.asarray(e["t_m"])) for e in est])
        return instance_labels(self._renderer, [self._meshes[e["obj_id"]] for e in est], T, rec.intrinsics)

    def of_image(self, rec, est: list[dict], er: list[dict] | None) -> tuple[dict, list[dict]]:
        """The image row's figures (``labelled_boxes``, ``on_box``, ``box_iou_min`` where the image
        has labelled boxes; ``relations``, ``relations_stated``, ``relations_held`` where the
        dataset states relations) and the per-instance box rows (:func:`boxes2d.match_boxes`, with
        the image's ids)."""
        image, rows = {}, []
        labelled = (self.boxes_of(rec.key.scene_id) or {}).get(rec.key.im_id)
        if labelled is not None:
            found = boxes2d.silhouette_boxes(self.silhouettes(rec, est), len(est))
            matched = boxes2d.match_boxes([(e["obj_id"], b) for e, b in zip(est, found)], labelled)
            rows = [{"scene_id": rec.key.scene_id, "im_id": rec.key.im_id, **m} for m in matched]
            image.update(boxes2d.on_box_summary(matched))
        if self.relations:
            ok = [r for r in er or [] if r.get("status") == "ok" and r.get("present") is not False]
            held = relations.relations_held(self.relations, [(r["obj_id"], r.get("supported_by")) for r in ok])
            image.update(
                {"relations": held, "relations_stated": len(held), "relations_held": sum(h["held"] for h in held)}
            )
        return image, rows

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
