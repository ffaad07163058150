"""Measurement on held-out realistic clutter: issue 13's "Done when", with and without extrinsics.

    python -m bench.bench_clutter --out out/bench-clutter [--seed 1000] [--scenes-per-category 5]
        [--workers 2] [--particles N --iterations T] [--config FILE.json] [--method pipf] [--reuse]
        [--categories clutter6,clutter8,mixed]

Generates a realistic set (``plausible generate cuboids --profile realistic``: finite table,
floor, walls, distractors, cans, imprecise extrinsics, sensor artefacts) of every Table I
category (or of ``--categories``, e.g. the harder ``clutter6,clutter8,mixed``), and its copy
without ``cam_R_w2c``/``cam_t_w2c``; runs ``plausible estimate`` on both and the evaluation
(``plausible evaluate``) of each; prints one table per setting and writes them to
``OUT/bench_clutter.md`` (other categories: ``OUT/bench_clutter-clutter6-clutter8-mixed.md``,
the sets and runs named alike):

per category, the visible objects' mean position error (cm) and symmetric rotation error (deg),
the hidden supports' errors, the visible objects' share within 1 cm and 5 deg, the displacement
of the estimated scene in 1 s of simulation (mm, mean and worst), the share of above-table depth
explained within 1 cm and the mean confidence (where the run's rows give them), how far the
table the estimator worked on is from the true one (deg between the normals, mm at the objects),
the time per image (s), each beside the issue's goal, and the wrong images split into search
failures (the ground truth scores better with the estimator's likelihood) and model failures
(:mod:`plausible.jobs.evaluate.search_gap`).

Seeds 1000-1999 are the held-out seeds (:mod:`bench.seeds`): measure on them, never tune on them
(tune on seeds 0-999); the page says which the seed used is. Every image of the set counts in
every denominator: an image the job could not estimate (exit status 3 says some failed) has its
own column, its instances count as outside 1 cm and 5 deg, and a mean error that leaves out
instances with no estimate is marked X whatever its value.

``--reuse`` keeps the datasets and estimates already in OUT (the estimation job
skips images done) and only evaluates again.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench import seeds
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.evaluate.report_tables import ordered_categories
from plausible.jobs.generate.cuboids import GeneratorConfig, generate, strip_extrinsics
from plausible.pipeline.synth.cuboid_scenes import ALL_CATEGORIES, CATEGORIES

GOALS = {"visible_cm": 1.0, "visible_deg": 5.0, "hidden_cm": 2.0, "displacement_mm": 5.0}
SETTINGS = {"with": "with extrinsics (cam_R_w2c given, a few degrees off)", "without": "without extrinsics"}


def set_suffix(categories) -> str:
    """What a set of other than the paper's categories adds to its folders' names: ``-clutter6-mixed``."""
    return "" if tuple(categories) == CATEGORIES else "-" + "-".join(categories)


def datasets(
    out: Path, seed: int, scenes: int, reuse: bool, axes: bool = False, categories: tuple = CATEGORIES
) -> dict[str, Path]:
    """The held-out set of ``categories`` and its copy without extrinsics, generated unless
    ``reuse`` finds them (``axes``: every model's frame turned against its box's axes)."""
    name = f"clutter{seed}" + ("axes" if axes else "") + set_suffix(categories)
    with_ext, without_ext = out / "data" / name, out / "data" / f"{name}noext"
    config = GeneratorConfig(
        scenes_per_category=scenes,
        categories=tuple(categories),
        seed=seed,
        profile="realistic",
        random_model_axes=axes,
    )
    info = with_ext / "dataset_info.json"
    same = False
    if reuse and info.exists():
        gen = json.loads(info.read_text()).get("generator", {})
        want = {
            "seed": seed,
            "scenes_per_category": scenes,
            "categories": list(categories),
            "profile": "realistic",
            "random_model_axes": axes,
        }
        same = all(gen.get(k) == v for k, v in want.items())
    if not same:
        print(f"generating {with_ext} (seed {seed}, {scenes} scenes per category)", file=sys.stderr)
        generate(with_ext, config, progress=False)
    if not same or not (without_ext / "dataset_info.json").exists():
        strip_extrinsics(with_ext, without_ext)
    return {"with": with_ext, "without": without_ext}


def run_estimate(dataset: Path, out: Path, method: str, options: list) -> int:
    """``plausible estimate`` on ``dataset`` into ``out`` with ``method``, no recordings or progress bar,
    and ``options`` (a subprocess: the command users run, printed first); its exit status."""
    cmd = [sys.executable, "-m", "plausible", "estimate", "--dataset", str(dataset), "--out", str(out), *options]
    cmd += ["--method", method, "--recordings", "none", "--no-progress"]
    print(" ".join(cmd), file=sys.stderr)
    return subprocess.run(cmd, env={**os.environ, "PYOPENGL_PLATFORM": "egl"}).returncode


def estimate(dataset: Path, out: Path, args, extra: tuple = ()) -> float:
    """:func:`run_estimate` with ``args``' method, seed, workers and budget and the ``extra`` options;
    returns its wall time (s). Exit status 3 (some images failed) is a result, not an error."""
    options = [*extra, "--seed", str(args.run_seed)]
    for flag in ("workers", "particles", "iterations", "config"):
        if getattr(args, flag) is not None:
            options += [f"--{flag}", str(getattr(args, flag))]
    t0 = time.perf_counter()
    rc = run_estimate(dataset, out, args.method, options)
    if rc not in (0, 3):
        raise SystemExit(f"plausible estimate exited with {rc} on {dataset}")
    return time.perf_counter() - t0


def _mean(xs) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def row_columns(run: Path) -> dict[tuple[int, int], dict]:
    """Per image, the estimate rows' ``explained_share`` (one value per image) and mean
    ``confidence``, where the run's schema has them (``plausible.io.read_estimates``)."""
    from plausible.io import read_estimates

    table = read_estimates(run)
    names = set(table.column_names)
    out: dict = {}
    for r in table.to_pylist():
        d = out.setdefault((r["scene_id"], r["im_id"]), {"explained": [], "confidence": []})
        for key, col in (("explained", "explained_share"), ("confidence", "confidence")):
            if col in names and r.get(col) is not None:
                d[key].append(float(r[col]))
    return {k: {n: (float(np.mean(v)) if v else float("nan")) for n, v in d.items()} for k, d in out.items()}


def table_errors(dataset: Path, run: Path) -> dict[tuple[int, int], dict]:
    """Per image, how far the table the estimator worked on is from the true one (the truth in
    ``dataset_info.json``): the angle (deg) between their normals and the height (mm) of the
    objects' centre over the estimator's table minus over the true one."""
    ds = Dataset(dataset)
    scenes = json.loads((dataset / "dataset_info.json").read_text()).get("scenes", {})
    settings = evaluate_poses.run_settings(run)
    out = {}
    for key in ds.image_keys():
        cam = scenes.get(str(key.scene_id), {}).get("camera")
        if cam is None:
            continue
        rec = evaluate_poses.load_image_with_frame(ds, key, settings)
        R_true = np.reshape(cam["cam_R_w2c_true"], (3, 3))
        t_true = np.array(cam["cam_t_w2c_true"]) / 1000.0
        T_cam_world = np.linalg.inv(rec.T_world_cam)
        cos = np.clip(R_true[:, 2] @ T_cam_world[:3, 2], -1.0, 1.0)
        centre = np.mean([g.t_m2c_m for g in rec.gt], axis=0)  # camera frame
        h_true = R_true[:, 2] @ (centre - t_true)
        h_est = (rec.T_world_cam[:3, :3] @ centre + rec.T_world_cam[:3, 3])[2]
        out[(key.scene_id, key.im_id)] = {
            "table_deg": float(np.degrees(np.arccos(cos))),
            "table_mm": (h_est - h_true) * 1000,
        }
    return out


def truth_images(dataset: Path) -> list[dict]:
    """Every image of the dataset (what each bench denominator counts): ``scene_id``, ``im_id``,
    ``category`` and the ``roles`` of its ground-truth instances (``dataset_info.json``)."""
    from plausible.datasets import bop_io

    ds = Dataset(dataset)
    scenes = evaluate_poses.scene_info(ds)
    out = []
    for key in ds.image_keys():
        meta = scenes.get(str(key.scene_id), {})
        gt = bop_io.load_scene_gt(ds.scene_dir(key.scene_id) / "scene_gt.json").get(key.im_id, [])
        roles = meta.get("roles", ["object"] * len(gt))
        category = meta.get("category", "all")
        out.append({"scene_id": key.scene_id, "im_id": key.im_id, "category": category, "roles": roles})
    return out


def _visible(role: str) -> bool:
    return role != "hidden support"


def instance_counts(truth: list[dict], report: dict) -> dict:
    """Of the images ``truth`` (:func:`truth_images`) and the evaluation ``report`` of a run on
    them: ``images``, ``failed`` (images the run has no estimate of: an error row, or none; each
    is wrong in every count), ``visible`` and ``hidden`` (ground-truth instances, failed images'
    included), ``visible_matched``, ``hidden_matched`` (instances with an estimate) and
    ``within`` (visible instances within 1 cm and 5 deg; an instance with no estimate is not)."""
    done = {(x["scene_id"], x["im_id"]) for x in report["images"]}
    keys = {(t["scene_id"], t["im_id"]) for t in truth}
    inst = [x for x in report["instances"] if (x["scene_id"], x["im_id"]) in keys]
    vis = [x for x in inst if _visible(x["role"])]
    return {
        "images": len(truth),
        "failed": sum((t["scene_id"], t["im_id"]) not in done for t in truth),
        "visible": sum(_visible(r) for t in truth for r in t["roles"]),
        "hidden": sum(not _visible(r) for t in truth for r in t["roles"]),
        "visible_matched": len(vis),
        "hidden_matched": len(inst) - len(vis),
        "within": sum((x["position_error_cm"] < 1.0) and (x["rotation_error_deg"] < 5.0) for x in vis),
    }


def _category_figures(cat: str, report: dict, per_image: dict, truth: list[dict]) -> dict:
    """One row of :func:`category_rows`."""
    keys = {(t["scene_id"], t["im_id"]) for t in truth}
    inst = [x for x in report["instances"] if (x["scene_id"], x["im_id"]) in keys]
    imgs = [x for x in report["images"] if (x["scene_id"], x["im_id"]) in keys]
    vis = [x for x in inst if _visible(x["role"])]
    hid = [x for x in inst if not _visible(x["role"])]
    disp = [x["max_displacement_mm"] for x in imgs if "max_displacement_mm" in x]
    extra = [per_image.get((x["scene_id"], x["im_id"]), {}) for x in imgs]
    counts = instance_counts(truth, report)
    return {
        "category": cat,
        **counts,
        "visible_cm": _mean([x["position_error_cm"] for x in vis]),
        "visible_deg": _mean([x["rotation_error_deg"] for x in vis]),
        "hidden_cm": _mean([x["position_error_cm"] for x in hid]),
        "hidden_deg": _mean([x["rotation_error_deg"] for x in hid]),
        "within_share": counts["within"] / counts["visible"] if counts["visible"] else float("nan"),
        "disp_mm": _mean(disp),
        "disp_max_mm": float(np.max(disp)) if disp else float("nan"),
        "explained": _mean([e["explained"] for e in extra if e.get("explained", float("nan")) == e.get("explained")]),
        "confidence": _mean(
            [e["confidence"] for e in extra if e.get("confidence", float("nan")) == e.get("confidence")]
        ),
        "table_deg": _mean([e["table_deg"] for e in extra if "table_deg" in e]),
        "table_mm": _mean([abs(e["table_mm"]) for e in extra if "table_mm" in e]),
        "time_s": _mean([x["time_s"] for x in imgs]),
        "search_failures": sum(x.get("outcome") == "search" for x in imgs),
        "model_failures": sum(x.get("outcome") == "model" for x in imgs),
    }


def category_rows(report: dict, truth: list[dict], per_image: dict | None = None) -> list[dict]:
    """Per category (and all): the figures of the table, from an evaluation report, the dataset's
    images ``truth`` (:func:`truth_images`: every denominator counts them all, failed ones included)
    and the :func:`row_columns` of its run. The mean errors are over the instances with an estimate;
    the counts say how many of the ground truth's those are."""
    per_image = per_image or {}
    rows = []
    for cat in ordered_categories({t["category"] for t in truth}) + ["ALL"]:
        group = [t for t in truth if cat == "ALL" or t["category"] == cat]
        rows.append(_category_figures(cat, report, per_image, group))
    return rows


def _f(x: float, fmt: str) -> str:
    return "-" if x != x else format(x, fmt)  # NaN: no such objects


def _mark(x: float, goal: float) -> str:
    return "" if x != x else (" ok" if x <= goal else " X")


def _error_mark(x: float, goal: float, matched: int, total: int) -> str:
    """A mean error's goal mark: X as well when some instances have no estimate (the mean leaves them out)."""
    return " X" if matched < total and x == x else _mark(x, goal)


def markdown_table(rows: list[dict]) -> str:
    """The table of one setting, goals marked (ok / X)."""
    head = (
        "| category | images | failed images | visible: estimated / in truth | visible pos. cm (<= 1) "
        "| rot. deg (<= 5) | hidden: estimated / in truth | hidden pos. cm (<= 2) | hidden rot. deg "
        "| within 1 cm & 5 deg (of all in truth) | displacement 1 s mm, mean / max (<= 5) | explained within 1 cm "
        "| confidence | table off, deg / mm | s / image | search / model failures |"
    )
    lines = [head, "|" + "---|" * 16]
    for r in rows:
        vis, hid = (r["visible_matched"], r["visible"]), (r["hidden_matched"], r["hidden"])
        lines.append(
            f"| {r['category']} | {r['images']} | {r['failed']} | {vis[0]} / {vis[1]} "
            f"| {_f(r['visible_cm'], '.2f')}{_error_mark(r['visible_cm'], GOALS['visible_cm'], *vis)} "
            f"| {_f(r['visible_deg'], '.1f')}{_error_mark(r['visible_deg'], GOALS['visible_deg'], *vis)} "
            f"| {hid[0]} / {hid[1]} "
            f"| {_f(r['hidden_cm'], '.2f')}{_error_mark(r['hidden_cm'], GOALS['hidden_cm'], *hid)} "
            f"| {_f(r['hidden_deg'], '.1f')} | {_f(r['within_share'], '.0%')} ({r['within']} / {r['visible']}) "
            f"| {_f(r['disp_mm'], '.1f')} / {_f(r['disp_max_mm'], '.1f')}"
            f"{_mark(r['disp_max_mm'], GOALS['displacement_mm'])} "
            f"| {_f(r['explained'], '.0%')} | {_f(r['confidence'], '.2f')} "
            f"| {_f(r['table_deg'], '.1f')} / {_f(r['table_mm'], '.0f')} | {_f(r['time_s'], '.1f')} "
            f"| {r['search_failures']} / {r['model_failures']} |"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The bench's options."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/bench-clutter", help="where the data, runs and bench_clutter.md go")
    ap.add_argument(
        "--seed", type=int, default=seeds.DEFAULT, help="the set's generator seed (held out: 1000-1999; tuning: 0-999)"
    )
    ap.add_argument("--scenes-per-category", type=int, default=5, help="scenes of each category (>= 5 to measure)")
    ap.add_argument("--method", default="pipf")
    ap.add_argument("--run-seed", type=int, default=0, help="the estimator's seed")
    ap.add_argument("--workers", type=int, default=None, help="Ray workers of plausible estimate")
    ap.add_argument("--particles", type=int, default=None, help="passed to plausible estimate (default: its own)")
    ap.add_argument("--iterations", type=int, default=None, help="passed to plausible estimate (default: its own)")
    ap.add_argument("--settings", default="with,without", help="which of with,without to run")
    ap.add_argument(
        "--categories",
        default=",".join(CATEGORIES),
        help="comma-separated categories of the set (default: the paper's; the harder: clutter6,clutter8,mixed)",
    )
    ap.add_argument("--config", default=None, help="passed to plausible estimate: a FILE.json of overrides")
    ap.add_argument("--reuse", action="store_true", help="keep the datasets and estimates already in OUT")
    ap.add_argument(
        "--random-model-axes", action="store_true", help="models' frames turned arbitrarily against the boxes' axes"
    )
    return ap


def run_setting(dataset: Path, run: Path, args) -> str:
    """Estimate ``dataset`` into ``run``, evaluate it and return the setting's part of the page."""
    if not args.reuse and run.exists():
        shutil.rmtree(run)  # a run's estimates of another set would be skipped, not redone
    wall = estimate(dataset, run, args)
    report = evaluate_poses.evaluate(str(dataset), str(run), args.method)
    per_image = row_columns(run)
    for k, v in table_errors(dataset, run).items():
        per_image.setdefault(k, {}).update(v)
    rows = category_rows(report, truth_images(dataset), per_image)
    failed = rows[-1]["failed"]
    note = f"; {failed} of {rows[-1]['images']} images failed (no estimate: wrong in every count)" if failed else ""
    return f"wall time of the estimation job: {wall:.0f} s{note}\n\n{markdown_table(rows)}"


def main(argv: list[str] | None = None) -> int:
    """Generate (or reuse), estimate with and without extrinsics, evaluate, print and write the tables."""
    ap = build_parser()
    args = ap.parse_args(argv)
    seeds.warn_unless_held_out(args.seed, "generator seed")
    if args.scenes_per_category < 5:
        print("warning: fewer than 5 scenes per category is a check, not a measurement", file=sys.stderr)
    categories = tuple(c.strip() for c in args.categories.split(",") if c.strip())
    bad = [c for c in categories if c not in ALL_CATEGORIES]
    if bad or not categories:
        ap.error(f"unknown categories {bad}; choose from {','.join(ALL_CATEGORIES)}")
    out = Path(args.out)
    data = datasets(out, args.seed, args.scenes_per_category, args.reuse, args.random_model_axes, categories)
    budget = f"particles {args.particles or 'default'}, iterations {args.iterations or 'default'}"
    if args.config:
        budget += f", config {args.config}: {Path(args.config).read_text().strip()}"
    parts = [
        f"# Realistic clutter, seed {args.seed}, {args.scenes_per_category} scenes per category"
        + ("" if categories == CATEGORIES else f" ({', '.join(categories)})"),
        f"\n{seeds.seed_note(args.seed, 'generator seed')}; method {args.method}, {budget}, "
        f"run seed {args.run_seed}; dataset {data['with']}",
    ]
    for setting in [s.strip() for s in args.settings.split(",") if s.strip()]:
        run = out / (setting + ("-axes" if args.random_model_axes else "") + set_suffix(categories))
        part = run_setting(data[setting], run, args)
        parts.append(f"\n## {SETTINGS[setting]}\n\n{part}")
        print(f"\n{SETTINGS[setting]}\n{part}")
    path = out / f"bench_clutter{set_suffix(categories)}.md"
    path.write_text("\n".join(parts) + "\n")
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
