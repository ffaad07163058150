"""Evaluation of pose estimates read from a BOP results CSV, so it works on any method's output.

    plausible evaluate --dataset DATASET --out OUT [--method pipf]

Per category and per object role (from ``dataset_info.json`` when the generator wrote it):
position error (cm) and roll / pitch / yaw error (deg) as mean and variance, as in the
paper's Table I, against the ground-truth rotation closest to the estimate among the
model's symmetries; the symmetric geodesic rotation error; ADD-S; the share within 1 cm and
5 degrees; physical plausibility of each estimated scene (largest penetration, displacement
after 1 s of simulation, unsupported objects); wall time and particle evaluations per image.
Writes ``OUT/eval/<method>.json`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs import estimation
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.poses import make_transform, matrix_to_pose7
from plausible.pipeline.types import ImageKey

UNSUPPORTED_GAP_M = 0.005  # an object farther than this from everything else floats


def run_settings(out_dir: str | Path) -> tuple[int, bool]:
    """The run seed and ``refine_given_plane`` of the run in ``out_dir`` (its run.json), else the
    defaults (seed 0, refine): the world frame the estimator used is rebuilt from them."""
    path = Path(out_dir) / "run.json"
    try:
        cfg = json.loads(path.read_text())["config"]
        return int(cfg["seed"]), bool(cfg.get("refine_given_plane", True))
    except (OSError, ValueError, KeyError, TypeError):
        return 0, True


def load_image_with_frame(ds: Dataset, key: ImageKey, settings: tuple[int, bool] = (0, True)):
    """An image in the world frame the estimator used (:func:`plausible.jobs.estimation.framed_image`)."""
    return estimation.framed_image(ds, key, *settings)


def evaluate(
    dataset_dir: str, out_dir: str, method: str = "pipf", split: str = "test", plausibility: bool = True
) -> dict:
    """Evaluate ``OUT/bop/<method>_<dataset>-<split>.csv`` against the dataset's ground truth."""
    ds = Dataset(dataset_dir, split)
    info_path = ds.root / "dataset_info.json"
    scenes = json.loads(info_path.read_text()).get("scenes", {}) if info_path.exists() else {}
    csv_path = results_io.bop_csv_path(out_dir, method, ds.name, split)
    rows = results_io.load_bop_csv(csv_path)
    settings = run_settings(out_dir)
    by_image: dict = {}
    for r in rows:
        by_image.setdefault((r["scene_id"], r["im_id"]), []).append(r)
    world = None
    if plausibility:
        from plausible.workers.physics import PhysicsWorld, body_spec_from_model

        world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
    instances, images = [], []
    models: dict = {}
    for (scene_id, im_id), est in sorted(by_image.items()):
        rec = load_image_with_frame(ds, ImageKey(scene_id, im_id), settings)
        meta = scenes.get(str(scene_id), {})
        roles = meta.get("roles", ["object"] * len(rec.gt))
        for e in est:
            if e["obj_id"] not in models:
                models[e["obj_id"]] = ds.load_model(e["obj_id"])
        for ei, gi in pose_errors.match_instances(est, rec.gt):
            e, g, model = est[ei], rec.gt[gi], models[est[ei]["obj_id"]]
            instances.append(
                {
                    "scene_id": scene_id,
                    "im_id": im_id,
                    "obj_id": g.obj_id,
                    "category": meta.get("category", "all"),
                    "role": roles[gi],
                    **pose_errors.instance_errors(e["R"], e["t_m"], g.R_m2c, g.t_m2c_m, model, rec.T_world_cam),
                }
            )
        image = {
            "scene_id": scene_id,
            "im_id": im_id,
            "category": meta.get("category", "all"),
            "time_s": est[0]["time"],
        }
        est_path = results_io.estimates_path(out_dir, scene_id, im_id)
        if est_path.exists():
            er = results_io.load_estimates(est_path)
            image["evaluations"] = int(er[0]["evaluations"] or 0)
            image["iterations"] = int(er[0]["iterations"] or 0)
        if world is not None:
            states = np.stack([matrix_to_pose7(rec.T_world_cam @ make_transform(e["R"], e["t_m"])) for e in est])
            world.set_bodies([body_spec_from_model(models[e["obj_id"]]) for e in est])
            pen = world.penetration_depths(states)
            gaps = world.support_gaps(states)
            after, _, _ = world.project(states)
            disp = np.linalg.norm(after[:, :3] - states[:, :3], axis=1)
            image.update(
                {
                    "max_penetration_mm": float(pen.max() * 1000),
                    "max_displacement_mm": float(disp.max() * 1000),
                    "unsupported": int(np.count_nonzero(gaps > UNSUPPORTED_GAP_M)),
                }
            )
        images.append(image)
    if world is not None:
        world.close()

    def image_summary(group):
        out = {"images": len(group), "time_s_mean": float(np.mean([x["time_s"] for x in group]))}
        if group and "evaluations" in group[0]:
            out["evaluations_mean"] = float(np.mean([x["evaluations"] for x in group]))
        if group and "max_penetration_mm" in group[0]:
            out.update(
                {
                    "max_penetration_mm_mean": float(np.mean([x["max_penetration_mm"] for x in group])),
                    "displacement_1s_mm_mean": float(np.mean([x["max_displacement_mm"] for x in group])),
                    "unsupported_objects": int(sum(x["unsupported"] for x in group)),
                    "implausible_images": int(
                        sum(
                            x["max_penetration_mm"] > 5 or x["max_displacement_mm"] > 10 or x["unsupported"] > 0
                            for x in group
                        )
                    ),
                }
            )
        return out

    cats = sorted({x["category"] for x in instances})
    report = {
        "method": method,
        "dataset": ds.name,
        "split": split,
        "csv": str(csv_path),
        "by_category": {
            c: {
                **pose_errors.summarize([x for x in instances if x["category"] == c]),
                **image_summary([x for x in images if x["category"] == c]),
            }
            for c in cats
        },
        "by_role": {
            k: pose_errors.summarize([x for x in instances if x["role"] == k])
            for k in sorted({x["role"] for x in instances})
        },
        "all": {**pose_errors.summarize(instances), **image_summary(images)},
        "instances": instances,
        "images": images,
    }
    atomic.write_json(Path(out_dir) / "eval" / f"{method}.json", report)
    return report


def format_table(report: dict) -> str:
    """The report as a plain-text table."""
    head = (
        f"{'group':<16} {'n':>3} {'pos cm':>7} {'var':>6} {'roll':>6} {'pitch':>6} {'yaw':>6} {'geo deg':>7} "
        f"{'ADD-S mm':>8} {'<1cm5d':>6} {'pen mm':>6} {'disp mm':>7} {'float':>5}"
    )
    lines = [head]
    groups = (
        [(f"[{k}]", v) for k, v in report["by_category"].items()]
        + list(report["by_role"].items())
        + [("ALL", report["all"])]
    )
    for name, s in groups:
        if not s.get("n"):
            continue
        plaus = (
            f"{s['max_penetration_mm_mean']:>6.1f} {s['displacement_1s_mm_mean']:>7.1f} {s['unsupported_objects']:>5}"
            if "max_penetration_mm_mean" in s
            else ""
        )
        lines.append(
            f"{name:<16} {s['n']:>3} {s['position_cm_mean']:>7.2f} {s['position_cm_var']:>6.1f} "
            f"{s['roll_deg_mean']:>6.1f} {s['pitch_deg_mean']:>6.1f} {s['yaw_deg_mean']:>6.1f} "
            f"{s['rotation_deg_mean']:>7.1f} {s['add_s_mm_mean']:>8.1f} {s['within_1cm_5deg']:>6.0%} {plaus}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None, prog: str = "plausible evaluate") -> int:
    """Command line."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="the estimation job's output directory")
    ap.add_argument("--method", default="pipf", help="the method whose OUT/bop/<method>_*.csv to evaluate")
    ap.add_argument("--split", default="test", help="the dataset's split folder")
    ap.add_argument("--no-plausibility", action="store_true", help="skip the physics checks")
    a = ap.parse_args(argv)
    rep = evaluate(a.dataset, a.out, a.method, a.split, plausibility=not a.no_plausibility)
    print(format_table(rep))
    return 0


if __name__ == "__main__":
    sys.exit(main())
