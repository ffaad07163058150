"""The comparison report: Table I for every method beside the paper's values, with plots.

    plausible report --dataset DATASET --out OUT [--methods pipf,pimcpf,pimcmc,pf,icp]

``OUT/<method>/`` holds each method's estimation output (``make compare`` lays it out so).
Writes ``OUT/report/index.md`` and PNG plots beside it: errors per method and category (median
and interquartile range over objects), convergence (mean over images of the best log-likelihood
and of the position error against particle evaluations), and for one image per category the
observed depth beside each method's rendered estimate, with the residual (rendered - observed).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.common import cli
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.geometry.transforms import pose7_to_matrix
from plausible.pipeline.pose.methods import METHODS
from plausible.pipeline.types import ImageKey

# The paper's Table I, mean position error (cm) of PI-PF per scene category (a range where the
# paper reports several objects or scenes of the category). The split of a range over the
# category's objects is not recorded here, so every object row of the category shows the range.
PAPER_POSITION_CM = {"touching": (1.8, 1.8), "stacked": (2.2, 2.2), "slant": (3.1, 4.4), "occluded": (2.8, 4.2)}
METHOD_ORDER = list(METHODS)  # the registry's order
# the paper's, then the generator's extra and its harder ones
CATEGORY_ORDER = ["touching", "stacked", "slant", "occluded", "clutter", "clutter6", "clutter8", "mixed"]
GOAL_POSITION_CM = 1.0  # the project's goal: an estimate within 1 cm ...
GOAL_ROTATION_DEG = 5.0  # ... and 5 degrees (symmetric geodesic rotation error) of the truth
RESIDUAL_CLIP_CM = 5.0  # the residual colour scale saturates here
PASS, FAIL = "✓", "✗"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def ordered_methods(methods) -> list[str]:
    """``methods`` in :data:`METHOD_ORDER`, then any others in the order given."""
    methods = list(methods)
    return [m for m in METHOD_ORDER if m in methods] + [m for m in methods if m not in METHOD_ORDER]


def ordered_categories(categories) -> list[str]:
    """``categories`` in the paper's order (:data:`CATEGORY_ORDER`), then any others alphabetically."""
    cats = set(categories)
    return [c for c in CATEGORY_ORDER if c in cats] + sorted(cats - set(CATEGORY_ORDER))


def category_roles(category: str, dataset_info: dict, instances: list[dict]) -> list[str]:
    """The object roles of ``category`` present in ``instances``: in the order the generator lists
    them in ``dataset_info`` (e.g. stacked: bottom, top), then any others alphabetically."""
    present = {x["role"] for x in instances if x["category"] == category}
    order: list[str] = []
    for _, meta in sorted(dataset_info.get("scenes", {}).items(), key=lambda kv: int(kv[0])):
        if meta.get("category") == category:
            for r in meta.get("roles", []):
                if r in present and r not in order:
                    order.append(r)
    return order + sorted(present - set(order))


def paper_cell(category: str) -> str:
    """The paper's PI-PF position error (cm) of ``category`` as a table cell: ``-`` if it has none."""
    paper = PAPER_POSITION_CM.get(category)
    if paper is None:
        return "-"
    return f"{paper[0]}" if paper[0] == paper[1] else f"{paper[0]}-{paper[1]}"


def passes(s: dict) -> bool:
    """Whether a :func:`pose_errors.summarize` group meets the goal: mean position error at most
    :data:`GOAL_POSITION_CM` and mean geodesic rotation error at most :data:`GOAL_ROTATION_DEG`."""
    return bool(
        s.get("n") and s["position_cm_mean"] <= GOAL_POSITION_CM and s["rotation_deg_mean"] <= GOAL_ROTATION_DEG
    )


def table_rows(reports: dict[str, dict], dataset_info: dict) -> list[dict]:
    """The rows of Table I in display order.

    Parameters
    ----------
    reports : {method: :func:`evaluate_poses.evaluate` result}
    dataset_info : the dataset's ``dataset_info.json`` (``{}`` without one): the roles' order

    Returns
    -------
    list of dict
        ``category``, ``object`` (a role, or ``all`` for the whole category; a category of one
        role has only its ``all`` row), ``n`` (objects in the group, the most of any method),
        ``paper`` (the cell text of the paper's value) and ``stats`` ({method:
        :func:`pose_errors.summarize` of the group}).
    """
    methods = ordered_methods(reports)
    instances = [x for m in methods for x in reports[m]["instances"]]
    rows = []
    for c in ordered_categories({x["category"] for x in instances}):
        roles = category_roles(c, dataset_info, instances)
        for role in (roles if len(roles) > 1 else []) + ["all"]:
            stats = {
                m: pose_errors.summarize(
                    [x for x in reports[m]["instances"] if x["category"] == c and role in ("all", x["role"])]
                )
                for m in methods
            }
            rows.append(
                {
                    "category": c,
                    "object": role,
                    "n": max(s["n"] for s in stats.values()),
                    "paper": paper_cell(c),
                    "stats": stats,
                }
            )
    return rows


def position_cell(s: dict) -> str:
    """Pass mark, mean position error (cm) and its variance (``-`` unless there are 2 or more objects)."""
    if not s.get("n"):
        return "-"
    var = f"{s['position_cm_var']:.2f}" if s["n"] > 1 else "-"
    return f"{PASS if passes(s) else FAIL} {s['position_cm_mean']:.2f} ({var})"


def rotation_cell(s: dict, n_row: int) -> str:
    """Mean roll/pitch/yaw errors and, in brackets, the mean geodesic error (deg); the method's own
    object count where it differs from the row's."""
    if not s.get("n"):
        return "-"
    out = f"{s['roll_deg_mean']:.1f}/{s['pitch_deg_mean']:.1f}/{s['yaw_deg_mean']:.1f} ({s['rotation_deg_mean']:.1f})"
    return out + (f" n={s['n']}" if s["n"] != n_row else "")


def table_one(reports: dict[str, dict], dataset_info: dict) -> str:
    """Markdown Table I: per category and object role, the object count, the paper's PI-PF
    position error, and per method a pass mark, position error mean (variance) and rotation
    error means."""
    methods = ordered_methods(reports)
    head = (
        "| category | object | n | paper PI-PF pos cm | "
        + " | ".join(f"{m} pos cm (var) | {m} r/p/y (geo) deg" for m in methods)
        + " |"
    )
    lines = [head, "|" + "---|" * (4 + 2 * len(methods))]
    previous = None
    for row in table_rows(reports, dataset_info):
        cells = []
        for m in methods:
            cells += [position_cell(row["stats"][m]), rotation_cell(row["stats"][m], row["n"])]
        cat = row["category"] if row["category"] != previous else ""
        previous = row["category"]
        lines.append(f"| {cat} | {row['object']} | {row['n']} | {row['paper']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TABLE_ONE_LEGEND = (
    f"n: objects in the group. Position error: mean (variance) in cm, the variance only where n > 1. "
    f"r/p/y (geo): mean roll / pitch / yaw errors and, in brackets, the mean symmetric geodesic rotation "
    f"error, in degrees. {PASS}: the group's mean position error is at most {GOAL_POSITION_CM:g} cm and its mean "
    f"geodesic rotation error at most {GOAL_ROTATION_DEG:g} deg (the project's goal); {FAIL}: not. "
    "A category of one kind of object has only its `all` row. Paper: PI-PF's mean position error in the paper's "
    "Table I for the category, a range where the paper reports several objects of it (shown on each of its rows)."
)


def summary_table(reports: dict[str, dict]) -> str:
    """Markdown: one row per method over all images."""
    lines = [
        "| method | objects | pos cm mean | pos cm median | geodesic deg mean | ADD-S mm | within 1 cm & 5 deg | "
        "confidence | ambiguous | depth explained | "
        "penetration mm | displacement 1 s mm | unsupported | implausible images | s / image | evaluations / image |",
        "|" + "---|" * 16,
    ]
    nan = float("nan")
    for m in ordered_methods(reports):
        s = reports[m]["all"]
        if not s.get("n"):
            lines.append(f"| {m} | 0 |" + " - |" * 14)
            continue
        conf = f"{s['confidence_mean']:.2f} | {s['ambiguous']}" if "confidence_mean" in s else "- | -"
        expl = (
            f"{s['explained_share_mean']:.0%} (min {s['explained_share_min']:.0%})"
            if "explained_share_mean" in s
            else "-"
        )
        lines.append(
            f"| {m} | {s['n']} | {s['position_cm_mean']:.2f} | {s['position_cm_median']:.2f} | "
            f"{s['rotation_deg_mean']:.1f} | {s['add_s_mm_mean']:.1f} | {s['within_1cm_5deg']:.0%} | "
            f"{conf} | {expl} | "
            f"{s.get('max_penetration_mm_mean', nan):.1f} | "
            f"{s.get('displacement_1s_mm_mean', nan):.1f} | {s.get('unsupported_objects', '-')} | "
            f"{s.get('implausible_images', '-')} / {s.get('images', '-')} | {s.get('time_s_mean', nan):.1f} | "
            f"{s.get('evaluations_mean', nan):.0f} |"
        )
    return "\n".join(lines)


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
    plt = _plt()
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

    plt = _plt()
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


def _estimates_of(run_dir: Path) -> dict:
    """A run's committed estimates by image, read once per run folder and manifest state."""
    manifest = run_dir / "manifest.jsonl"
    stamp = manifest.stat().st_mtime_ns if manifest.exists() else None
    key = (str(run_dir), stamp)
    if key not in _ESTIMATES_CACHE:
        _ESTIMATES_CACHE[key] = results_io.estimates_by_image(run_dir)
    return _ESTIMATES_CACHE[key]


_ESTIMATES_CACHE: dict = {}  # (run folder, manifest mtime) -> estimates by image


def _estimate_poses(out: Path, method: str, key: ImageKey) -> list[dict] | None:
    """A method's ok rows of one image (``obj_id``, ``T_cam_obj`` (4, 4)), None without any."""
    rows = _estimates_of(out / method).get((key.scene_id, key.im_id), [])
    if not rows or rows[0]["status"] != "ok":
        return None
    return [
        {
            "obj_id": r["obj_id"],
            "T_cam_obj": _transform(np.array(r["R_m2c"]).reshape(3, 3), np.array(r["t_m2c_mm"]) / 1000),
        }
        for r in rows
    ]


class _DepthRenderer:
    """Depth of posed objects on the table: exact ray casting when every model is a box, pyrender otherwise."""

    def __init__(self, ds: Dataset):
        self.ds = ds
        self._pyrender = None

    def table(self, rec) -> np.ndarray:
        """Depth (h, w) m of the table alone (0 where a ray misses it)."""
        from plausible.pipeline.geometry import raycast

        return raycast.table_depth(raycast.RayGrid.of(rec.intrinsics), rec.T_cam_world, raycast.TABLE_HALF_SIZE_M)

    def render(self, rec, objects: list[dict]) -> np.ndarray:
        """Depth (h, w) float32 m of ``objects`` (``obj_id``, ``T_cam_obj`` (4, 4)) on the table."""
        from plausible.pipeline.geometry import raycast

        models = [self.ds.load_model(o["obj_id"]) for o in objects]
        T_cam_obj = np.array([o["T_cam_obj"] for o in objects])
        if all(m.is_box for m in models):
            rays = raycast.RayGrid.of(rec.intrinsics)
            return raycast.boxes_depth(self.table(rec), rays, T_cam_obj, np.array([m.half_extents for m in models]))
        import trimesh

        from plausible.workers.rendering import Renderer

        if self._pyrender is None:
            self._pyrender = Renderer(rec.intrinsics.width, rec.intrinsics.height)
        meshes = [trimesh.Trimesh(m.vertices, m.faces, process=False) for m in models]
        scene = self._pyrender.make_scene(meshes, rec.intrinsics, rec.T_world_cam)
        return np.asarray(self._pyrender.render_depth(scene, rec.T_world_cam @ T_cam_obj), np.float32)

    def close(self) -> None:
        if self._pyrender is not None:
            self._pyrender.close()
            self._pyrender = None


def objects_mask(depth_m: np.ndarray, table_m: np.ndarray, margin_m: float = 0.003) -> np.ndarray:
    """(h, w) bool: pixels of a rendered depth that show an object, nearer than the table by ``margin_m``."""
    return (depth_m > 0) & ((table_m <= 0) | (depth_m < table_m - margin_m))


def crop_window(mask: np.ndarray, pad_px: int = 20, aspect: float = 4 / 3) -> tuple[slice, slice]:
    """Rows and columns of a window around the true pixels of ``mask`` (h, w), padded by ``pad_px``
    and widened to ``aspect`` (width / height) inside the image; the whole image when none is true."""
    h, w = mask.shape
    if not mask.any():
        return slice(0, h), slice(0, w)
    vs, us = np.nonzero(mask)
    v0, v1 = vs.min() - pad_px, vs.max() + 1 + pad_px
    u0, u1 = us.min() - pad_px, us.max() + 1 + pad_px
    ch, cw = v1 - v0, u1 - u0
    if cw < aspect * ch:
        u0, u1 = u0 - (aspect * ch - cw) / 2, u1 + (aspect * ch - cw) / 2
    else:
        v0, v1 = v0 - (cw / aspect - ch) / 2, v1 + (cw / aspect - ch) / 2

    def fit(a: float, b: float, n: int) -> slice:
        a, b = int(round(a)), int(round(b))
        if b - a >= n:
            return slice(0, n)
        shift = max(0, -a) - max(0, b - n)
        return slice(a + shift, b + shift)

    return fit(v0, v1, h), fit(u0, u1, w)


def plot_depths(
    ds: Dataset, out: Path, methods: list[str], keys: list[ImageKey], path: Path, labels: dict | None = None
) -> None:
    """For each image, cropped to its objects (true and estimated): the observed depth beside each
    method's rendered estimate (one shared colour scale, m), and below each estimate its residual,
    rendered - observed (cm, diverging, clipped to +-:data:`RESIDUAL_CLIP_CM`; grey where either
    has no depth), titled with its mean absolute value over the pixels of the true or estimated objects."""
    plt = _plt()
    methods = ordered_methods(methods)
    panels = depth_panels(ds, out, methods, keys)
    observed = np.concatenate([o[o > 0] for _, o, _ in panels] + [np.zeros(0)])
    depth_range = (np.percentile(observed, 1), np.percentile(observed, 99)) if observed.size else (0.0, 1.0)
    depth_cmap = plt.get_cmap("viridis").copy()
    depth_cmap.set_bad("white")
    res_cmap = plt.get_cmap("RdBu_r").copy()
    res_cmap.set_bad("0.7")
    layout = _DepthLayout(len(panels), 1 + len(methods))
    fig, axes = plt.subplots(2 * len(panels), layout.ncol, figsize=(layout.fig_w, layout.fig_h), squeeze=False)
    depth_im = res_im = None
    for i, (key, obs, rendered) in enumerate(panels):
        label = (labels or {}).get(key)
        depth_im = _draw_observed(axes[2 * i][0], axes[2 * i + 1][0], key, obs, depth_range, depth_cmap, label)
        for j, m in enumerate(methods):
            top, bottom = axes[2 * i][j + 1], axes[2 * i + 1][j + 1]
            im = _draw_estimate(top, bottom, m, obs, rendered[m], depth_range, (depth_cmap, res_cmap))
            res_im = im if im is not None else res_im
        for ax in list(axes[2 * i]) + list(axes[2 * i + 1]):
            ax.set_xticks([]), ax.set_yticks([])
    _finish_depth_figure(fig, layout, depth_im, res_im)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def depth_panels(ds: Dataset, out: Path, methods: list[str], keys: list[ImageKey]) -> list[tuple]:
    """Per image ``(key, observed depth, {method: (rendered depth, object pixels) or None})``, all
    cropped to the pixels of the true and estimated objects (m; None: the method has no estimate)."""
    renderer = _DepthRenderer(ds)
    panels = []
    for key in keys:
        rec = evaluate_poses.load_image_with_frame(ds, key)
        table = renderer.table(rec)
        truth = [{"obj_id": g.obj_id, "T_cam_obj": _transform(g.R_m2c, g.t_m2c_m)} for g in rec.gt]
        true_mask = objects_mask(renderer.render(rec, truth), table) if truth else np.zeros(table.shape, bool)
        rendered = {}
        for m in methods:
            est = _estimate_poses(out, m, key)
            if est is None:
                rendered[m] = None
                continue
            d = renderer.render(rec, est)
            rendered[m] = (d, true_mask | objects_mask(d, table))
        crop = crop_window(np.logical_or.reduce([true_mask] + [r[1] for r in rendered.values() if r is not None]))
        panels.append(
            (key, rec.depth_m[crop], {m: None if r is None else (r[0][crop], r[1][crop]) for m, r in rendered.items()})
        )
    renderer.close()
    return panels


@dataclass(frozen=True)
class _DepthLayout:
    """The depth figure's fixed sizes in inches, so that titles and colour bars fit however many
    images and methods: ``n_images`` pairs of rows, ``ncol`` columns (observed, then the methods)."""

    n_images: int
    ncol: int
    pw: float = 2.3  # a panel's width ...
    ph: float = 2.3 * 3 / 4  # ... and height
    title_h: float = 0.42  # above each panel, for its title
    gap_w: float = 0.08  # between columns
    bars_w: float = 1.45  # the right margin, for the colour bars
    top_h: float = 0.5  # above the first row

    @property
    def fig_w(self) -> float:
        return self.ncol * self.pw + (self.ncol - 1) * self.gap_w + 0.2 + self.bars_w

    @property
    def fig_h(self) -> float:
        return 2 * self.n_images * (self.ph + self.title_h) + self.top_h


def _draw_observed(top, bottom, key: ImageKey, obs: np.ndarray, depth_range: tuple, cmap, label: str | None):
    """The first column of an image's rows: its observed depth titled with its name (and label),
    and below it the caption of the residual row; returns the depth image (for the colour bar)."""
    lo, hi = depth_range
    depth_im = top.imshow(np.where(obs > 0, obs, np.nan), vmin=lo, vmax=hi, cmap=cmap)
    top.set_title(f"observed {key.name}" + (f"\n{label}" if label else ""), fontsize=9, fontweight="bold")
    bottom.text(
        0.5,
        0.5,
        "residual:\nrendered − observed\n(under each estimate)",
        ha="center",
        va="center",
        fontsize=9,
        transform=bottom.transAxes,
    )
    bottom.axis("off")
    return depth_im


def _draw_estimate(top, bottom, method: str, obs: np.ndarray, rendered, depth_range: tuple, cmaps: tuple):
    """A method's column of an image's rows: its rendered estimate, and below it the residual
    titled with its mean absolute value on the objects; returns the residual image (for the
    colour bar), None when the method has no estimate (``rendered`` None)."""
    if rendered is None:
        top.set_title(f"{method}: no estimate", fontsize=9)
        top.axis("off"), bottom.axis("off")
        return None
    (lo, hi), (depth_cmap, res_cmap) = depth_range, cmaps
    d, on_objects = rendered
    top.imshow(np.where(d > 0, d, np.nan), vmin=lo, vmax=hi, cmap=depth_cmap)
    top.set_title(f"{method} estimate", fontsize=9)
    both = (d > 0) & (obs > 0)
    res = np.where(both, (d.astype(np.float64) - obs) * 100, np.nan)
    res_im = bottom.imshow(res, vmin=-RESIDUAL_CLIP_CM, vmax=RESIDUAL_CLIP_CM, cmap=res_cmap)
    sel = both & on_objects
    mad = f"{np.mean(np.abs(res[sel])):.1f} cm" if sel.any() else "-"
    bottom.set_title(f"{method}: mean |Δ| on objects {mad}", fontsize=8)
    return res_im


def _finish_depth_figure(fig, layout: _DepthLayout, depth_im, res_im) -> None:
    """Place the panels at the layout's fixed sizes and the two colour bars (depth above, residual
    below) in the right margin."""
    fig_w, fig_h = layout.fig_w, layout.fig_h
    right = (fig_w - layout.bars_w) / fig_w
    fig.subplots_adjust(
        left=0.1 / fig_w,
        right=right,
        top=1 - layout.top_h / fig_h,
        bottom=0.1 / fig_h,
        wspace=layout.gap_w / layout.pw,
        hspace=layout.title_h / layout.ph,
    )
    bottom, top = 0.1 / fig_h, 1 - layout.top_h / fig_h
    middle, gap = (bottom + top) / 2, 0.25 / fig_h
    x, bar_w = right + 0.25 / fig_w, 0.16 / fig_w
    if depth_im is not None:
        cb = fig.colorbar(depth_im, cax=fig.add_axes((x, middle + gap, bar_w, top - middle - gap)))
        cb.set_label("depth (m)", fontsize=10)
    if res_im is not None:
        cb = fig.colorbar(res_im, cax=fig.add_axes((x, bottom, bar_w, middle - gap - bottom)), extend="both")
        cb.set_label(f"rendered − observed (cm)\nclipped to ±{RESIDUAL_CLIP_CM:g}", fontsize=10)


def _transform(R: np.ndarray, t_m: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t_m
    return T


def depth_keys(ds: Dataset, dataset_info: dict, limit: int) -> tuple[list[ImageKey], dict]:
    """The first image of each category, in the paper's order (the first images without
    ``dataset_info``), at most ``limit``; and each one's category as its label."""
    keys = ds.image_keys()
    first: dict[str, ImageKey] = {}
    for key in keys:
        cat = dataset_info.get("scenes", {}).get(str(key.scene_id), {}).get("category")
        if cat is not None and cat not in first:
            first[cat] = key
    if not first:
        return keys[:limit], {}
    chosen = [first[c] for c in ordered_categories(first)][:limit]
    return chosen, {first[c]: c for c in first}


def build_report(dataset_dir: str, out_dir: str, methods: list[str] | None = None, depth_images: int = 5) -> Path:
    """Evaluate every method found under ``OUT/<method>/`` and write ``OUT/report/``: the plots,
    ``index.md`` and ``summary.json``; returns the path of ``index.md``.

    Raises FileNotFoundError when no method has a BOP CSV there."""
    ds = Dataset(dataset_dir)
    out = Path(out_dir)
    found = methods_found(ds, out, methods)
    reports = {m: evaluate_poses.evaluate(dataset_dir, str(out / m), m) for m in found}
    rdir = out / "report"
    rdir.mkdir(parents=True, exist_ok=True)
    plot_errors(reports, rdir / "errors_by_category.png")
    curves = {m: convergence_curves(ds, out, m) for m in found}
    plot_convergence(curves, rdir / "convergence.png")
    info_path = ds.root / "dataset_info.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    keys, labels = depth_keys(ds, info, depth_images)
    plot_depths(ds, out, found, keys, rdir / "depth_comparison.png", labels)
    atomic.write_text(rdir / "index.md", report_markdown(ds, reports, info, curves))
    atomic.write_json(
        rdir / "summary.json",
        {m: {k: v for k, v in r.items() if k not in ("instances", "images")} for m, r in reports.items()}
        | {"convergence": curves},
    )
    return rdir / "index.md"


def methods_found(ds: Dataset, out: Path, methods: list[str] | None) -> list[str]:
    """The methods of ``methods`` (default: every known one) with a BOP CSV in ``OUT/<method>/``,
    in :data:`METHOD_ORDER`; FileNotFoundError naming an expected file when there is none."""
    found = [m for m in (methods or list(METHODS)) if results_io.bop_csv_path(out / m, m, ds.name, "test").exists()]
    if not found:
        example = results_io.bop_csv_path(out / "<method>", "<method>", ds.name, "test")
        raise FileNotFoundError(f"{out}: no method outputs (expected e.g. {example})")
    return ordered_methods(found)


PLAUSIBILITY_LEGEND = (
    "Plausibility: largest penetration between objects or with the table, largest displacement after 1 s of "
    "simulation from the estimate, objects more than 5 mm above anything that could hold them up (floating). "
    "An image is implausible "
    "with penetration > 5 mm, displacement > 10 mm or a floating object. "
    "Confidence: the mean over objects of 1 / (1 + exp(-margin)), the margin being the log-likelihood the "
    "estimate is ahead of the best scored scene that puts that object more than 2 cm or 15 deg elsewhere "
    "(0.5: a tie); ambiguous: objects below 0.9. Depth explained: the share of the observed points on the "
    "table within 1 cm of an estimated object, the mean over images and the lowest image's (unlisted "
    "objects on the table lower it too)."
)
ERRORS_PLOT_LEGEND = (
    "Errors per category (log scale): diamonds are the median over the category's objects, error bars the "
    "interquartile range, dots single objects (Table I gives the means); dashed: the goal; black: the paper's "
    "PI-PF position error (grey band: its range)."
)
DEPTH_PLOT_LEGEND = (
    "Depth: the first image of each category, cropped to its objects; top row the observed depth and each "
    "method's estimate rendered on the table (one colour scale, m), bottom row the residual rendered - "
    f"observed (cm, clipped to ±{RESIDUAL_CLIP_CM:g} cm; red: the estimate is farther than the observation, "
    "blue: nearer; grey: no depth in one of the two)."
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


def report_markdown(ds: Dataset, reports: dict[str, dict], info: dict, curves: dict[str, dict]) -> str:
    """``index.md``: Table I, the summary over all images, and the plots with their captions."""
    md = [
        f"# Pose estimation report: {ds.name}",
        "",
        f"Methods: {', '.join(reports)}. Dataset: `{ds.root}` ({len(ds.image_keys())} images). "
        "Errors are against the ground-truth rotation closest to the estimate among each box's symmetries; "
        "roll/pitch/yaw are the angles of the world-frame rotation from the truth to the estimate.",
        "",
        "## Table I",
        "",
        table_one(reports, info),
        "",
        TABLE_ONE_LEGEND,
        "",
        "## All images",
        "",
        summary_table(reports),
        "",
        PLAUSIBILITY_LEGEND,
        "",
        "## Plots",
        "",
        ERRORS_PLOT_LEGEND,
        "",
        "![errors](errors_by_category.png)",
        "",
        convergence_legend(curves),
        "",
        "![convergence](convergence.png)",
        "",
        DEPTH_PLOT_LEGEND,
        "",
        "![depth](depth_comparison.png)",
        "",
    ]
    return "\n".join(md)


def build_parser(prog: str = "plausible report") -> argparse.ArgumentParser:
    """The report's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__, show_defaults=False)
    ap.add_argument("--dataset", required=True, help="BOP-format dataset directory (FORMATS.md)")
    ap.add_argument("--out", required=True, help="folder holding one estimation output per method: OUT/<method>/")
    ap.add_argument("--methods", default=None, help="comma-separated (default: every method found)")
    return ap


def run_from_args(args: argparse.Namespace, progress: bool) -> int:
    """Build the report and say where it is."""
    path = build_report(args.dataset, args.out, args.methods.split(",") if args.methods else None)
    print(f"wrote {path}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible report") -> int:
    """Command line (:mod:`plausible.jobs.common.cli`): exit 0, or 2 when the dataset is bad or
    OUT holds no method's output."""
    return cli.run_main(build_parser(prog), argv, run_from_args, errors=(FileNotFoundError,))


if __name__ == "__main__":
    sys.exit(main())
