"""Reader and writer of stroke annotations: ``strokes/<scene_id:06d>/<im_id:06d>.json`` (FORMATS.md).

Strokes are in pixels on disk and in memory (no unit conversion). The reader checks the
structure and reports every problem with the file and the place in it; a problem confined to
one annotation (a bad stroke kind, a point that is not two numbers) makes that annotation an
:class:`AnnotationProblem` and leaves the others usable, so that a job can record it as a
failure row and go on. Whether an annotation *can* be processed (it has a geometric stroke,
its strokes lie on the image) is decided later, by the pipeline.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plausible.datasets import atomic
from plausible.datasets.bop_io import DatasetError

STROKE_KINDS = ("geometric", "symmetry")
MIN_GEOMETRIC_POINTS = 3  # an annotation's longest geometric stroke has at least this many points
TOO_SHORT = "strokes_too_short"  # the problem code of an annotation whose geometric strokes are shorter
_ID_RE = re.compile(r"^[A-Za-z0-9_.-]+$")  # annotation ids name output files


@dataclass(frozen=True)
class Stroke:
    """One stroke: ``kind`` in ``STROKE_KINDS``, ``points_uv`` (k, 2) float64 pixels in drawing order."""

    kind: str
    points_uv: np.ndarray


@dataclass(frozen=True)
class Annotation:
    """One annotated object of an image."""

    annotation_id: str
    strokes: tuple
    obj_id: int | None = None

    @property
    def n_geometric(self) -> int:
        """Number of geometric strokes."""
        return sum(s.kind == "geometric" for s in self.strokes)

    @property
    def n_symmetry(self) -> int:
        """Number of symmetry strokes."""
        return sum(s.kind == "symmetry" for s in self.strokes)


@dataclass(frozen=True)
class AnnotationProblem:
    """An annotation the reader could not accept; ``annotation_id`` is a stand-in when absent.
    ``code``: ``bad_annotation`` (malformed) or ``strokes_too_short`` (no geometric stroke of
    ``MIN_GEOMETRIC_POINTS`` points: a dot or a segment outlines nothing; the message starts
    with the code)."""

    annotation_id: str
    message: str
    obj_id: int | None = None
    code: str = "bad_annotation"


class StrokeTooShort(ValueError):
    """An annotation whose geometric strokes all have fewer than :data:`MIN_GEOMETRIC_POINTS` points."""


@dataclass(frozen=True)
class StrokeFile:
    """The annotations of one image."""

    scene_id: int
    im_id: int
    annotations: tuple = ()
    problems: tuple = field(default_factory=tuple)


def strokes_path(root: str | os.PathLike, scene_id: int, im_id: int) -> Path:
    """``DATASET/strokes/<scene_id:06d>/<im_id:06d>.json``."""
    return Path(root) / "strokes" / f"{scene_id:06d}" / f"{im_id:06d}.json"


def _parse_points(where: str, pts) -> np.ndarray:
    if not isinstance(pts, list):
        raise ValueError(f"{where}.points must be a list of [u, v] pairs")
    arr = np.full((len(pts), 2), np.nan)
    for j, p in enumerate(pts):
        if (
            not isinstance(p, (list, tuple))
            or len(p) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)
        ):
            raise ValueError(f"{where}.points[{j}] must be two numbers [u, v], got {json.dumps(p)[:40]}")
        arr[j] = p
    if not np.all(np.isfinite(arr)):
        j = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise ValueError(f"{where}.points[{j}] is not finite")
    return arr


def _parse_annotation(where: str, raw) -> Annotation:
    if not isinstance(raw, dict):
        raise ValueError(f"{where} must be an object")
    aid = raw.get("annotation_id")
    if not isinstance(aid, str) or not _ID_RE.match(aid):
        raise ValueError(f"{where}.annotation_id must be a non-empty string of letters, digits, '_', '-', '.'")
    obj_id = raw.get("obj_id")
    if obj_id is not None and (not isinstance(obj_id, int) or isinstance(obj_id, bool)):
        raise ValueError(f"{where}.obj_id must be an integer")
    strokes = raw.get("strokes")
    if not isinstance(strokes, list):
        raise ValueError(f"{where}.strokes must be a list")
    out = []
    for i, s in enumerate(strokes):
        sw = f"{where}.strokes[{i}]"
        if not isinstance(s, dict):
            raise ValueError(f"{sw} must be an object")
        kind = s.get("kind")
        if kind not in STROKE_KINDS:
            raise ValueError(f"{sw}.kind must be one of {list(STROKE_KINDS)}, got {kind!r}")
        out.append(Stroke(kind, _parse_points(sw, s.get("points"))))
    lengths = [len(s.points_uv) for s in out if s.kind == "geometric"]
    if lengths and max(lengths) < MIN_GEOMETRIC_POINTS:
        raise StrokeTooShort(
            f"{TOO_SHORT}: {where}'s geometric strokes have {', '.join(map(str, lengths))} point(s); "
            f"one needs at least {MIN_GEOMETRIC_POINTS}"
        )
    return Annotation(aid, tuple(out), obj_id)


def load_strokes(path: str | os.PathLike, strict: bool = False) -> StrokeFile:
    """Read one image's stroke file.

    Parameters
    ----------
    path : path
        ``strokes/<scene_id:06d>/<im_id:06d>.json``.
    strict : bool
        Raise on a bad annotation instead of returning it as an :class:`AnnotationProblem`.

    Raises
    ------
    DatasetError
        The file is missing, not JSON, not the top-level structure, its ids disagree with its
        path, or (with ``strict``) an annotation is malformed. Messages name the file and the
        place in it.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        raw = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}: expected an object with scene_id, im_id and annotations")
    try:
        scene_id, im_id = raw["scene_id"], raw["im_id"]
    except KeyError as e:
        raise DatasetError(f"{path}: missing {e}") from e
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in (scene_id, im_id)):
        raise DatasetError(f"{path}: scene_id and im_id must be integers")
    if path.stem.isdigit() and path.parent.name.isdigit():
        if (int(path.parent.name), int(path.stem)) != (scene_id, im_id):
            raise DatasetError(
                f"{path}: holds scene_id {scene_id}, im_id {im_id} but its path says "
                f"scene {int(path.parent.name)}, image {int(path.stem)}"
            )
    anns = raw.get("annotations")
    if not isinstance(anns, list):
        raise DatasetError(f"{path}: 'annotations' must be a list")
    good, bad, seen = [], [], set()
    for i, a in enumerate(anns):
        where = f"annotations[{i}]"
        try:
            ann = _parse_annotation(where, a)
            if ann.annotation_id in seen:
                raise ValueError(f"{where}.annotation_id {ann.annotation_id!r} repeats an earlier one")
            seen.add(ann.annotation_id)
            good.append(ann)
        except ValueError as e:
            if strict:
                raise DatasetError(f"{path}: {e}") from e
            aid = a.get("annotation_id") if isinstance(a, dict) else None
            if not isinstance(aid, str) or not _ID_RE.match(aid) or aid in seen:
                aid = f"{scene_id:06d}_{im_id:06d}_bad{i:02d}"
            seen.add(aid)
            oid = a.get("obj_id") if isinstance(a, dict) and isinstance(a.get("obj_id"), int) else None
            code = TOO_SHORT if isinstance(e, StrokeTooShort) else "bad_annotation"
            bad.append(AnnotationProblem(aid, f"{path}: {e}", oid, code))
    return StrokeFile(scene_id, im_id, tuple(good), tuple(bad))


def save_strokes(path: str | os.PathLike, strokes: StrokeFile) -> None:
    """Write one image's stroke file atomically (``problems`` are not written)."""
    anns = []
    for a in strokes.annotations:
        rec = {"annotation_id": a.annotation_id}
        if a.obj_id is not None:
            rec["obj_id"] = int(a.obj_id)
        rec["strokes"] = [
            {"kind": s.kind, "points": [[round(float(u), 2), round(float(v), 2)] for u, v in np.asarray(s.points_uv)]}
            for s in a.strokes
        ]
        anns.append(rec)
    atomic.write_json(
        path, {"scene_id": int(strokes.scene_id), "im_id": int(strokes.im_id), "annotations": anns}, indent=None
    )


def list_stroke_files(root: str | os.PathLike) -> list[Path]:
    """Every ``strokes/<6 digits>/<6 digits>.json`` of a dataset, sorted; empty if there is none."""
    base = Path(root) / "strokes"
    if not base.is_dir():
        return []
    out = []
    for sdir in sorted(base.iterdir()):
        if sdir.is_dir() and sdir.name.isdigit():
            out.extend(p for p in sorted(sdir.glob("*.json")) if p.stem.isdigit())
    return out
