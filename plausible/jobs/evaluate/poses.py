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

from plausible.datasets import atomic, models_io, results_io
from plausible.datasets.dataset import Dataset, in_shape_frame
from plausible.jobs.common import world_frame
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.transforms import make_transform, matrix_to_pose7
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.types import ImageKey

UNSUPPORTED_GAP_M = 0.005  # an object farther than this from everything else floats
AMBIGUOUS_BELOW = 0.9  # an instance whose confidence is below this could as well be elsewhere
LOW_EXPLAINED = 0.9  # images whose estimate explains less of the depth on the table are listed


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
    """An image in the world frame the estimator used (:func:`plausible.jobs.common.world_frame.framed_image`)."""
    return world_frame.framed_image(ds, key, *settings)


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
    estimates = results_io.estimates_by_image(out_dir)  # the committed estimates, read once
    by_image: dict = {}
    for r in rows:
        by_image.setdefault((r["scene_id"], r["im_id"]), []).append(r)
    world = None
    if plausibility:
        from plausible.workers.physics import PhysicsWorld, body_spec_from_model

        world = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
    instances, images = [], []
    models: dict = {}
    shape_models: dict = {}  # obj_id -> the model in its shape's frame (physics)
    for (scene_id, im_id), est in sorted(by_image.items()):
        rec = load_image_with_frame(ds, ImageKey(scene_id, im_id), settings)
        meta = scenes.get(str(scene_id), {})
        roles = meta.get("roles", ["object"] * len(rec.gt))
        for e in est:
            if e["obj_id"] not in models:
                models[e["obj_id"]] = ds.load_model(e["obj_id"])
        er = estimates.get((scene_id, im_id))
        for ei, gi in pose_errors.match_instances(est, rec.gt):
            e, g, model = est[ei], rec.gt[gi], models[est[ei]["obj_id"]]
            instances.append(
                {
                    "scene_id": scene_id,
                    "im_id": im_id,
                    "obj_id": g.obj_id,
                    "category": meta.get("category", "all"),
                    "role": roles[gi],
                    "confidence": _estimate_row_value(er, e, "confidence"),
                    **pose_errors.instance_errors(
                        e["R"],
                        e["t_m"],
                        g.R_m2c,
                        g.t_m2c_m,
                        model,
                        rec.T_world_cam,
                        models_io.continuous_symmetries(ds.models_info.get(g.obj_id, {})),
                    ),
                }
            )
        image = {
            "scene_id": scene_id,
            "im_id": im_id,
            "category": meta.get("category", "all"),
            "time_s": est[0]["time"],
        }
        if er:
            image["evaluations"] = int(er[0]["evaluations"] or 0)
            image["iterations"] = int(er[0]["iterations"] or 0)
            image["explained_share"] = er[0].get("explained_share")
        if world is not None:
            # physics in each shape's own frame: a box model turned against its sides is still an exact box
            for e in est:
                if e["obj_id"] not in shape_models:
                    shape_models[e["obj_id"]] = in_shape_frame(models[e["obj_id"]])
            shapes = [shape_models[e["obj_id"]] for e in est]
            states = np.stack(
                [
                    matrix_to_pose7(m.T_model_to_shape(rec.T_world_cam @ make_transform(e["R"], e["t_m"])))
                    for m, e in zip(shapes, est)
                ]
            )
            world.set_bodies([body_spec_from_model(m) for m in shapes])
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
        shares = [x["explained_share"] for x in group if x.get("explained_share") is not None]
        if shares:
            out["explained_share_mean"] = float(np.mean(shares))
            out["explained_share_min"] = float(np.min(shares))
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
                **confidence_summary([x for x in instances if x["category"] == c]),
                **image_summary([x for x in images if x["category"] == c]),
            }
            for c in cats
        },
        "by_role": {
            k: {
                **pose_errors.summarize([x for x in instances if x["role"] == k]),
                **confidence_summary([x for x in instances if x["role"] == k]),
            }
            for k in sorted({x["role"] for x in instances})
        },
        "all": {**pose_errors.summarize(instances), **confidence_summary(instances), **image_summary(images)},
        "instances": instances,
        "images": images,
    }
    atomic.write_json(Path(out_dir) / "eval" / f"{method}.json", report)
    return report


def _estimate_row_value(rows: list[dict] | None, bop_row: dict, field: str):
    """``field`` of the estimates row a BOP CSV row came from (same obj_id, nearest translation);
    None when there is none or it has no value."""
    cands = [r for r in rows or [] if r.get("status") == "ok" and r.get("obj_id") == bop_row["obj_id"]]
    if not cands:
        return None
    t_mm = np.asarray(bop_row["t_m"]) * 1000.0
    best = min(cands, key=lambda r: float(np.linalg.norm(np.asarray(r["t_m2c_mm"]) - t_mm)))
    return best.get(field)


def confidence_summary(group: list[dict]) -> dict:
    """Mean confidence of the instances that have one, and how many are below 0.9 (ambiguous)."""
    c = [x["confidence"] for x in group if x.get("confidence") is not None]
    if not c:
        return {}
    return {"confidence_mean": float(np.mean(c)), "ambiguous": int(sum(v < AMBIGUOUS_BELOW for v in c))}


def format_table(report: dict) -> str:
    """The report as a plain-text table."""
    head = (
        f"{'group':<16} {'n':>3} {'pos cm':>7} {'var':>6} {'roll':>6} {'pitch':>6} {'yaw':>6} {'geo deg':>7} "
        f"{'ADD-S mm':>8} {'<1cm5d':>6} {'conf':>5} {'amb':>4} {'expl':>5} {'pen mm':>6} {'disp mm':>7} {'float':>5}"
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
        conf = f"{s['confidence_mean']:>5.2f} {s['ambiguous']:>4}" if "confidence_mean" in s else f"{'-':>5} {'-':>4}"
        expl = f"{s['explained_share_mean']:>5.0%}" if "explained_share_mean" in s else f"{'-':>5}"
        lines.append(
            f"{name:<16} {s['n']:>3} {s['position_cm_mean']:>7.2f} {s['position_cm_var']:>6.1f} "
            f"{s['roll_deg_mean']:>6.1f} {s['pitch_deg_mean']:>6.1f} {s['yaw_deg_mean']:>6.1f} "
            f"{s['rotation_deg_mean']:>7.1f} {s['add_s_mm_mean']:>8.1f} {s['within_1cm_5deg']:>6.0%} "
            f"{conf} {expl} {plaus}"
        )
    low = sorted(
        (x for x in report.get("images", []) if x.get("explained_share") is not None),
        key=lambda x: x["explained_share"],
    )
    low = [x for x in low if x["explained_share"] < LOW_EXPLAINED]
    lines.append(
        "conf: mean confidence of the instances' places, amb: instances below "
        f"{AMBIGUOUS_BELOW:.0%} (another place explains the depth almost as well); expl: share of the "
        "observed points on the table within 1 cm of the estimate (per image in the JSON)"
    )
    if low:
        shown = ", ".join(f"{x['scene_id']:06d}_{x['im_id']:06d} {x['explained_share']:.0%}" for x in low[:12])
        more = f" and {len(low) - 12} more" if len(low) > 12 else ""
        lines.append(f"images explained below {LOW_EXPLAINED:.0%}: {shown}{more}")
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
