"""Evaluation-only labels of a dataset: hand-drawn 2D boxes and stated support relations.

The estimator never reads these; ``plausible evaluate`` does.

- ``<split>/<scene:06d>/boxes2d_eval_only.json``: ``{"<im_id>": [{"obj_id": int, "bbox_xyxy":
  [x0, y0, x1, y1]}, ...]}``, the first and last pixel column and row (inclusive) of each
  listed object's visible part; other keys (a ``"convention"`` note) are ignored.
- ``dataset_info.json``'s ``relations``: ``[{"obj_id": int, "on": [int, ...]}]``, what each
  object rests on, 0 for the table (FORMATS.md's ``supported_by`` convention); every image of
  the dataset is checked against them. Missing or empty: nothing to check.
"""

from __future__ import annotations

import os
from pathlib import Path

from plausible.datasets.bop_io import DatasetError, _read_json

BOXES2D_FILE = "boxes2d_eval_only.json"


def _box(path: Path, where: str, value) -> tuple[int, int, int, int]:
    ok = isinstance(value, list) and len(value) == 4 and all(isinstance(v, (int, float)) for v in value)
    if not ok or not (value[0] <= value[2] and value[1] <= value[3]):
        raise DatasetError(f"{path}: {where} bbox_xyxy must be [x0, y0, x1, y1] with x0 <= x1 and y0 <= y1")
    return tuple(int(round(v)) for v in value)


def _image_boxes(path: Path, key: str, items) -> list[tuple[int, tuple[int, int, int, int]]]:
    if not isinstance(items, list):
        raise DatasetError(f"{path}: image {key} must hold a list of boxes")
    boxes = []
    for i, item in enumerate(items):
        if not isinstance(item, dict) or not isinstance(item.get("obj_id"), int) or "bbox_xyxy" not in item:
            raise DatasetError(f"{path}: image {key} box {i} needs an integer obj_id and a bbox_xyxy")
        boxes.append((item["obj_id"], _box(path, f"image {key} box {i}", item["bbox_xyxy"])))
    return boxes


def load_boxes2d(path: str | os.PathLike) -> dict[int, list[tuple[int, tuple[int, int, int, int]]]]:
    """Read a scene's ``boxes2d_eval_only.json``: ``{im_id: [(obj_id, (x0, y0, x1, y1)), ...]}``.

    Raises DatasetError naming the file when it is not such a map."""
    path = Path(path)
    raw = _read_json(path)
    if not isinstance(raw, dict):
        raise DatasetError(f'{path}: expected {{"<im_id>": [{{"obj_id", "bbox_xyxy"}}, ...]}}')
    # keys other than image ids are notes (the file's "convention")
    return {int(k): _image_boxes(path, k, v) for k, v in raw.items() if k.isdigit()}


def scene_boxes2d(split_dir: str | os.PathLike, scene_id: int) -> dict | None:
    """The labelled boxes of scene ``scene_id`` (:func:`load_boxes2d`), None when it has no such file."""
    path = Path(split_dir) / f"{scene_id:06d}" / BOXES2D_FILE
    return load_boxes2d(path) if path.is_file() else None


def load_relations(info_path: str | os.PathLike) -> list[dict]:
    """``dataset_info.json``'s ``relations`` as ``[{"obj_id": int, "on": [int, ...]}]`` (``[]`` when the
    file or the key is missing). Raises DatasetError naming the file when they are malformed."""
    path = Path(info_path)
    if not path.is_file():
        return []
    raw = _read_json(path)
    rels = raw.get("relations", []) if isinstance(raw, dict) else []
    if not isinstance(rels, list):
        raise DatasetError(f'{path}: relations must be a list of {{"obj_id": int, "on": [int, ...]}}')
    out = []
    for i, rel in enumerate(rels):
        on = rel.get("on") if isinstance(rel, dict) else None
        if (
            not isinstance(rel, dict)
            or not isinstance(rel.get("obj_id"), int)
            or not isinstance(on, list)
            or not on
            or not all(isinstance(s, int) for s in on)
        ):
            raise DatasetError(f'{path}: relations[{i}] must be {{"obj_id": int, "on": [int, ...]}} (0: the table)')
        out.append({"obj_id": rel["obj_id"], "on": list(on)})
    return out
