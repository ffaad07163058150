"""Priors on an object's hidden back from its silhouette: reflection through the rim, and inflation.

Rim reflection. The camera sees an object up to its silhouette; the 3D points along the
silhouette (the rim) lie, for a round or boxy object, near the section that separates the
visible front from the hidden back. Mirroring the object's points through the plane fitted to
its rim gives a guess of the back that is exact for a ball and close for most compact objects.

Inflation. Pixel by pixel over the silhouette, the object is as thick along the viewing ray as
a round section of the silhouette's local width would be (:func:`inflation_maps`), as
sketch-based modelling inflates a drawn outline. It keeps apart what the silhouette keeps apart.
Where the camera looks into a cavity (a cup's inside: a pit in the observed depth, enclosed by
nearer surface all round), the ray enters the object at the cavity's opening, not at its floor,
so there the thickness is counted from the opening (:func:`depth_pits`, :func:`hull_entry_depth`).

Both are only guesses: they never enter the cloud directly; they shape the closed mesh where
the cloud has holes (farther than ``gap`` from every point), and the mesh in turn closes the
cloud (``closure``). Mirrored points in observed free space or below the support plane are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from plausible.pipeline.catalogue.free_space import in_free_space
from plausible.pipeline.catalogue.reflection import reflect
from plausible.pipeline.geometry import camera, checks
from plausible.pipeline.geometry.voxel_grid import voxel_downsample


def rim_points(points_cam: np.ndarray, intr: camera.Intrinsics) -> np.ndarray:
    """The points of an object's segment that lie on the boundary of its image region.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
        The observed segment (camera frame).
    intr : Intrinsics

    Returns
    -------
    (r, 3) float64, m
    """
    p = checks.points("points_cam", points_cam)
    uv = np.round(camera.project(p, intr)).astype(np.int64)
    lo = uv.min(axis=0) - 2
    idx = uv - lo
    shape = tuple(idx.max(axis=0)[::-1] + 3)
    mask = np.zeros(shape, bool)
    mask[idx[:, 1], idx[:, 0]] = True
    mask = ndimage.binary_closing(mask, iterations=2)
    mask = ndimage.binary_fill_holes(mask)
    edge = mask & ~ndimage.binary_erosion(mask, iterations=2)
    return p[edge[idx[:, 1], idx[:, 0]]]


def rim_plane(rim: np.ndarray, depth_quantile: float = 0.85) -> tuple[np.ndarray, float] | None:
    """Plane ``n . x + d = 0`` of the rim, ``n`` toward the camera; None if too few points.

    The orientation is the rim's least-squares plane. Its offset is not the rim's mean: the
    points seen within a pixel or two of a silhouette lie on a surface turning away from the
    camera, well in front of the true contour (by ``sqrt(2 r delta)``: 12 mm for a 4 cm ball
    and a 2 mm band), so the plane goes through the deeper rim points (``depth_quantile`` of their depth along it).
    """
    rim = checks.points("rim", rim)
    if len(rim) < 10:
        return None
    c = rim.mean(axis=0)
    _, _, vt = np.linalg.svd(rim - c, full_matrices=False)
    n = vt[2] if vt[2] @ c < 0 else -vt[2]  # the camera (origin) on the positive side
    return n, float(np.quantile(-(rim @ n), depth_quantile))


def back_guess(
    cloud_cam: np.ndarray,
    segment_cam: np.ndarray,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    support: tuple[np.ndarray, float],
    gap_m: float,
    margin_m: float,
) -> np.ndarray:
    """Points of the cloud mirrored through the rim plane that fill its holes.

    Parameters
    ----------
    cloud_cam : (k, 3) float64, m
        The completed cloud so far.
    segment_cam : (s, 3) float64, m
        The observed segment (for the rim).
    depth_m : (h, w) float, m
    intr : Intrinsics
    support : ((3,) float64, float)
        Support plane, normal toward the object.
    gap_m : float
        Only mirrored points farther than this from the cloud are kept.
    margin_m : float
        Free-space margin.

    Returns
    -------
    (q, 3) float64, m
    """
    plane = rim_plane(rim_points(segment_cam, intr))
    if plane is None:
        return np.zeros((0, 3))
    n, d = plane
    pts = np.asarray(cloud_cam, np.float64)
    front = pts[pts @ n + d > 0]  # the side facing the camera is mirrored to the back
    mirrored = reflect(front, n, d)
    sn, sd = support
    keep = (mirrored @ sn + sd > -0.002) & ~in_free_space(mirrored, depth_m, intr, margin_m)
    mirrored = mirrored[keep]
    if len(mirrored) == 0:
        return mirrored
    far = cKDTree(pts).query(mirrored)[0] > gap_m
    return mirrored[far]


@dataclass(frozen=True)
class InflationMaps:
    """Per-pixel front depth and inflated thickness over an object's image region.

    Pixel ``(row, col)`` of the maps is image pixel ``(u, v) = (col + u0, row + v0)``.

    Attributes
    ----------
    u0, v0 : int
    region : (h, w) bool
        The object's image region (its projected segment, closed and filled).
    front_m : (h, w) float64
        Depth of the observed surface (nearest point's, filled inside the region).
    thickness_m : (h, w) float64
        How far behind the front the inflated back lies (see :func:`inflation_maps`).
    cavity : (h, w) bool
        Pixels that look into a cavity; their thickness is counted from its opening.
    """

    u0: int
    v0: int
    region: np.ndarray
    front_m: np.ndarray
    thickness_m: np.ndarray
    cavity: np.ndarray


def depth_pits(depth_m: np.ndarray, region: np.ndarray, min_depth_m: float) -> np.ndarray:
    """Pixels of a depth map that lie in a pit: deeper than every path out of the region passes.

    A pit (a basin of the depth seen as a landscape, nearer being higher) is filled up to its
    spill level, the nearest depth at which it could drain out of ``region`` (grey-level
    reconstruction by erosion); the pixels it fills deeper than ``min_depth_m`` are returned.
    Looking into a cup, its inside is such a pit; a belly between two arms is not (it reaches
    the silhouette).

    Parameters
    ----------
    depth_m : (h, w) float64, m
    region : (h, w) bool
    min_depth_m : float

    Returns
    -------
    (h, w) bool
    """
    height = np.where(region, -np.asarray(depth_m, np.float64), -np.inf)
    if not region.any():
        return np.zeros(region.shape, bool)
    level = np.where(region, height[region].max(), -np.inf)
    for _ in range(4 * sum(region.shape)):
        nxt = np.maximum(height, ndimage.grey_erosion(level, size=(3, 3), mode="constant", cval=-np.inf))
        if np.array_equal(nxt, level):
            break
        level = nxt
    pit = np.zeros(region.shape, bool)
    pit[region] = level[region] - height[region] > min_depth_m
    return pit


def hull_entry_depth(points_cam: np.ndarray, uv: np.ndarray, intr: camera.Intrinsics) -> np.ndarray:
    """Depth at which each pixel's viewing ray enters the convex hull of the points.

    Parameters
    ----------
    points_cam : (k, 3) float64, m
    uv : (q, 2) float64, px
    intr : Intrinsics

    Returns
    -------
    (q,) float64, m; NaN where the ray misses the hull (or the points span no volume).
    """
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    try:
        # the hull of a 4 mm resampling: far fewer facets (the cost is pixels x facets), a few mm coarser
        coarse, _ = voxel_downsample(checks.points("points_cam", points_cam), 0.004)
        eq = ConvexHull(coarse).equations  # n . x + b <= 0 inside
    except (QhullError, ValueError):
        return np.full(len(uv), np.nan)
    ray = camera.backproject(uv, np.ones(len(uv)), intr)  # each pixel's ray, at unit depth
    nr = ray @ eq[:, :3].T  # x = z * ray meets facet i at z = -b_i / (n_i . ray)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = -eq[:, 3][None, :] / nr
    z_in = np.where(nr < 0, z, -np.inf).max(axis=1)
    z_out = np.where(nr > 0, z, np.inf).min(axis=1)
    return np.where((z_in <= z_out) & np.isfinite(z_in), z_in, np.nan)


def inflation_maps(
    segment_cam: np.ndarray,
    intr: camera.Intrinsics,
    spacing_m: float = 0.0,
    cavity_depth_m: float | None = None,
    support: tuple | None = None,
    vessel: tuple | None = None,
) -> InflationMaps | None:
    """Inflate an object's silhouette into a thickness along each viewing ray (as sketch-based modelling does).

    Pixel by pixel over the object's image region, the object is taken to be as thick along the
    viewing ray as a round section through that pixel would be: ``2 sqrt(t (2 R - t))`` with
    ``t`` the pixel's distance to the silhouette and ``R`` that of the nearest ridge pixel (a
    local maximum of the distance: the local half-width, so an arm is as thick as it is wide,
    not as the body it joins), both in metres at the section's depth. That is exact for a ball
    seen from anywhere and for a lying cylinder's round section, and it keeps apart what the
    silhouette keeps apart (a teddy's limbs, a mug's handle), unlike a convex hull.

    A pixel that looks into a cavity (:func:`depth_pits`) sees the cavity's floor or far wall,
    behind the opening its ray came through; there the thickness is counted from where the ray
    enters the segment's convex hull (the opening), so the back is not pushed a cavity's depth
    too far (``thickness = max(entry + 2 sqrt(t (2 R - t)) - front, 0)``). With the ``support`` plane, a cavity
    is a pit of the height above the table rather than of the depth (a bowl seen at a slant: its far inner wall
    is deeper than its rim, yet lower).

    A vessel (``vessel = (share, wall_m)``: the cavity covers at least ``share`` of the region) is thin-walled:
    every pixel's thickness is then at most ``wall_m``: a bowl's flared wall has air under it, a cup's
    front wall air behind it.

    Parameters
    ----------
    segment_cam : (s, 3) float64, m
        The observed segment (its front surface).
    intr : Intrinsics
    spacing_m : float
        Spacing of the segment's points (its voxel size when downsampled): the region is
        closed over gaps that wide in the image, wherever the object is.
    cavity_depth_m : float or None
        A pit in the observed depth deeper than this is a cavity; None: none is.
    support : ((3,) float64, float), optional
        The support plane ``n . x + d = 0`` (n up, m): pits are found in the height above it.
    vessel : (float, float), optional
        ``(share, wall_m)``, see above; None: no vessel.

    Returns
    -------
    InflationMaps, or None when the segment has fewer than 10 points
    """
    p = checks.points("segment_cam", segment_cam)
    p = p[p[:, 2] > 1e-6]
    if len(p) < 10:
        return None
    uv = np.round(camera.project(p, intr)).astype(np.int64)
    lo = uv.min(axis=0) - 3
    idx = uv - lo
    h, w = (idx.max(axis=0) + 4)[::-1]
    front = np.full((h, w), np.inf)
    np.minimum.at(front, (idx[:, 1], idx[:, 0]), p[:, 2])
    have = np.isfinite(front)
    gap_px = intr.fx * spacing_m / float(p[:, 2].min())  # the widest gap between neighbours, in pixels
    closing = max(2, int(np.ceil(gap_px)))
    region = ndimage.binary_fill_holes(ndimage.binary_closing(np.pad(have, closing), iterations=closing))
    region = region[closing:-closing, closing:-closing] | have
    _, (iy, ix) = ndimage.distance_transform_edt(~have, return_indices=True)
    front = front[iy, ix]
    t_px = ndimage.distance_transform_edt(region)
    ridge = region & (t_px >= ndimage.grey_dilation(t_px, size=(3, 3)))
    _, (ry, rx) = ndimage.distance_transform_edt(~ridge, return_indices=True)
    R_px = np.maximum(t_px[ry, rx], t_px)
    thick = _round_section_thickness(front, t_px, R_px, region, intr.fx)
    cavity = np.zeros_like(region)
    if cavity_depth_m is not None:
        cavity = depth_pits(_pit_landscape(front, lo, intr, support), region, cavity_depth_m)
        vv, uu = np.nonzero(cavity)
        entry = hull_entry_depth(p, np.c_[uu + lo[0], vv + lo[1]], intr)
        entry = np.where(np.isfinite(entry), np.minimum(entry, front[vv, uu]), front[vv, uu])
        thick[vv, uu] = np.maximum(entry + thick[vv, uu] - front[vv, uu], 0.0)
        if vessel is not None and cavity.sum() >= vessel[0] * region.sum():
            thick = np.minimum(thick, vessel[1])
    return InflationMaps(int(lo[0]), int(lo[1]), region, front, thick, cavity)


def _round_section_thickness(
    front_m: np.ndarray, t_px: np.ndarray, R_px: np.ndarray, region: np.ndarray, fx: float
) -> np.ndarray:
    """(h, w) m: ``2 sqrt(t (2 R - t))`` over ``region``, 0 elsewhere, with the distance to the silhouette ``t_px``
    and the local half-width ``R_px`` measured in metres at the section's depth, half the thickness behind the
    front ``front_m`` (a fixed point, reached in a few steps: a ball 10 cm wide at 0.5 m is 10 % wider there)."""
    thick = np.zeros_like(front_m)
    for _ in range(3):
        px_m = (front_m + 0.5 * thick) / fx
        t_m, R_m = t_px * px_m, R_px * px_m
        thick = np.where(region, 2.0 * np.sqrt(np.maximum(t_m * (2.0 * R_m - t_m), 0.0)), 0.0)
    return thick


def _pit_landscape(front_m: np.ndarray, lo: np.ndarray, intr: camera.Intrinsics, support: tuple | None) -> np.ndarray:
    """(h, w) m: what :func:`depth_pits` looks for pits in: the front depth, or with the ``support`` plane minus
    the height above it (a pit is lower than all round it). ``lo``: the maps' top-left pixel (u0, v0)."""
    if support is None:
        return front_m
    vv, uu = np.nonzero(np.isfinite(front_m))
    pts = camera.backproject(np.c_[uu + lo[0], vv + lo[1]], front_m[vv, uu], intr)
    landscape = np.full_like(front_m, np.inf)
    landscape[vv, uu] = -(pts @ np.asarray(support[0], np.float64) + float(support[1]))
    return landscape
