"""Evaluation of a catalogue against ground truth: Hausdorff similarity, Chamfer distance, F-score.

For every catalogue row whose annotation names its ``obj_id`` and whose image has ground truth
(``scene_gt.json``), the extracted, completed cloud (``points/<annotation_id>.ply``) is compared
with the object's true surface: its model sampled densely, placed at the ground-truth pose in
the camera frame. Metrics (mm): the paper's similarity ``100 * max(0, 1 - H / diameter)``
with ``H`` the symmetric Hausdorff distance, the Chamfer distance (mean of the two directed
mean distances), F-score, precision and recall at ``tau`` (5 mm). The same metrics are also
given for the observed and reflected points alone (what the paper's Algorithm 1 produces),
and the mesh volume is compared with the model's. Where the Hausdorff distance comes from is
broken down: the farthest extracted point of each source (observed, reflected, support,
closure) from the true surface, and the farthest true point from the cloud among those the
camera saw and those it did not (``hausdorff_breakdown``). Failed annotations count as similarity 0
in ``similarity_mean_all``. Writes ``OUT/catalogue/eval.json`` and ``eval.md`` (per kind of
object); ``plausible evaluate-catalogue --dataset DIR --out DIR``.
"""

from __future__ import annotations

import argparse
import json
import sys
import zlib
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io, catalogue_io
from plausible.datasets.bop_io import MM_PER_M, DatasetError
from plausible.datasets.stroke_dataset import StrokeDataset
from plausible.jobs.common import cli
from plausible.pipeline.catalogue.extraction import SOURCE_NAMES, SOURCE_OBSERVED, SOURCE_REFLECTED
from plausible.pipeline.catalogue.free_space import on_observed_surface
from plausible.pipeline.evaluation import shape_similarity
from plausible.pipeline.geometry.mesh import signed_volume
from plausible.pipeline.geometry.sampling import sample_surface
from plausible.pipeline.synth.families import family_of
from plausible.pipeline.types import ImageKey
from plausible.schemas import catalogue as S

METRICS = ("similarity", "fscore", "precision", "recall", "chamfer", "hausdorff")
# Where the Hausdorff distance comes from: the farthest extracted point of each source from the
# true surface, and the farthest true point from the cloud among those the camera saw / did not.
BREAKDOWN = tuple(f"from_{n}" for n in SOURCE_NAMES) + ("to_visible", "to_hidden")
VISIBLE_TOLERANCE_MM = 6.0  # a true point within this of the measured depth at its pixel was seen
# Camera-to-object distance bands (m; the last one open above) of the tables by distance.
DISTANCE_BANDS_M = ((0.0, 0.7), (0.7, 1.0), (1.0, np.inf))
BAND_NAMES = ("< 0.7 m", "0.7-1.0 m", "1.0-1.5 m")


def hausdorff_breakdown(d_pred: np.ndarray, source: np.ndarray | None, d_true: np.ndarray, seen: np.ndarray) -> dict:
    """Where the symmetric Hausdorff distance comes from (mm; None where a part is empty).

    Parameters
    ----------
    d_pred : (k,) float64, mm
        Distance of each extracted point to the true surface.
    source : (k,) uint8 or None
        ``SOURCE_*`` of each point (None: all observed).
    d_true : (m,) float64, mm
        Distance of each true-surface sample to the extracted cloud.
    seen : (m,) bool
        True samples the camera saw.

    Returns
    -------
    dict with ``from_<source>`` (largest distance of that source's points to the true surface)
    and ``to_visible`` / ``to_hidden`` (largest distance of seen / unseen true samples to the cloud)
    """
    src = np.zeros(len(d_pred), np.int64) if source is None else np.asarray(source, np.int64)
    out = {
        f"from_{n}": (float(d_pred[src == k].max()) if np.any(src == k) else None) for k, n in enumerate(SOURCE_NAMES)
    }
    out["to_visible"] = float(d_true[seen].max()) if seen.any() else None
    out["to_hidden"] = float(d_true[~seen].max()) if (~seen).any() else None
    return out


def _instances(dataset: StrokeDataset, gt_cache: dict, scene_id: int, im_id: int, obj_id: int) -> list:
    """The ground-truth instances of ``obj_id`` in an image (raises DatasetError when there is none)."""
    if scene_id not in gt_cache:
        path = dataset.scene_dir(scene_id) / "scene_gt.json"
        gt_cache[scene_id] = bop_io.load_scene_gt(path) if path.exists() else {}
    insts = [g for g in gt_cache[scene_id].get(im_id, []) if g.obj_id == obj_id]
    if not insts:
        raise DatasetError(
            f"{dataset.scene_dir(scene_id) / 'scene_gt.json'}: no instance of obj {obj_id} in image {im_id}"
        )
    return insts


def distance_band(distance_m: float | None) -> str:
    """The band of ``DISTANCE_BANDS_M`` a camera-to-object distance (m) falls in."""
    if distance_m is None:
        return "unknown"
    for (lo, hi), name in zip(DISTANCE_BANDS_M, BAND_NAMES):
        if lo <= distance_m < hi:
            return name
    return BAND_NAMES[-1] if distance_m >= DISTANCE_BANDS_M[-1][0] else BAND_NAMES[0]


def evaluate_row(
    dataset: StrokeDataset,
    out_cat: Path,
    row: dict,
    gt_cache: dict,
    n_samples: int,
    tau_mm: float,
    seed: int,
    image_cache: dict | None = None,
) -> dict:
    """Metrics of one ok row (raises DatasetError when its ground truth is missing)."""
    scene_id, im_id, obj_id = row[S.SCENE_ID], row[S.IM_ID], row[S.OBJ_ID]
    insts = _instances(dataset, gt_cache, scene_id, im_id, obj_id)
    centroid = np.asarray(row[S.CENTROID_MM]) / MM_PER_M
    g = min(insts, key=lambda g: float(np.linalg.norm(g.t_m2c_m - centroid)))
    model = dataset.load_model(obj_id)
    rng = np.random.default_rng([seed, scene_id, im_id, zlib.crc32(row[S.ANNOTATION_ID].encode())])
    true = sample_surface(model.vertices, model.faces, n_samples, rng) @ g.R_m2c.T + g.t_m2c_m
    cloud = catalogue_io.load_points(out_cat / row[S.POINTS_PATH])
    diam_mm = model.diameter * MM_PER_M
    cloud_mm, true_mm = cloud.points_m * MM_PER_M, true * MM_PER_M
    d_pred = shape_similarity.directed_distances(cloud_mm, true_mm)
    d_true = shape_similarity.directed_distances(true_mm, cloud_mm)
    m = shape_similarity.metrics(d_pred, d_true, diam_mm, tau_mm)
    out = {
        "annotation_id": row[S.ANNOTATION_ID],
        "obj_id": obj_id,
        "kind": dataset.kind_of(obj_id),
        "family": family_of(dataset.kind_of(obj_id)),
        "distance_m": float(np.linalg.norm(g.t_m2c_m)),
        "band": distance_band(float(np.linalg.norm(g.t_m2c_m))),
        "views": row.get(S.VIEWS) or 1,
        "diameter_mm": diam_mm,
        "n_points": len(cloud.points_m),
        **m,
    }
    if cloud.source is not None:
        sub = np.isin(cloud.source, (SOURCE_OBSERVED, SOURCE_REFLECTED))
        if sub.sum() > 0:
            ms = shape_similarity.compare(cloud_mm[sub], true_mm, diam_mm, tau_mm)
            out["observed_reflected"] = {k: ms[k] for k in METRICS}
    image_cache = {} if image_cache is None else image_cache
    key = (scene_id, im_id)
    if key not in image_cache:
        image_cache.clear()  # rows come image by image
        record = dataset.load_image(ImageKey(scene_id, im_id), require_targets=False)
        image_cache[key] = (record.depth_m, record.intrinsics)
    depth_m, intr = image_cache[key]
    seen = on_observed_surface(true, depth_m, intr, VISIBLE_TOLERANCE_MM / MM_PER_M)
    out["hausdorff_breakdown"] = hausdorff_breakdown(d_pred, cloud.source, d_true, seen)
    true_vol = abs(signed_volume(model.vertices, model.faces)) * MM_PER_M**3
    out["volume_ratio"] = row[S.VOLUME_MM3] / true_vol if true_vol > 0 else None
    out["wall_time_s"] = row[S.WALL_TIME_S]
    return out


# An annotation whose Hausdorff distance exceeds half the object's diameter (similarity under this) is a
# runaway: the shape reaches far outside the object.
RUNAWAY_SIMILARITY = 50.0


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def _aggregate(results: list[dict], failed: list[dict]) -> dict:
    n_all = len(results) + len(failed)
    agg = {"annotations": n_all, "evaluated": len(results), "failed": len(failed)}
    for k in METRICS:
        agg[f"{k}_mean"] = _mean([r[k] for r in results])
    agg["similarity_mean_all"] = float(sum(r["similarity"] for r in results) / n_all) if n_all else None
    agg["similarity_median"] = float(np.median([r["similarity"] for r in results])) if results else None
    agg["share_similarity_ge_90"] = float(np.mean([r["similarity"] >= 90 for r in results])) if results else None
    agg["runaways"] = int(sum(r["similarity"] < RUNAWAY_SIMILARITY for r in results))
    sub = [r["observed_reflected"] for r in results if "observed_reflected" in r]
    agg["observed_reflected"] = {f"{k}_mean": _mean([s[k] for s in sub]) for k in METRICS} if sub else None
    agg["hausdorff_breakdown_mean"] = {
        k: _mean([r["hausdorff_breakdown"][k] for r in results if "hausdorff_breakdown" in r]) for k in BREAKDOWN
    }
    agg["volume_ratio_median"] = (
        float(np.median([r["volume_ratio"] for r in results if r["volume_ratio"]])) if results else None
    )
    agg["wall_time_s_mean"] = _mean([r["wall_time_s"] for r in results] + [f["wall_time_s"] for f in failed])
    return agg


def _fmt(x, nd=1):
    return "-" if x is None else f"{x:.{nd}f}"


def group_table(groups: dict) -> list[str]:
    """Markdown lines of a short table (n, failed, runaways, similarity, the same counting failures as 0,
    F@5mm, Chamfer) with one row per group."""
    lines = [
        "| group | n | failed | runaways | similarity | sim. (failed = 0) | F@5mm | Chamfer |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, a in groups.items():
        lines.append(
            f"| {name} | {a['annotations']} | {a['failed']} | {a.get('runaways', 0)} | {_fmt(a['similarity_mean'])} | "
            f"{_fmt(a['similarity_mean_all'])} | {_fmt(a['fscore_mean'], 3)} | {_fmt(a['chamfer_mean'], 2)} |"
        )
    return lines


def markdown(summary: dict) -> str:
    """The report table (one row per kind of object, then all)."""
    lines = [
        f"# Catalogue evaluation: {summary['dataset_name']} ({summary['split']})",
        "",
        f"F-score, precision and recall at {summary['tau_mm']:g} mm; distances in mm; similarity = "
        "100 max(0, 1 - H / diameter). `obs+refl` = the observed and reflected points alone (Algorithm 1).",
        "",
        "| kind | n | failed | similarity | obs+refl sim. | F@5mm | precision | recall | Chamfer | Hausdorff | "
        "volume ratio | s / annotation |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, a in list(summary["per_kind"].items()) + [("**all**", summary["all"])]:
        orr = a["observed_reflected"]["similarity_mean"] if a.get("observed_reflected") else None
        lines.append(
            f"| {kind} | {a['annotations']} | {a['failed']} | {_fmt(a['similarity_mean'])} | {_fmt(orr)} | "
            f"{_fmt(a['fscore_mean'], 3)} | {_fmt(a['precision_mean'], 3)} | {_fmt(a['recall_mean'], 3)} | "
            f"{_fmt(a['chamfer_mean'], 2)} | {_fmt(a['hausdorff_mean'])} | {_fmt(a['volume_ratio_median'], 2)} | "
            f"{_fmt(a['wall_time_s_mean'], 2)} |"
        )
    for title, key in (("shape family", "per_family"), ("distance band (camera to object)", "per_band")):
        if summary.get(key):
            lines += ["", f"By {title}:", ""] + group_table(summary[key])
    lines += [
        "",
        "Where the Hausdorff distance comes from (mm, mean over annotations): the farthest extracted point "
        "of each source from the true surface, and the farthest true point from the cloud among those the "
        f"camera saw (within {VISIBLE_TOLERANCE_MM:g} mm of the measured depth) and those it did not.",
        "",
        "| kind | " + " | ".join(f"from {n}" for n in SOURCE_NAMES) + " | to visible | to hidden |",
        "|---" * (len(BREAKDOWN) + 1) + "|",
    ]
    for kind, a in list(summary["per_kind"].items()) + [("**all**", summary["all"])]:
        b = a.get("hausdorff_breakdown_mean") or {}
        lines.append(f"| {kind} | " + " | ".join(_fmt(b.get(k)) for k in BREAKDOWN) + " |")
    a = summary["all"]
    share = a["share_similarity_ge_90"]
    lines += [
        "",
        f"Mean similarity counting failures as 0: {_fmt(a['similarity_mean_all'])}; median "
        f"{_fmt(a['similarity_median'])}; share >= 90: {_fmt(100 * share if share is not None else None)} %.",
        f"Runaways (Hausdorff distance above half the object's diameter): {a['runaways']}; failed: {a['failed']}.",
    ]
    if summary.get("job_wall_s_per_annotation") is not None:
        lines.append(
            f"Job wall time per annotation: {summary['job_wall_s_per_annotation']:.2f} s "
            f"({summary.get('job_workers')} workers, {summary.get('job_wall_s'):.1f} s for "
            f"{summary.get('job_processed')} annotations)."
        )
    return "\n".join(lines) + "\n"


def run(
    dataset_dir: str, out_dir: str, split: str = "test", tau_mm: float = 5.0, n_samples: int = 30000, seed: int = 0
) -> dict:
    """Evaluate; returns the summary also written to ``OUT/catalogue/eval.json``."""
    dataset = StrokeDataset(dataset_dir, split)
    out_cat = catalogue_io.catalogue_dir(out_dir)
    rows = sorted(
        catalogue_io.load_catalogue(catalogue_io.catalogue_path(out_dir)),
        key=lambda r: (r[S.SCENE_ID], r[S.IM_ID], r[S.ANNOTATION_ID]),
    )
    results, failed, skipped, gt_cache, image_cache = [], [], [], {}, {}
    for row in rows:
        if row[S.OBJ_ID] is None:
            skipped.append({"annotation_id": row[S.ANNOTATION_ID], "why": "no obj_id"})
            continue
        kind = dataset.kind_of(row[S.OBJ_ID])
        if row[S.STATUS] != S.STATUS_OK:
            try:
                insts = _instances(dataset, gt_cache, row[S.SCENE_ID], row[S.IM_ID], row[S.OBJ_ID])
                dist = float(np.linalg.norm(insts[0].t_m2c_m))
            except DatasetError:
                dist = None
            failed.append(
                {
                    "annotation_id": row[S.ANNOTATION_ID],
                    "kind": kind,
                    "family": family_of(kind),
                    "distance_m": dist,
                    "band": distance_band(dist),
                    "failure": row[S.FAILURE],
                    "reason": row[S.REASON],
                    "wall_time_s": row[S.WALL_TIME_S],
                }
            )
            continue
        try:
            results.append(evaluate_row(dataset, out_cat, row, gt_cache, n_samples, tau_mm, seed, image_cache))
        except DatasetError as e:
            skipped.append({"annotation_id": row[S.ANNOTATION_ID], "why": str(e)})
    kinds = sorted({r["kind"] for r in results} | {f["kind"] for f in failed})
    per_kind = {
        k: _aggregate([r for r in results if r["kind"] == k], [f for f in failed if f["kind"] == k]) for k in kinds
    }
    per = {}
    for by in ("family", "band"):
        keys = sorted({r[by] for r in results} | {f[by] for f in failed})
        if by == "band":
            keys = [b for b in BAND_NAMES + ("unknown",) if b in keys]
        per[by] = {k: _aggregate([r for r in results if r[by] == k], [f for f in failed if f[by] == k]) for k in keys}
    summary = {
        "dataset_name": dataset.name,
        "split": split,
        "tau_mm": tau_mm,
        "true_samples": n_samples,
        "all": _aggregate(results, failed),
        "per_kind": per_kind,
        "per_family": per["family"],
        "per_band": per["band"],
        "annotations": results,
        "failed": failed,
        "skipped": skipped,
    }
    run_json = out_cat / "run.json"
    if run_json.exists():
        job = json.loads(run_json.read_text())
        summary.update(
            {
                "job_wall_s": job["timings"]["wall_s"],
                "job_processed": job["counts"]["processed"],
                "job_workers": job["workers"],
                "job_wall_s_per_annotation": job["timings"]["wall_s_per_processed_annotation"],
            }
        )
    atomic.write_json(out_cat / "eval.json", summary)
    atomic.write_text(out_cat / "eval.md", markdown(summary))
    return summary


def build_parser(prog: str = "plausible evaluate-catalogue") -> argparse.ArgumentParser:
    """The evaluation's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--dataset", required=True, help="the dataset the catalogue was built from (with ground truth)")
    ap.add_argument("--out", required=True, help="the catalogue job's output directory")
    cli.add_split(ap)
    ap.add_argument("--tau-mm", type=float, default=5.0, help="F-score threshold (mm)")
    ap.add_argument("--samples", type=int, default=30000, help="samples of each true surface")
    cli.add_seed(ap, "the seed of random draws (per-scene streams derive from it)")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Score the catalogue, write ``eval.json`` and ``eval.md``, print the Markdown."""
    summary = run(args.dataset, args.out, args.split, args.tau_mm, args.samples, args.seed)
    print(markdown(summary), end="")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible evaluate-catalogue") -> int:
    """Command line of the evaluation (:mod:`plausible.jobs.common.cli`): exit 0, or 2 when the
    dataset or the catalogue is bad."""
    return cli.run_main(build_parser(prog), argv, run_from_args)


if __name__ == "__main__":
    sys.exit(main())
