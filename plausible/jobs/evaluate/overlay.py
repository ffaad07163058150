"""The picture a person checks: each estimate's silhouette, in its own colour, over the image.

    plausible overlay --dataset DATASET --out OUT [--split test] [--images 1_0,2_0]

For every image of ``OUT/estimates/`` with an RGB image (the depth, coloured, when there is
none): each estimated instance's model is rendered at its estimated pose (pyrender, the
image's intrinsics, the camera frame), the nearest instance wins each pixel, and its silhouette
is tinted and outlined in its colour; the ground truth's outlines, when the dataset has
``scene_gt.json``, are drawn thin and white. A legend names each instance (``obj_id``, the
model's name from ``dataset_info.json`` where it gives one) and what it rests on
(``supported_by``). Writes ``OUT/overlays/<scene:06d>_<im:06d>.png``, each atomically.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from scipy import ndimage

from plausible.datasets import atomic, results_io
from plausible.datasets.dataset import Dataset, load_dataset_rgb
from plausible.jobs.common import cli
from plausible.pipeline.types import ImageKey

log = logging.getLogger(__name__)

PALETTE = np.array(
    [
        [230, 25, 75],
        [60, 180, 75],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
        [210, 245, 60],
        [250, 190, 212],
        [0, 128, 128],
    ],
    np.uint8,
)
TINT = 0.45  # share of the instance colour inside its silhouette
OUTLINE_PX = 2


def overlay_path(out_dir: str | Path, key: ImageKey) -> Path:
    """``OUT/overlays/<scene:06d>_<im:06d>.png``."""
    return Path(out_dir) / "overlays" / f"{key.scene_id:06d}_{key.im_id:06d}.png"


def object_names(dataset: Dataset) -> dict[int, str]:
    """obj_id -> name from ``dataset_info.json``'s ``objects`` map, where it has one."""
    path = dataset.root / "dataset_info.json"
    try:
        objects = json.loads(path.read_text()).get("objects", {})
        return {int(k): str(v) for k, v in objects.items()} if isinstance(objects, dict) else {}
    except (OSError, ValueError, AttributeError):
        return {}


def background(dataset: Dataset, key: ImageKey, depth_m: np.ndarray) -> np.ndarray:
    """The image's RGB (h, w, 3) uint8, else its depth as a grey ramp (near = light)."""
    rgb = load_dataset_rgb(dataset.root, dataset.split, key, depth_m.shape)
    if rgb is not None:
        return rgb
    valid = depth_m > 0
    lo, hi = np.percentile(depth_m[valid], [2, 98]) if valid.any() else (0.0, 1.0)
    grey = np.where(valid, 1.0 - np.clip((depth_m - lo) / max(hi - lo, 1e-6), 0, 1), 0.0)
    return np.repeat((40 + 200 * grey)[..., None], 3, axis=2).astype(np.uint8)


def instance_labels(renderer, meshes: list, T_cam_obj: np.ndarray, intr) -> np.ndarray:
    """(h, w) int: the index of the nearest instance at each pixel, -1 where none is.

    ``meshes``: trimesh models (m, model frame); ``T_cam_obj`` (k, 4, 4) their poses in the camera frame.
    """
    labels = np.full((intr.height, intr.width), -1, np.int64)
    nearest = np.full((intr.height, intr.width), np.inf)
    for i, (mesh, T) in enumerate(zip(meshes, T_cam_obj)):
        scene = renderer.make_scene([mesh], intr, np.eye(4), with_table=False)
        depth = renderer.render_depth(scene, T[None])
        closer = (depth > 0) & (depth < nearest)
        labels[closer], nearest[closer] = i, depth[closer]
    return labels


def draw_masks(image: np.ndarray, labels: np.ndarray, colors: np.ndarray) -> np.ndarray:
    """``image`` tinted inside each label's region and outlined in its colour."""
    out = image.astype(np.float64)
    for i, color in enumerate(colors):
        mask = labels == i
        if not mask.any():
            continue
        out[mask] = (1 - TINT) * out[mask] + TINT * color
        edge = mask & ~ndimage.binary_erosion(mask, iterations=OUTLINE_PX)
        out[edge] = color
    return out.astype(np.uint8)


def draw_outlines(image: np.ndarray, labels: np.ndarray, color=(255, 255, 255)) -> np.ndarray:
    """``image`` with a 1-pixel outline of every label's region in ``color``."""
    out = image.copy()
    for i in np.unique(labels[labels >= 0]):
        mask = labels == i
        out[mask & ~ndimage.binary_erosion(mask)] = color
    return out


def legend_lines(rows: list[dict], names: dict[int, str]) -> list[str]:
    """One line per instance: ``obj 8 009_gelatin_box: on table, obj 14``, and in a sequence's frame
    what happened to it since the previous frame (``obj 3: on obj 5 (moved)``)."""
    lines = []
    for r in rows:
        name = names.get(int(r["obj_id"]), "")
        what = f"obj {r['obj_id']}" + (f" {name}" if name else "")
        sup = r.get("supported_by")
        if sup is not None:
            on = ", ".join("table" if int(s) == 0 else f"obj {int(s)}" for s in sup) or "nothing"
            what += f": on {on}"
        if r.get("event") not in (None, "none"):
            what += f" ({r['event']})"
        lines.append(what)
    return lines


def draw_legend(image: np.ndarray, lines: list[str], colors: np.ndarray, title: str) -> np.ndarray:
    """A legend box in the top-left corner: a swatch and a line per instance, under ``title``."""
    pil = Image.fromarray(image)
    draw = ImageDraw.Draw(pil, "RGBA")
    row_h, width = 14, 12 + 7 * max([len(title)] + [len(s) + 3 for s in lines])
    draw.rectangle([4, 4, 4 + width, 8 + row_h * (len(lines) + 1)], fill=(0, 0, 0, 170))
    draw.text((8, 6), title, fill=(255, 255, 255))
    for i, (line, color) in enumerate(zip(lines, colors)):
        y = 6 + row_h * (i + 1)
        draw.rectangle([8, y + 2, 18, y + 11], fill=tuple(int(c) for c in color))
        draw.text((24, y), line, fill=(255, 255, 255))
    return np.asarray(pil)


def trimesh_of(model):
    """A ``plausible.pipeline.types.ObjectModel`` (m, its model frame) as a trimesh mesh, for pyrender."""
    import trimesh

    return trimesh.Trimesh(np.asarray(model.vertices), np.asarray(model.faces), process=False)


def _poses(rows: list[dict]) -> np.ndarray:
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    for i, r in enumerate(rows):
        T[i, :3, :3] = np.reshape(r["R_m2c"], (3, 3))
        T[i, :3, 3] = np.asarray(r["t_m2c_mm"], float) / 1000.0
    return T


def overlay_image(dataset: Dataset, key: ImageKey, rows: list[dict], renderer, names: dict, method: str) -> np.ndarray:
    """The overlay (h, w, 3) uint8 of one image's estimated instances ``rows``."""
    record = dataset.load_image(key, require_targets=False)
    models = {i: dataset.load_model(i) for i in {int(r["obj_id"]) for r in rows} | {g.obj_id for g in record.gt}}
    meshes = {i: trimesh_of(m) for i, m in models.items()}
    image = background(dataset, key, record.depth_m)
    if record.gt:
        T_gt = np.array([g.T_cam_obj for g in record.gt])
        gt_labels = instance_labels(renderer, [meshes[g.obj_id] for g in record.gt], T_gt, record.intrinsics)
    colors = PALETTE[np.arange(len(rows)) % len(PALETTE)]
    labels = instance_labels(renderer, [meshes[int(r["obj_id"])] for r in rows], _poses(rows), record.intrinsics)
    image = draw_masks(image, labels, colors)
    if record.gt:
        image = draw_outlines(image, gt_labels)
    title = f"{method}, scene {key.scene_id} image {key.im_id}" + (" (white: ground truth)" if record.gt else "")
    return draw_legend(image, legend_lines(rows, names), colors, title)


def run(dataset_dir: str, out_dir: str, split: str = "test", images: set | None = None) -> list[Path]:
    """Write the overlay of every estimated image (or of ``images``, ``{(scene_id, im_id)}``)."""
    from plausible.workers.rendering import Renderer

    dataset = Dataset(dataset_dir, split)
    by_image = results_io.estimates_by_image(out_dir)
    names, written, renderer = object_names(dataset), [], None
    try:
        for (scene_id, im_id), rows in sorted(by_image.items()):
            if images is not None and (scene_id, im_id) not in images:
                continue
            # an instance away from a sequence's frame has no pose: nothing to draw
            ok = [r for r in rows if r.get("status") == "ok" and r.get("present") is not False]
            if not ok:
                log.warning("scene %d image %d: no estimate (%s)", scene_id, im_id, rows[0].get("reason", ""))
                continue
            key = ImageKey(scene_id, im_id)
            if renderer is None:
                renderer = Renderer()
            image = overlay_image(dataset, key, ok, renderer, names, str(ok[0].get("method", "")))
            path = overlay_path(out_dir, key)
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic.atomic_path(path) as tmp:
                Image.fromarray(image).save(tmp, format="PNG")
            written.append(path)
    finally:
        if renderer is not None:
            renderer.close()
    return written


def _parse_images(text: str | None) -> set | None:
    if not text:
        return None
    try:
        return {tuple(int(x) for x in item.split("_")) for item in text.split(",")}
    except ValueError:
        raise ValueError(f"--images: expected SCENE_IM[,SCENE_IM...] like 1_0, got {text!r}") from None


def build_parser(prog: str = "plausible overlay") -> argparse.ArgumentParser:
    """The overlay's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("--dataset", required=True, help="the BOP dataset the estimates are of")
    ap.add_argument("--out", required=True, help="the estimate job's output directory")
    cli.add_split(ap)
    ap.add_argument("--images", help="only these images: SCENE_IM[,SCENE_IM...], e.g. 1_0,2_0")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Write the overlays and print their paths; exit 4 when no image had an estimate."""
    written = run(args.dataset, args.out, args.split, _parse_images(args.images))
    for p in written:
        print(p)
    if not written:
        log.error("%s: no estimated image to draw (OUT/estimates/ has none%s)", args.out,
                  " of --images" if args.images else "")  # fmt: skip
    return cli.EXIT_OK if written else cli.EXIT_ALL_FAILED


def main(argv: list[str] | None = None, prog: str = "plausible overlay") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, 2 on a bad dataset or OUT, 4 when
    nothing was estimated."""
    return cli.run_main(build_parser(prog), argv, run_from_args, errors=(FileNotFoundError, OSError))


if __name__ == "__main__":
    sys.exit(main())
