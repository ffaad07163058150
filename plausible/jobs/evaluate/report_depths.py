"""The report's depth plot: for one image per category, the observed depth beside each method's
estimate rendered on the table, and the residual (rendered - observed).

Estimates are drawn with the particle evaluator's depth renderer
(:class:`plausible.workers.rendering.ObjectDepth`: boxes and cylinders ray cast exactly, other
models with open3d), so every shape is drawn as the estimator scored it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.evaluate.report_plots import pyplot
from plausible.jobs.evaluate.report_tables import ordered_categories, ordered_methods
from plausible.pipeline.types import ImageKey

RESIDUAL_CLIP_CM = 5.0  # the residual colour scale saturates here


def _estimate_poses(estimates: dict, key: ImageKey) -> list[dict] | None:
    """A method's ok rows of one image (``obj_id``, ``T_cam_obj`` (4, 4)) from its ``estimates``
    (:func:`plausible.datasets.results_io.estimates_by_image`), None without any."""
    rows = estimates.get((key.scene_id, key.im_id), [])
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
    """Depth of posed models on the table, drawn as the particle evaluator draws them
    (:class:`plausible.workers.rendering.ObjectDepth`: every shape ray cast)."""

    def __init__(self, ds: Dataset):
        from plausible.workers.rendering import ObjectDepth

        self.ds = ds
        self.depth = ObjectDepth()

    def table(self, rec) -> np.ndarray:
        """Depth (h, w) m of the table alone (0 where a ray misses it)."""
        from plausible.pipeline.geometry import raycast

        return raycast.table_depth(raycast.RayGrid.of(rec.intrinsics), rec.T_cam_world, raycast.TABLE_HALF_SIZE_M)

    def render(self, rec, objects: list[dict]) -> np.ndarray:
        """Depth (h, w) float32 m of ``objects`` (``obj_id``, ``T_cam_obj`` (4, 4)) on the table."""
        models = [self.ds.load_model(o["obj_id"]) for o in objects]
        T_world_obj = rec.T_world_cam @ np.array([o["T_cam_obj"] for o in objects])
        return self.depth.draw(self.depth.view(models, rec.intrinsics, rec.T_world_cam), T_world_obj)

    def close(self) -> None:
        self.depth.close()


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
    plt = pyplot()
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
    estimates = {m: results_io.estimates_by_image(out / m) for m in methods}
    panels = []
    for key in keys:
        rec = evaluate_poses.load_image_with_frame(ds, key)
        table = renderer.table(rec)
        truth = [{"obj_id": g.obj_id, "T_cam_obj": _transform(g.R_m2c, g.t_m2c_m)} for g in rec.gt]
        true_mask = objects_mask(renderer.render(rec, truth), table) if truth else np.zeros(table.shape, bool)
        rendered = {}
        for m in methods:
            est = _estimate_poses(estimates[m], key)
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


DEPTH_PLOT_LEGEND = (
    "Depth: the first image of each category, cropped to its objects; top row the observed depth and each "
    "method's estimate rendered on the table (one colour scale, m), bottom row the residual rendered - "
    f"observed (cm, clipped to ±{RESIDUAL_CLIP_CM:g} cm; red: the estimate is farther than the observation, "
    "blue: nearer; grey: no depth in one of the two)."
)
