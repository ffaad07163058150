"""Lifting 2D strokes onto an organised point cloud: depth-edge-aware snapping, smoothing, resampling.

A person aims at the object: a stroke traced near a silhouette often lands, across a depth
edge, on the table or on the background. Each stroke point is therefore moved to the nearest
pixel (within ``snap_radius_px``) that is off the support plane, on the near side of any depth
edge in its neighbourhood, and not itself on an edge (flying pixels). A running median of depth
along the stroke then catches points that snapped onto something else (another object), which
are moved to the pixel nearest in the image among those near that median depth, or dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from plausible.pipeline.catalogue.config import StrokeConfig


@dataclass
class LiftedStroke:
    """One stroke in 2D and 3D.

    Attributes
    ----------
    kind : str
        ``"geometric"`` or ``"symmetry"``.
    uv : (k, 2) float64, px
        The stroke's points inside the image, in drawing order.
    snapped_uv : (k, 2) int64, px
        The pixel each point was moved to (meaningless where ``valid`` is False).
    valid : (k,) bool
        Points that found depth on the object.
    pieces : list of (n, 3) float64, m
        Smoothed, resampled 3D polylines (camera frame); a stroke splits where it jumps in 3D.
    """

    kind: str
    uv: np.ndarray
    snapped_uv: np.ndarray
    valid: np.ndarray
    pieces: list = field(default_factory=list)

    @property
    def points(self) -> np.ndarray:
        """(n, 3) float64, m: all resampled 3D points of the stroke."""
        if not self.pieces:
            return np.zeros((0, 3))
        return np.concatenate(self.pieces, axis=0)


def support_heights(cloud_cam: np.ndarray, normal_cam: np.ndarray, d_cam: float) -> np.ndarray:
    """Signed height of every cloud point above the support plane.

    Parameters
    ----------
    cloud_cam : (..., 3) float64, m
        Points (NaN where there is no reading).
    normal_cam, d_cam : (3,) float64, float (m)
        Support plane ``n . x + d = 0`` with ``n`` pointing away from the table, toward the objects.

    Returns
    -------
    (...,) float64, m
        NaN where the point is NaN.
    """
    return np.asarray(cloud_cam, np.float64) @ np.asarray(normal_cam, np.float64) + float(d_cam)


def inside_image(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """(k,) bool: points ``(u, v)`` whose nearest pixel lies in a ``width`` x ``height`` image."""
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    u, v = np.round(uv[:, 0]), np.round(uv[:, 1])
    return np.isfinite(uv).all(axis=1) & (u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)


def stable_depth(depth_m: np.ndarray, step_m: float) -> np.ndarray:
    """(h, w) bool: pixels with a reading that agrees, within ``step_m``, with the median of its
    3x3 neighbourhood (missing readings count as far away).

    Flying pixels between two surfaces at a depth edge disagree with both and are not stable;
    pixels of a steep but smooth surface (seen at a grazing angle) are.
    """
    z = np.asarray(depth_m, np.float64)
    ok = np.isfinite(z) & (z > 0)
    med = ndimage.median_filter(np.where(ok, z, 1e3), size=3, mode="nearest")
    return ok & (np.abs(np.where(ok, z, 0.0) - med) < step_m)


def _disc_offsets(radius: int) -> np.ndarray:
    r = int(radius)
    dv, du = np.mgrid[-r : r + 1, -r : r + 1]
    keep = du**2 + dv**2 <= r * r
    return np.stack([du[keep], dv[keep]], axis=1)  # (m, 2) as (du, dv)


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    k = len(values)
    half = max(int(window) // 2, 0)
    out = np.empty(k)
    for i in range(k):
        out[i] = np.median(values[max(0, i - half) : i + half + 1])
    return out


def snap_stroke(
    uv: np.ndarray,
    cloud_cam: np.ndarray,
    height_m: np.ndarray,
    cfg: StrokeConfig,
    stable: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move each stroke point onto the object it aims at.

    Parameters
    ----------
    uv : (k, 2) float64, px
        Stroke points, all inside the image.
    cloud_cam : (h, w, 3) float64, m
        Organised cloud, NaN where there is no reading.
    height_m : (h, w) float64, m
        Height above the support plane (:func:`support_heights`).
    cfg : StrokeConfig
    stable : (h, w) bool, optional
        :func:`stable_depth` of the cloud's depth; computed when not given.

    Returns
    -------
    snapped_uv : (k, 2) int64, px
    points_cam : (k, 3) float64, m (NaN where not valid)
    valid : (k,) bool
    """
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    h, w = cloud_cam.shape[:2]
    k = len(uv)
    z_img = cloud_cam[..., 2]
    if stable is None:
        stable = stable_depth(z_img, cfg.depth_edge_m / 3.0)
    offs = _disc_offsets(cfg.snap_radius_px)
    base = np.round(uv).astype(np.int64)
    cu = base[:, None, 0] + offs[None, :, 0]  # (k, m)
    cv = base[:, None, 1] + offs[None, :, 1]
    inb = (cu >= 0) & (cu < w) & (cv >= 0) & (cv < h)
    cu_c, cv_c = np.clip(cu, 0, w - 1), np.clip(cv, 0, h - 1)
    z = z_img[cv_c, cu_c]
    hgt = height_m[cv_c, cu_c]
    with np.errstate(invalid="ignore"):
        valid = inb & np.isfinite(z) & np.isfinite(hgt) & (hgt > cfg.table_clearance_m)
    stab = valid & stable[cv_c, cu_c]
    # Prefer stable pixels; points with none fall back to any valid pixel.
    use = np.where(stab.any(axis=1, keepdims=True), stab, valid)
    zmin = np.min(np.where(use, z, np.inf), axis=1, keepdims=True)
    fg = use & (z < zmin + cfg.depth_edge_m)
    d2 = (cu - uv[:, None, 0]) ** 2 + (cv - uv[:, None, 1]) ** 2

    def choose(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cost = np.where(mask, d2, np.inf)
        j = np.argmin(cost, axis=1)
        ok = np.isfinite(cost[np.arange(k), j])
        return j, ok

    j, ok = choose(fg)
    if ok.any():
        zc = z[np.arange(k), j]
        med = np.full(k, np.nan)
        med[ok] = _running_median(zc[ok], cfg.median_window)
        bad = ok & (np.abs(zc - med) > cfg.depth_outlier_m)
        if bad.any():
            near = use & (np.abs(z - med[:, None]) <= cfg.depth_outlier_m)
            j2, ok2 = choose(near)
            j = np.where(bad, j2, j)
            ok = np.where(bad, ok2, ok)
    rows = np.arange(k)
    su, sv = cu_c[rows, j], cv_c[rows, j]
    snapped = np.stack([su, sv], axis=1).astype(np.int64)
    pts = cloud_cam[sv, su].astype(np.float64)
    pts[~ok] = np.nan
    return snapped, pts, ok


def split_at_gaps(points: np.ndarray, max_gap_m: float) -> list[np.ndarray]:
    """Split a polyline where consecutive points are farther apart than ``max_gap_m``.

    Parameters
    ----------
    points : (k, 3) float64, m

    Returns
    -------
    list of (n_i, 3) float64
    """
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return []
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1) > max_gap_m
    cuts = np.flatnonzero(gaps) + 1
    return [p for p in np.split(points, cuts) if len(p)]


def arc_length(points: np.ndarray) -> np.ndarray:
    """(k,) float64: cumulative length along a polyline (k, d), starting at 0."""
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def smooth_polyline(points: np.ndarray, sigma_m: float, median_window: int = 5) -> np.ndarray:
    """Median, then Gaussian smoothing of a polyline along its arc length.

    The median (over ``median_window`` consecutive points, per coordinate) removes isolated
    spikes (e.g. a depth reading off by centimetres); the Gaussian (``sigma_m`` of arc length)
    removes jitter. Endpoints use the same, one-sided, weights.

    Parameters
    ----------
    points : (k, 3) float64, m
    sigma_m : float, m

    Returns
    -------
    (k, 3) float64
    """
    p = np.asarray(points, np.float64)
    k = len(p)
    if k < 3:
        return p.copy()
    if median_window > 1 and k >= median_window:
        p = ndimage.median_filter(p, size=(median_window, 1), mode="nearest")
    if sigma_m <= 0:
        return p
    s = arc_length(p)
    # Banded: points beyond 3 sigma of arc length carry no weight.
    out = np.empty_like(p)
    lo = np.searchsorted(s, s - 3 * sigma_m, side="left")
    hi = np.searchsorted(s, s + 3 * sigma_m, side="right")
    for i in range(k):
        ss = s[lo[i] : hi[i]]
        wts = np.exp(-0.5 * ((ss - s[i]) / sigma_m) ** 2)
        out[i] = wts @ p[lo[i] : hi[i]] / wts.sum()
    return out


def resample_polyline(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points at equal arc-length steps along a polyline, both endpoints kept.

    Parameters
    ----------
    points : (k, d) float64
    spacing_m : float
        Step (same unit as the points).

    Returns
    -------
    (n, d) float64 with ``n = max(2, ceil(length / spacing) + 1)`` (or ``k`` when ``k < 2``).
    """
    p = np.asarray(points, np.float64)
    if len(p) < 2:
        return p.copy()
    s = arc_length(p)
    length = s[-1]
    if length <= 0:
        return p[:1].copy()
    n = max(2, int(np.ceil(length / spacing_m)) + 1)
    t = np.linspace(0.0, length, n)
    # Drop zero-length steps so that interpolation is well defined.
    keep = np.concatenate([[True], np.diff(s) > 0])
    return np.stack([np.interp(t, s[keep], p[keep, i]) for i in range(p.shape[1])], axis=1)


def lift_stroke(
    kind: str,
    uv: np.ndarray,
    cloud_cam: np.ndarray,
    height_m: np.ndarray,
    cfg: StrokeConfig,
    stable: np.ndarray | None = None,
) -> LiftedStroke:
    """Snap, split, smooth and resample one stroke (see the module docstring).

    Parameters
    ----------
    kind : str
    uv : (k, 2) float64, px
        Stroke points inside the image.
    cloud_cam : (h, w, 3) float64, m
    height_m : (h, w) float64, m
    cfg : StrokeConfig

    Returns
    -------
    LiftedStroke
    """
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    snapped, pts, valid = snap_stroke(uv, cloud_cam, height_m, cfg, stable)
    chain = pts[valid]
    if len(chain) >= 5:  # isolated depth spikes go before gaps are looked for
        chain = ndimage.median_filter(chain, size=(5, 1), mode="nearest")
    pieces = []
    for piece in split_at_gaps(chain, cfg.max_gap_m):
        piece = smooth_polyline(piece, cfg.smooth_sigma_m, median_window=1)
        pieces.append(resample_polyline(piece, cfg.spacing_m))
    return LiftedStroke(kind, uv, snapped, valid, pieces)
