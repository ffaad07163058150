"""The report's plots of errors and convergence: errors per method and category (median and
interquartile range over objects, the paper's values, the goal), and the best log-likelihood and
position error against particle evaluations (mean over images, from the runs' traces).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plausible.datasets import results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.evaluate.report_tables import (
    GOAL_POSITION_CM,
    GOAL_ROTATION_DEG,
    METHOD_ORDER,
    PAPER_POSITION_CM,
    ordered_categories,
    ordered_methods,
)
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.transforms import pose7_to_matrix
from plausible.pipeline.types import ImageKey


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _method_colors(methods: list[str]) -> dict[str, str]:
    """One fixed colour per method, the same in every plot."""
    palette = ["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9"]
    known = {m: palette[i] for i, m in enumerate(METHOD_ORDER)}
    extra = iter(palette[len(METHOD_ORDER) :] * 4)
    return {m: known[m] if m in known else next(extra) for m in methods}


def error_values(reports: dict[str, dict], key: str) -> dict[str, dict[str, np.ndarray]]:
    """{method: {category: per-object values of ``key``}} (e.g. ``position_error_cm``)."""
    return {
        m: {
            c: np.array([x[key] for x in r["instances"] if x["category"] == c], np.float64)
            for c in {x["category"] for x in r["instances"]}
        }
        for m, r in reports.items()
    }


ERROR_PANELS = (  # (instance key, axis label, goal, the floor values are drawn at)
    ("position_error_cm", "position error (cm)", GOAL_POSITION_CM, 0.01),
    ("rotation_error_deg", "rotation error, symmetric geodesic (deg)", GOAL_ROTATION_DEG, 0.01),
)


def plot_errors(reports: dict[str, dict], path: Path) -> None:
    """Per category and method, on log axes: each object's position and geodesic rotation error
    as a dot, their median as a marker and interquartile range as an error bar; the goal as a
    dashed line and the paper's PI-PF position error as a black line (a grey band for a range)."""
    plt = pyplot()
    methods = ordered_methods(reports)
    cats = ordered_categories({x["category"] for r in reports.values() for x in r["instances"]})
    n_cat = {c: max(sum(x["category"] == c for x in r["instances"]) for r in reports.values()) for c in cats}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for ax, (key, label, goal, floor) in zip(axes, ERROR_PANELS):
        values = error_values(reports, key)
        everything = [v for per in values.values() for v in per.values()]
        low = min([float(np.min(v)) for v in everything if v.size] + [goal])
        _draw_errors(ax, values, methods, cats, floor)
        ax.axhline(goal, color="k", ls="--", lw=1, label=f"goal: {GOAL_POSITION_CM:g} cm, {GOAL_ROTATION_DEG:g} deg")
        if key == "position_error_cm":
            _draw_paper_positions(ax, cats)
        _style_error_axis(ax, cats, n_cat, label, max(floor, 0.6 * low))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), frameon=False, fontsize=9)
    fig.text(
        0.5,
        0.005,
        "dots: single objects (errors below 0.01 drawn at 0.01); n: objects per category; Table I gives the means",
        ha="center",
        fontsize=8,
        color="0.3",
    )
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_errors(ax, values: dict, methods: list[str], cats: list[str], floor: float) -> None:
    """Per method and category (methods side by side within a category's slot): each object's
    value (at least ``floor``) as a dot, the median as a diamond with the interquartile range;
    each method labelled once for the legend."""
    colors = _method_colors(methods)
    w = 0.8 / max(len(methods), 1)
    x0 = np.arange(len(cats))
    labelled: set[str] = set()
    for i, m in enumerate(methods):
        xs = x0 + (i - (len(methods) - 1) / 2) * w
        for x, c in zip(xs, cats):
            v = np.maximum(values[m].get(c, np.array([])), floor)
            if not v.size:
                continue
            jitter = (np.arange(len(v)) - (len(v) - 1) / 2) * (0.7 * w / max(len(v), 2))
            ax.plot(x + jitter, v, "o", ms=3, color=colors[m], alpha=0.45, mew=0, zorder=2)
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            ax.errorbar(
                [x],
                [med],
                yerr=[[med - q1], [q3 - med]],
                fmt="D",
                ms=6,
                color=colors[m],
                mec="k",
                mew=0.6,
                ecolor="k",
                elinewidth=1.2,
                capsize=3,
                zorder=3,
                label=m if m not in labelled else None,
            )
            labelled.add(m)


def _draw_paper_positions(ax, cats: list[str]) -> None:
    """The paper's PI-PF position error across each category's slot: a black line, two with a
    grey band between them where the paper gives a range."""
    first = True
    for j, c in enumerate(cats):
        if c not in PAPER_POSITION_CM:
            continue
        lo, hi = PAPER_POSITION_CM[c]
        if hi > lo:
            ax.fill_between([j - 0.45, j + 0.45], lo, hi, color="0.6", alpha=0.35, lw=0, zorder=1)
        for v in sorted({lo, hi}):
            ax.plot([j - 0.45, j + 0.45], [v, v], "k-", lw=2, zorder=1, label="paper PI-PF" if first else None)
            first = False


def _style_error_axis(ax, cats: list[str], n_cat: dict, label: str, bottom: float) -> None:
    """Category separators, the log scale from ``bottom`` with plain tick labels, the category
    ticks with their object counts, the labels, title and grid."""
    for j in range(len(cats) - 1):
        ax.axvline(j + 0.5, color="0.85", lw=0.8, zorder=0)
    ax.set_yscale("log")
    ax.set_ylim(bottom, None)
    ax.yaxis.set_major_formatter(_plain_log_formatter())
    ax.set_xticks(np.arange(len(cats)), [f"{c}\n(n={n_cat[c]})" for c in cats])
    ax.set_xlim(-0.5, len(cats) - 0.5)
    ax.set_ylabel(label + ", log scale")
    ax.set_title(f"{label.split(' (')[0].split(',')[0]} per object: median and interquartile range", fontsize=10)
    ax.grid(axis="y", which="major", alpha=0.35)
    ax.grid(axis="y", which="minor", alpha=0.12)


def _plain_log_formatter():
    """Log-axis tick labels as plain numbers (0.1, 1, 10) rather than powers of ten."""
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(lambda v, _: f"{v:g}")


def _best_so_far(evaluations: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``values`` (recorded after ``evaluations``, increasing) at each budget of ``grid``: the last
    one recorded at or below it; the first one for budgets before the first record."""
    i = np.searchsorted(evaluations, grid, side="right") - 1
    return values[np.clip(i, 0, len(values) - 1)]


def convergence_curves(ds: Dataset, out: Path, method: str) -> dict:
    """Mean over images of the best log-likelihood so far and of the mean position error (cm) of
    the objects of the best scene so far, against particle evaluations (``images``: how many)."""
    curves = {"evaluations": [], "loglik": [], "error_cm": [], "images": 0}
    per_image = []
    settings = evaluate_poses.run_settings(out / method)  # the traces' states are in its world frame
    traces: dict = {}
    for r in results_io.load_all_traces(out / method):
        traces.setdefault((r["scene_id"], r["im_id"]), []).append(r)
    estimates = results_io.estimates_by_image(out / method)
    for (scene_id, im_id), rows in sorted(traces.items()):
        key = ImageKey(scene_id, im_id)
        rec = evaluate_poses.load_image_with_frame(ds, key, settings)
        est_rows = estimates.get((scene_id, im_id), [])
        obj_ids = [r["obj_id"] for r in est_rows]
        ev, ll, err = [], [], []
        for r in sorted(rows, key=lambda r: r["evaluations"]):
            states = np.asarray(r["best_state_world"]).reshape(-1, 7)
            T_cam = rec.T_cam_world @ pose7_to_matrix(states)
            est = [{"obj_id": o, "t_m": T[:3, 3]} for o, T in zip(obj_ids, T_cam)]
            pairs = pose_errors.match_instances(est, rec.gt)
            if not pairs:
                continue
            err.append(np.mean([np.linalg.norm(est[e]["t_m"] - rec.gt[g].t_m2c_m) * 100 for e, g in pairs]))
            ev.append(r["evaluations"])
            ll.append(r["best_loglik"])
        if ev:
            per_image.append((np.array(ev), np.array(ll), np.array(err)))
    if not per_image:
        return curves
    grid = np.unique(np.concatenate([p[0] for p in per_image]))
    curves["evaluations"] = [int(g) for g in grid]
    curves["loglik"] = np.mean([_best_so_far(p[0], p[1], grid) for p in per_image], axis=0).tolist()
    curves["error_cm"] = np.mean([_best_so_far(p[0], p[2], grid) for p in per_image], axis=0).tolist()
    curves["images"] = len(per_image)
    return curves


def plot_convergence(curves: dict[str, dict], path: Path) -> None:
    """Mean over images of the best log-likelihood and of the position error against particle
    evaluations, one line per method; a method with a single evaluation (ICP) is one marker."""
    from matplotlib.ticker import MaxNLocator

    plt = pyplot()
    methods = ordered_methods(curves)
    colors = _method_colors(methods)
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.6))
    images = max([c.get("images", 0) for c in curves.values()] + [0])
    max_ev = max([max(c["evaluations"]) for c in curves.values() if c["evaluations"]] + [1])
    for m in methods:
        c = curves[m]
        if not c["evaluations"]:
            continue
        if len(c["evaluations"]) == 1:
            kw = {"ls": "none", "marker": "*", "ms": 14, "mec": "k", "mew": 0.6, "clip_on": False, "zorder": 4}
            label = f"{m} ({c['evaluations'][0]} evaluation{'s' if c['evaluations'][0] != 1 else ''})"
        else:
            kw, label = {"lw": 1.8, "drawstyle": "steps-post"}, m
        axes[0].plot(c["evaluations"], c["loglik"], color=colors[m], label=label, **kw)
        axes[1].plot(c["evaluations"], c["error_cm"], color=colors[m], label=label, **kw)
    axes[0].set_ylabel("best log-likelihood so far")
    axes[0].set_title(f"best log-likelihood so far, mean over {images} images", fontsize=10)
    axes[1].set_ylabel("position error of the best scene so far (cm)")
    axes[1].set_title(
        f"position error of the best scene so far, mean over objects, then over {images} images", fontsize=10
    )
    axes[1].axhline(GOAL_POSITION_CM, color="k", ls="--", lw=1, label=f"goal ({GOAL_POSITION_CM:g} cm)")
    axes[1].set_ylim(bottom=0)
    for ax in axes:
        ax.set_xlabel("particle evaluations per image")
        ax.set_xlim(left=-0.02 * max_ev)
        ax.yaxis.set_major_locator(MaxNLocator(nbins=7, steps=[1, 2, 2.5, 5, 10]))
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


ERRORS_PLOT_LEGEND = (
    "Errors per category (log scale): diamonds are the median over the category's objects, error bars the "
    "interquartile range, dots single objects (Table I gives the means); dashed: the goal; black: the paper's "
    "PI-PF position error (grey band: its range)."
)


def convergence_legend(curves: dict[str, dict]) -> str:
    """The caption of the convergence plot: what it shows, the methods drawn as a star (one
    evaluation) and those not drawn (no traces)."""
    found = list(curves)
    single = [m for m in found if len(curves[m]["evaluations"]) == 1]
    untraced = [m for m in found if not curves[m]["evaluations"]]
    return (
        "Convergence: the best log-likelihood found so far and the position error of that best scene, each the "
        "mean over images, against the particle evaluations spent on the image"
        + (
            f"; {', '.join(single)} spend{'s' if len(single) == 1 else ''} one evaluation, drawn as a star."
            if single
            else "."
        )
        + (f" No traces, so not drawn: {', '.join(untraced)}." if untraced else "")
    )
