"""Pose-estimation accuracy per scene category from a BOP results CSV and the dataset's ground truth.

    python -m jobs.evaluate_poses --dataset DATASET --out OUT [--method pipf]

Position error (cm) and rotation error (deg, modulo each model's discrete symmetries) per
category and per object role (from ``dataset_info.json`` when the generator wrote it),
written to ``OUT/eval/<method>.json`` and printed as a table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from datasets import atomic, bop_io, results_io
from datasets.dataset import Dataset
from pipeline.symmetry import symmetric_rotation_error


def evaluate(dataset_dir: str, out_dir: str, method: str = "pipf", split: str = "test") -> dict:
    """Per-instance errors and per-category / per-role means."""
    ds = Dataset(dataset_dir, split)
    info = json.loads((ds.root / "dataset_info.json").read_text()) if (ds.root / "dataset_info.json").exists() else {}
    scenes = info.get("scenes", {})
    rows = results_io.load_bop_csv(results_io.bop_csv_path(out_dir, method, ds.name, split))
    by_image: dict = {}
    for r in rows:
        by_image.setdefault((r["scene_id"], r["im_id"]), []).append(r)
    instances = []
    for (scene_id, im_id), est in sorted(by_image.items()):
        gt = bop_io.load_scene_gt(ds.scene_dir(scene_id) / "scene_gt.json").get(im_id, [])
        meta = scenes.get(str(scene_id), {})
        used = set()
        for gi, g in enumerate(gt):
            cands = [i for i, e in enumerate(est) if e["obj_id"] == g.obj_id and i not in used]
            if not cands:
                continue
            i = min(cands, key=lambda i: np.linalg.norm(est[i]["t_m"] - g.t_m2c_m))
            used.add(i)
            model = ds.load_model(g.obj_id)
            syms = np.array([np.eye(3)] + [s[:3, :3] for s in model.symmetries])
            instances.append({
                "scene_id": scene_id, "im_id": im_id, "obj_id": g.obj_id,
                "category": meta.get("category", "all"),
                "role": meta.get("roles", ["object"] * len(gt))[gi],
                "position_error_cm": float(np.linalg.norm(est[i]["t_m"] - g.t_m2c_m) * 100),
                "rotation_error_deg": float(np.degrees(symmetric_rotation_error(est[i]["R"], g.R_m2c, syms))),
                "time_s": est[i]["time"]})
    def summarize(group):
        p = np.array([x["position_error_cm"] for x in group])
        r = np.array([x["rotation_error_deg"] for x in group])
        return {"n": len(group), "position_cm_mean": float(p.mean()), "position_cm_var": float(p.var()),
                "position_cm_median": float(np.median(p)), "rotation_deg_mean": float(r.mean()),
                "rotation_deg_median": float(np.median(r)),
                "within_1cm_5deg": float(np.mean((p < 1) & (r < 5)))}
    cats = sorted({x["category"] for x in instances})
    report = {"method": method, "instances": instances,
              "by_category": {c: summarize([x for x in instances if x["category"] == c]) for c in cats},
              "by_role": {k: summarize([x for x in instances if x["role"] == k])
                          for k in sorted({x["role"] for x in instances})},
              "all": summarize(instances) if instances else {}}
    atomic.write_json(Path(out_dir) / "eval" / f"{method}.json", report)
    return report


def main(argv: list[str] | None = None) -> int:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--method", default="pipf")
    ap.add_argument("--split", default="test")
    a = ap.parse_args(argv)
    rep = evaluate(a.dataset, a.out, a.method, a.split)
    print(f"{'group':<16} {'n':>3} {'pos cm mean':>11} {'median':>7} {'rot deg mean':>12} {'median':>7} {'<1cm&5deg':>9}")
    for name, s in list(rep["by_category"].items()) + list(rep["by_role"].items()) + [("ALL", rep["all"])]:
        print(f"{name:<16} {s['n']:>3} {s['position_cm_mean']:>11.2f} {s['position_cm_median']:>7.2f} "
              f"{s['rotation_deg_mean']:>12.1f} {s['rotation_deg_median']:>7.1f} {s['within_1cm_5deg']:>9.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
