"""Smooth surface segments of the observed depth above the table: what one object may end at.

The compared window's pixels above the support plane are cut into segments: four-connected
regions of pixels whose neighbours are neither across a depth discontinuity, nor across a
crease (their surface normals turn sharply), nor across a colour edge of the RGB image (where the
frame has one). An object does not end in the middle of a smooth surface, so a listed model
is worth placing only where its visible surface covers whole segments (or a union of
neighbouring ones): the segment accounting of :mod:`plausible.pipeline.pose.likelihood`
charges the part of a segment a model covers only in part, and leaves a segment no model
covers (an unlisted object) at the outlier rate.

Over-segmentation is safe (a right placement still covers whole segments), under-segmentation
is not (a listed object merged with an unlisted one it touches, without a depth or colour edge
between them, is charged for the unlisted part): the edges err on the side of cutting.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry import camera
from plausible.pipeline.pose import segments
from plausible.pipeline.pose.config import SegmentationConfig


def neighbour_edges(values: np.ndarray, threshold: np.ndarray | float) -> np.ndarray:
    """(h, w) bool: pixels that differ from their right or lower neighbour by more than ``threshold``.

    Both pixels of such a pair are marked.

    Parameters
    ----------
    values : (h, w) or (h, w, c) float
        Per-pixel values (a difference is the Euclidean norm over the last axis when 3-D);
        NaN never makes an edge.
    threshold : float or (h, w) float
        Per-pixel bound (the pair's is the first pixel's).
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[..., None] if v.ndim == 2 else v
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), v.shape[:2])
    edge = np.zeros(v.shape[:2], bool)
    with np.errstate(invalid="ignore"):
        right = np.linalg.norm(v[:, 1:] - v[:, :-1], axis=-1) > thr[:, :-1]
        down = np.linalg.norm(v[1:] - v[:-1], axis=-1) > thr[:-1]
    edge[:, 1:] |= right
    edge[:, :-1] |= right
    edge[1:] |= down
    edge[:-1] |= down
    return edge


def colour_edges(rgb: np.ndarray, sigma_px: float, threshold: float) -> np.ndarray:
    """(h, w) bool: pixels where the smoothed colour changes by more than ``threshold`` across two pixels.

    The RGB is smoothed by a Gaussian of ``sigma_px`` (print and sensor noise inside an object should
    not cut it), then differentiated over the two neighbours on each side (a step smoothed over a few
    pixels still counts in full, where the difference of adjacent pixels would be a fraction of it).

    Parameters
    ----------
    rgb : (h, w, 3) float in 0-1
    """
    smooth = ndimage.gaussian_filter(np.asarray(rgb, dtype=np.float64), (sigma_px, sigma_px, 0))
    gy, gx = np.gradient(smooth, axis=(0, 1))  # central differences: half the change across two pixels
    return 2.0 * np.sqrt(np.sum(gx * gx + gy * gy, axis=-1)) > threshold


def window_rgb(rgb: np.ndarray | None, u0: int, v0: int, w: int, h: int, factor: int) -> np.ndarray | None:
    """The compared window's colours (h // factor, w // factor, 3) float64 in 0-1: the crop
    ``[v0:v0+h, u0:u0+w]`` of ``rgb`` (H, W, 3) uint8, block-averaged; None without an image."""
    if rgb is None:
        return None
    crop = np.asarray(rgb, dtype=np.float64)[v0 : v0 + h, u0 : u0 + w, :3] / 255.0
    hh, ww = crop.shape[0] // factor, crop.shape[1] // factor
    crop = crop[: hh * factor, : ww * factor]
    return crop.reshape(hh, factor, ww, factor, 3).mean(axis=(1, 3))


def segment_labels(
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    T_world_cam: np.ndarray,
    config: SegmentationConfig,
    above_m: float,
    rgb: np.ndarray | None = None,
) -> np.ndarray:
    """Segments of the window's pixels above the support plane.

    Parameters
    ----------
    depth_m : (h, w) float
        The compared window's depth (m), 0 = no reading.
    intr : camera.Intrinsics
        Of that window.
    T_world_cam : (4, 4) float
        Camera pose in the world frame (z = 0 on the support plane).
    config : SegmentationConfig
        The edges' thresholds and the smallest segment.
    above_m : float
        Pixels whose point lies less than this above the plane belong to no segment.
    rgb : (h, w, 3) float in 0-1, optional
        The window's colours (:func:`window_rgb`); None: depth and normal edges only.

    Returns
    -------
    (h, w) int32
        Segment index per pixel, 0..s-1, numbered in raster order of their first pixel; -1 for
        pixels on or below the plane, without a reading, on an edge, or in a segment smaller
        than ``config.min_pixels``.
    """
    cloud = camera.organized_cloud(depth_m, intr)
    z_cam = cloud[..., 2]
    R, t = np.asarray(T_world_cam)[:3, :3], np.asarray(T_world_cam)[:3, 3]
    z_world = cloud @ R[2] + t[2]
    inside = np.isfinite(z_cam) & (z_world > above_m)
    jump = config.depth_jump_m + config.depth_jump_per_m * np.nan_to_num(z_cam)
    edge = neighbour_edges(z_cam, jump)
    normals = segments.surface_normals(cloud, np.isfinite(z_cam), config.normal_step_px)
    chord = 2.0 * np.sin(0.5 * np.deg2rad(config.crease_deg))  # |n1 - n2| of two unit normals at that angle
    cut = edge | neighbour_edges(normals, chord)
    if rgb is not None and config.colour_edge > 0:
        cut |= colour_edges(rgb, config.colour_sigma_px, config.colour_edge)
    labels, n = ndimage.label(inside & ~cut)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = sizes >= config.min_pixels
    keep[0] = False
    new = np.full(n + 1, -1, np.int64)
    new[keep] = np.arange(np.count_nonzero(keep))
    return _fill_edges(new[labels], inside & ~edge, config.fill_px).astype(np.int32)


def _fill_edges(labels: np.ndarray, fillable: np.ndarray, max_px: float) -> np.ndarray:
    """``labels`` (h, w) with the unlabelled ``fillable`` pixels (crease and colour-edge pixels and
    slivers, not depth edges) given the label of the nearest labelled pixel within ``max_px``: a
    crease's pixels are shared out between the segments on its two sides, never joining them."""
    unlabelled = labels < 0
    if max_px <= 0 or not unlabelled.any() or unlabelled.all():
        return labels
    dist, (iy, ix) = ndimage.distance_transform_edt(unlabelled, return_indices=True)
    fill = fillable & unlabelled & (dist <= max_px)
    out = labels.copy()
    out[fill] = labels[iy[fill], ix[fill]]
    return out
