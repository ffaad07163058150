"""Where the page reads images and writes stroke files, and the checks on what it is sent.

Only the dataset's own image files are served (:func:`resolve_dataset_file`); stroke files are
validated by the project's reader (:func:`plausible.datasets.strokes_io.load_strokes`, strict)
before the writer (:func:`plausible.datasets.strokes_io.save_strokes`) puts them, atomically, in
``<strokes root>/strokes/<scene_id:06d>/<im_id:06d>.json``: the dataset itself, or a separate
OUT when the dataset is read-only or ``--out`` is given.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from plausible.datasets import bop_io, strokes_io
from plausible.datasets.bop_io import DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.pipeline.types import ImageKey

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")  # the only files served from the dataset
MAX_UPLOAD_BYTES = 2 * 1024 * 1024  # one image's stroke file; the generator's are ~20 kB


class UploadError(ValueError):
    """An upload that is refused: nothing was written; the message says why."""


class PathRefused(ValueError):
    """A requested file that is not one of the dataset's images."""


def is_writable_dir(path: Path) -> bool:
    """Whether a file can be created in ``path`` (or in its nearest existing parent): tried, not guessed
    from permission bits, so a read-only mount counts as read-only for root too."""
    path = Path(path)
    while not path.exists():
        path = path.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=".plausible-write-test.", dir=path)
    except OSError:
        return False
    os.close(fd)
    os.unlink(tmp)
    return True


def choose_strokes_root(dataset_dir: Path, out_dir: Path | None, dataset_writable: bool) -> Path:
    """The folder whose ``strokes/`` the page writes: ``out_dir`` if given, else the dataset when it is
    writable, else ``out/annotate/<dataset name>`` (relative to the working directory)."""
    if out_dir is not None:
        return Path(out_dir)
    if dataset_writable:
        return Path(dataset_dir)
    return Path("out") / "annotate" / Path(dataset_dir).resolve().name


def resolve_dataset_file(root: Path, relpath: str) -> Path:
    """The dataset's image file at ``relpath``, or :class:`PathRefused`.

    Refuses absolute paths, any ``..`` component, and symlinks that lead out of the dataset (the path is resolved
    before it is compared), anything but ``IMAGE_SUFFIXES`` and anything that is not a file.
    """
    if not relpath or "\x00" in relpath or relpath.startswith(("/", "\\")) or Path(relpath).is_absolute():
        raise PathRefused(f"{relpath!r}: not a path inside the dataset")
    if ".." in Path(relpath).parts or "\\" in relpath:
        raise PathRefused(f"{relpath!r}: '..' and backslashes are not allowed")
    base = Path(root).resolve()
    target = (base / relpath).resolve()
    if not target.is_relative_to(base):
        raise PathRefused(f"{relpath!r}: outside the dataset")
    if target.suffix.lower() not in IMAGE_SUFFIXES:
        raise PathRefused(f"{relpath!r}: only the dataset's images are served")
    if not target.is_file():
        raise PathRefused(f"{relpath!r}: no such image")
    return target


class AnnotationStore:
    """The dataset's images and their stroke files, read from the write root first, then the dataset.

    Parameters
    ----------
    dataset : StrokeDataset
    strokes_root : Path
        Where ``strokes/`` is written (the dataset's root, or OUT).
    """

    def __init__(self, dataset: StrokeDataset, strokes_root: Path):
        self.dataset = dataset
        self.root = Path(dataset.root)
        self.strokes_root = Path(strokes_root)

    def write_path(self, key: ImageKey) -> Path:
        """Where the image's stroke file is saved."""
        return strokes_io.strokes_path(self.strokes_root, key.scene_id, key.im_id)

    def read_path(self, key: ImageKey) -> Path | None:
        """The image's current stroke file: the saved one, else the dataset's, else None."""
        for root in (self.strokes_root, self.root):
            p = strokes_io.strokes_path(root, key.scene_id, key.im_id)
            if p.is_file():
                return p
        return None

    def rgb_relpath(self, key: ImageKey) -> str:
        """The image's colour file relative to the dataset root (png, else jpg)."""
        rel = Path(self.dataset.split) / f"{key.scene_id:06d}" / "rgb"
        for suffix in (".png", ".jpg"):
            if (self.root / rel / f"{key.im_id:06d}{suffix}").is_file():
                return str(rel / f"{key.im_id:06d}{suffix}")
        return str(rel / f"{key.im_id:06d}.png")

    def has_image(self, key: ImageKey) -> bool:
        """Whether the dataset has this image's depth."""
        return (self.dataset.scene_dir(key.scene_id) / "depth" / f"{key.im_id:06d}.png").is_file()

    def load(self, key: ImageKey) -> dict:
        """The image's annotations as the page edits them (FORMATS.md's structure), with the reader's
        complaints about entries it could not accept and where the file came from."""
        path = self.read_path(key)
        out = {"scene_id": key.scene_id, "im_id": key.im_id, "annotations": [], "problems": [], "source": None}
        if path is None:
            return out
        sf = strokes_io.load_strokes(path)
        out["source"] = (
            "out" if path.is_relative_to(self.strokes_root) and self.strokes_root != self.root else "dataset"
        )
        out["problems"] = [p.message for p in sf.problems]
        for a in sf.annotations:
            rec = {"annotation_id": a.annotation_id, "obj_id": a.obj_id}
            rec["strokes"] = [{"kind": s.kind, "points": s.points_uv.tolist()} for s in a.strokes]
            out["annotations"].append(rec)
        return out

    def images(self) -> list[dict]:
        """Every image of the dataset with its colour file and number of annotations."""
        out = []
        for key in self.dataset.image_keys():
            path, n = self.read_path(key), 0
            if path is not None:
                try:
                    n = len(strokes_io.load_strokes(path).annotations)
                except DatasetError:
                    n = -1  # unreadable: the page says so
            out.append({"scene_id": key.scene_id, "im_id": key.im_id, "rgb": self.rgb_relpath(key), "n": n})
        return out

    def other_ids(self, key: ImageKey) -> dict[str, str]:
        """annotation_id -> stroke file, over every image but ``key`` (saved files shadow the dataset's)."""
        files: dict[tuple, Path] = {}
        for root in (self.root, self.strokes_root):
            for p in strokes_io.list_stroke_files(root):
                files[(p.parent.name, p.stem)] = p
        ids = {}
        for (s, i), p in files.items():
            if (int(s), int(i)) == (key.scene_id, key.im_id):
                continue
            try:
                ids.update({a.annotation_id: str(p) for a in strokes_io.load_strokes(p).annotations})
            except DatasetError:
                continue
        return ids

    def save(self, key: ImageKey, body: bytes) -> strokes_io.StrokeFile:
        """Validate an uploaded stroke file and write it atomically; :class:`UploadError` writes nothing."""
        sf = parse_upload(key, body)
        if not self.has_image(key):
            raise UploadError(f"scene {key.scene_id} image {key.im_id}: not an image of the dataset")
        clash = self.other_ids(key)
        for a in sf.annotations:
            if a.annotation_id in clash:
                raise UploadError(f"annotation_id {a.annotation_id!r} is already used in {clash[a.annotation_id]}")
        strokes_io.save_strokes(self.write_path(key), sf)
        return sf


def parse_upload(key: ImageKey, body: bytes) -> strokes_io.StrokeFile:
    """An uploaded stroke file checked by the project's reader, as it will be read from disk.

    The upload goes through :func:`strokes_io.save_strokes` and :func:`strokes_io.load_strokes`
    (strict) in a temporary folder, so the annotations returned carry exactly the coordinates
    (rounded to 0.01 px) that the catalogue job will read from the saved file.

    Raises
    ------
    UploadError
        Too large, not JSON, ids that disagree with the image, a malformed annotation (the
        reader's message, naming the place), or an annotation without a geometric stroke.
    """
    if len(body) > MAX_UPLOAD_BYTES:
        raise UploadError(f"upload of {len(body)} bytes is over the limit of {MAX_UPLOAD_BYTES} bytes")
    try:
        raw = json.loads(body)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise UploadError(f"upload is not valid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise UploadError("upload must be an object with scene_id, im_id and annotations")
    if (raw.get("scene_id"), raw.get("im_id")) != (key.scene_id, key.im_id):
        raise UploadError(
            f"upload holds scene_id {raw.get('scene_id')!r}, im_id {raw.get('im_id')!r} but was sent for "
            f"scene {key.scene_id} image {key.im_id}"
        )
    with tempfile.TemporaryDirectory(prefix="plausible-upload-") as tmp:
        path = strokes_io.strokes_path(tmp, key.scene_id, key.im_id)
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(raw))
        try:
            sf = strokes_io.load_strokes(path, strict=True)
            strokes_io.save_strokes(path, sf)  # the writer's rounding, then read back as the job will
            sf = strokes_io.load_strokes(path, strict=True)
        except DatasetError as e:
            raise UploadError(str(e).replace(str(path), "upload")) from e
    for i, a in enumerate(sf.annotations):
        if a.n_geometric == 0:
            raise UploadError(f"upload: annotations[{i}] ({a.annotation_id}) has no geometric stroke")
        for j, s in enumerate(a.strokes):
            if len(s.points_uv) < 2:
                raise UploadError(f"upload: annotations[{i}].strokes[{j}] has fewer than 2 points")
    return sf


def depth_of(dataset: StrokeDataset, key: ImageKey):
    """An image's depth (h, w) float32 metres, 0 = no reading."""
    cams = bop_io.load_scene_camera(dataset.scene_dir(key.scene_id) / "scene_camera.json")
    if key.im_id not in cams:
        raise DatasetError(f"{dataset.scene_dir(key.scene_id)}: no camera for image {key.im_id}")
    path = dataset.scene_dir(key.scene_id) / "depth" / f"{key.im_id:06d}.png"
    return bop_io.load_depth(path, cams[key.im_id].depth_scale)
