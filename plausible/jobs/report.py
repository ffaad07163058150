"""The comparison report: Table I for every method beside the paper's values, with plots.

    plausible report --dataset DATASET --out OUT [--methods pipf,pimcpf,pimcmc,pf,icp]

``OUT/<method>/`` holds each method's estimation output (``make compare`` lays it out so).
Writes ``OUT/report/index.md`` and PNG plots beside it: errors per method and category,
convergence (best log-likelihood and position error against particle evaluations), and for
a few images the observed depth beside each method's rendered estimate.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs import evaluate_poses
from plausible.jobs.estimate_poses import METHODS
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.poses import pose7_to_matrix
from plausible.pipeline.types import ImageKey

# The paper's Table I, mean position error (cm) of PI-PF per scene category (a range where the
# paper reports several objects or scenes of the category).
PAPER_POSITION_CM = {"touching": (1.8, 1.8), "stacked": (2.2, 2.2), "slant": (3.1, 4.4), "occluded": (2.8, 4.2)}
METHOD_ORDER = ["pipf", "pimcpf", "pimcmc", "pf", "icp"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fmt(s: dict, key: str, var: str | None = None, digits: int = 2) -> str:
    if not s.get("n"):
        return "-"
    out = f"{s[key]:.{digits}f}"
    return out + (f" ({s[var]:.{digits}f})" if var else "")


def table_one(reports: dict[str, dict], dataset_info: dict) -> str:
    """Markdown Table I: per category and object role, position error mean (variance) and
    roll/pitch/yaw error means, per method, beside the paper's PI-PF position error."""
    methods = [m for m in METHOD_ORDER if m in reports] + [m for m in reports if m not in METHOD_ORDER]
    cats = sorted(
        {c for r in reports.values() for c in r["by_category"]},
        key=lambda c: list(PAPER_POSITION_CM).index(c) if c in PAPER_POSITION_CM else 99,
    )
    head = (
        "| category | object | paper PI-PF pos cm | "
        + " | ".join(f"{m} pos cm (var) | {m} r/p/y deg" for m in methods)
        + " |"
    )
    sep = "|" + "---|" * (3 + 2 * len(methods))
    lines = [head, sep]
    for c in cats:
        roles = sorted({x["role"] for r in reports.values() for x in r["instances"] if x["category"] == c})
        paper = PAPER_POSITION_CM.get(c)
        paper_s = "-" if paper is None else (f"{paper[0]}" if paper[0] == paper[1] else f"{paper[0]}-{paper[1]}")
        for role in roles + ["all"]:
            cells = []
            for m in methods:
                group = [
                    x for x in reports[m]["instances"] if x["category"] == c and (role == "all" or x["role"] == role)
                ]
                s = pose_errors.summarize(group)
                mark = ""
                if paper is not None and s.get("n") and m == "pipf":
                    mark = " ✓" if s["position_cm_mean"] <= paper[1] else " ✗"
                cells.append(_fmt(s, "position_cm_mean", "position_cm_var") + mark)
                cells.append(
                    "-"
                    if not s.get("n")
                    else f"{s['roll_deg_mean']:.1f}/{s['pitch_deg_mean']:.1f}/{s['yaw_deg_mean']:.1f}"
                )
            lines.append(f"| {c} | {role} | {paper_s if role == 'all' else ''} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_table(reports: dict[str, dict]) -> str:
    """Markdown: one row per method over all images."""
    lines = [
        "| method | objects | pos cm mean | pos cm median | geodesic deg mean | ADD-S mm | within 1 cm & 5 deg | "
        "penetration mm | displacement 1 s mm | unsupported | implausible images | s / image | evaluations / image |",
        "|" + "---|" * 13,
    ]
    for m in [m for m in METHOD_ORDER if m in reports] + [m for m in reports if m not in METHOD_ORDER]:
        s = reports[m]["all"]
        nan = float("nan")
        lines.append(
            f"| {m} | {s['n']} | {s['position_cm_mean']:.2f} | {s['position_cm_median']:.2f} | "
            f"{s['rotation_deg_mean']:.1f} | {s['add_s_mm_mean']:.1f} | {s['within_1cm_5deg']:.0%} | "
            f"{s.get('max_penetration_mm_mean', nan):.1f} | "
            f"{s.get('displacement_1s_mm_mean', float('nan')):.1f} | {s.get('unsupported_objects', '-')} | "
            f"{s.get('implausible_images', '-')} / {s.get('images', '-')} | {s.get('time_s_mean', float('nan')):.1f} | "
            f"{s.get('evaluations_mean', float('nan')):.0f} |"
        )
    return "\n".join(lines)


def plot_errors(reports: dict[str, dict], path: Path) -> None:
    """Grouped bars: mean position and rotation error per method and category."""
    plt = _plt()
    methods = [m for m in METHOD_ORDER if m in reports]
    cats = sorted({c for r in reports.values() for c in r["by_category"]})
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    w = 0.8 / max(len(methods), 1)
    for k, (key, label) in enumerate(
        [("position_cm_mean", "position error (cm)"), ("rotation_deg_mean", "rotation error (deg, symmetric)")]
    ):
        ax = axes[k]
        for i, m in enumerate(methods):
            vals = [reports[m]["by_category"].get(c, {}).get(key, np.nan) for c in cats]
            ax.bar(np.arange(len(cats)) + i * w, vals, w, label=m)
        if key == "position_cm_mean":
            ax.plot(
                [j + 0.4 for j, c in enumerate(cats) if c in PAPER_POSITION_CM],
                [PAPER_POSITION_CM[c][1] for c in cats if c in PAPER_POSITION_CM],
                "k_",
                ms=30,
                mew=2,
                label="paper PI-PF",
            )
        ax.set_xticks(np.arange(len(cats)) + 0.4 - w / 2, cats)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def convergence_curves(ds: Dataset, out: Path, method: str) -> dict:
    """Mean over images of the per-pixel best log-likelihood and the mean position error (cm)
    of the best scene so far, against particle evaluations."""
    curves = {"evaluations": [], "loglik": [], "error_cm": []}
    per_image = []
    for tp in sorted((out / method / "traces").glob("*.parquet")):
        rows = results_io.load_traces(tp)
        if not rows:
            continue
        key = ImageKey(rows[0]["scene_id"], rows[0]["im_id"])
        rec = evaluate_poses.load_image_with_frame(ds, key)
        est_rows = results_io.load_estimates(results_io.estimates_path(out / method, key.scene_id, key.im_id))
        obj_ids = [r["obj_id"] for r in est_rows]
        ev, ll, err = [], [], []
        for r in rows:
            states = np.asarray(r["best_state_world"]).reshape(-1, 7)
            T_cam = rec.T_cam_world @ pose7_to_matrix(states)
            est = [{"obj_id": o, "t_m": T[:3, 3]} for o, T in zip(obj_ids, T_cam)]
            pairs = pose_errors.match_instances(est, rec.gt)
            err.append(np.mean([np.linalg.norm(est[e]["t_m"] - rec.gt[g].t_m2c_m) * 100 for e, g in pairs]))
            ev.append(r["evaluations"])
            ll.append(r["best_loglik"])
        per_image.append((np.array(ev), np.array(ll), np.array(err)))
    if not per_image:
        return curves
    grid = np.unique(np.concatenate([p[0] for p in per_image]))
    for g in grid:  # the best so far at each budget: an image that stopped keeps its last value
        curves["evaluations"].append(int(g))
        curves["loglik"].append(
            float(
                np.mean(
                    [
                        p[1][min(np.searchsorted(p[0], g, "right") - 1, len(p[0]) - 1)] if g >= p[0][0] else p[1][0]
                        for p in per_image
                    ]
                )
            )
        )
        curves["error_cm"].append(
            float(
                np.mean(
                    [
                        p[2][min(np.searchsorted(p[0], g, "right") - 1, len(p[0]) - 1)] if g >= p[0][0] else p[2][0]
                        for p in per_image
                    ]
                )
            )
        )
    return curves


def plot_convergence(curves: dict[str, dict], path: Path) -> None:
    """Best log-likelihood and position error against evaluations, one line per method."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for m, c in curves.items():
        if not c["evaluations"]:
            continue
        axes[0].plot(c["evaluations"], c["loglik"], label=m)
        axes[1].plot(c["evaluations"], c["error_cm"], label=m)
    axes[0].set_ylabel("best log-likelihood (mean over images)")
    axes[0].set_yscale("symlog")
    axes[1].set_ylabel("position error of the best scene (cm)")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("particle evaluations")
        ax.grid(alpha=0.3)
    axes[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_depths(ds: Dataset, out: Path, methods: list[str], keys: list[ImageKey], path: Path) -> None:
    """Observed depth beside each method's rendered estimate, for a few images."""
    import trimesh

    from plausible.workers.rendering import Renderer

    plt = _plt()
    renderer = Renderer(640, 480)
    fig, axes = plt.subplots(
        len(keys), 1 + len(methods), figsize=(2.6 * (1 + len(methods)), 2.1 * len(keys)), squeeze=False
    )
    for i, key in enumerate(keys):
        rec = ds.load_image(key)
        obs = rec.depth_m
        valid = obs[obs > 0]
        lo, hi = np.percentile(valid, 1), np.percentile(valid, 99)
        axes[i, 0].imshow(np.where(obs > 0, obs, np.nan), vmin=lo, vmax=hi, cmap="viridis")
        axes[i, 0].set_title(f"observed {key.name}", fontsize=8)
        for j, m in enumerate(methods):
            ax = axes[i, j + 1]
            p = results_io.estimates_path(out / m, key.scene_id, key.im_id)
            rows = results_io.load_estimates(p) if p.exists() else []
            if not rows or rows[0]["status"] != "ok":
                ax.set_title(f"{m}: none", fontsize=8)
                ax.axis("off")
                continue
            meshes, poses = [], []
            for r in rows:
                model = ds.load_model(r["obj_id"])
                meshes.append(trimesh.Trimesh(model.vertices, model.faces, process=False))
                T = np.eye(4)
                T[:3, :3] = np.array(r["R_m2c"]).reshape(3, 3)
                T[:3, 3] = np.array(r["t_m2c_mm"]) / 1000
                poses.append(rec.T_world_cam @ T)
            scene = renderer.make_scene(meshes, rec.intrinsics, rec.T_world_cam)
            depth = renderer.render_depth(scene, np.array(poses))
            ax.imshow(np.where(depth > 0, depth, np.nan), vmin=lo, vmax=hi, cmap="viridis")
            ax.set_title(m, fontsize=8)
        for ax in axes[i]:
            ax.set_xticks([]), ax.set_yticks([])
    renderer.close()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def build_report(dataset_dir: str, out_dir: str, methods: list[str] | None = None, depth_images: int = 4) -> Path:
    """Evaluate every method found under ``OUT/<method>/`` and write ``OUT/report/``."""
    ds = Dataset(dataset_dir)
    out = Path(out_dir)
    found = [m for m in (methods or list(METHODS)) if results_io.bop_csv_path(out / m, m, ds.name, "test").exists()]
    if not found:
        raise FileNotFoundError(f"{out}: no method outputs (expected {out}/<method>/bop/<method>_{ds.name}-test.csv)")
    reports = {m: evaluate_poses.evaluate(dataset_dir, str(out / m), m) for m in found}
    rdir = out / "report"
    rdir.mkdir(parents=True, exist_ok=True)
    plot_errors(reports, rdir / "errors_by_category.png")
    curves = {m: convergence_curves(ds, out, m) for m in found}
    plot_convergence(curves, rdir / "convergence.png")
    info_path = ds.root / "dataset_info.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    first_per_cat, seen = [], set()
    for sid, meta in sorted(info.get("scenes", {}).items(), key=lambda kv: int(kv[0])):
        if meta.get("category") not in seen:
            seen.add(meta.get("category"))
            first_per_cat.append(ImageKey(int(sid), 0))
    keys = (first_per_cat or ds.image_keys())[:depth_images]
    plot_depths(ds, out, found, keys, rdir / "depth_comparison.png")
    md = [
        f"# Pose estimation report: {ds.name}",
        "",
        f"Methods: {', '.join(found)}. Dataset: `{ds.root}` ({len(ds.image_keys())} images). "
        "Errors are against the ground-truth rotation closest to the estimate among each box's symmetries; "
        "roll/pitch/yaw are the angles of the world-frame rotation from the truth to the estimate.",
        "",
        "## Table I",
        "",
        "Position error mean (variance) in cm; ✓/✗: PI-PF at or below the paper's value (the upper end of its range).",
        "",
        table_one(reports, info),
        "",
        "## All images",
        "",
        summary_table(reports),
        "",
        "Plausibility: largest penetration between objects or with the table, largest displacement after 1 s of "
        "simulation from the estimate, objects more than 5 mm above anything that could hold them up (floating). "
        "An image is implausible "
        "with penetration > 5 mm, displacement > 10 mm or a floating object.",
        "",
        "## Plots",
        "",
        "![errors](errors_by_category.png)",
        "",
        "![convergence](convergence.png)",
        "",
        "![depth](depth_comparison.png)",
        "",
    ]
    atomic.write_text(rdir / "index.md", "\n".join(md))
    atomic.write_json(
        rdir / "summary.json",
        {m: {k: v for k, v in r.items() if k not in ("instances", "images")} for m, r in reports.items()}
        | {"convergence": curves},
    )
    return rdir / "index.md"


def main(argv: list[str] | None = None, prog: str = "plausible report") -> int:
    """Command line."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True, help="folder holding one estimation output per method: OUT/<method>/")
    ap.add_argument("--methods", default=None, help="comma-separated (default: every method found)")
    a = ap.parse_args(argv)
    try:
        path = build_report(a.dataset, a.out, a.methods.split(",") if a.methods else None)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
