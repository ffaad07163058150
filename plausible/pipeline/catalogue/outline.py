"""Where the annotated view says an object is not: outside its silhouette, unhidden, or below the table.

A completion (mirror, revolution, box, rim, closed solid) guesses the side the camera did not see, but
the annotated view still bounds it: every part of the object projects inside the object's silhouette
in that image, unless something nearer hides it there, and nothing of it lies below the support plane.
The silhouette is the image of the selected points, closed and hole-filled, then grown over
depth-continuous pixels above the table, within a few pixels (an outline drawn inside the object
leaves its rim unselected) or anywhere inside the drawn outline (an outline drawn loosely outside the
object lifts onto the table, and the strokes' hull then catches only part of it), and dilated by a
margin. :func:`outside_view` is the test; the extraction trims or refuses a completion by it, and the
closed solid is carved by it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from plausible.pipeline.catalogue import strokes
from plausible.pipeline.geometry import camera, checks


@dataclass(frozen=True)
class Silhouette:
    """The object's image region in the annotated view.

    Attributes
    ----------
    mask : (h, w) bool
        The object's pixels, grown and dilated (see the module docstring).
    grown : (h, w) bool
        The pixels the growth added (before the dilation): readings of the object no point was selected on.
    """

    mask: np.ndarray
    grown: np.ndarray


def silhouette(
    segment_cam: np.ndarray,
    cloud_cam: np.ndarray,
    support: tuple[np.ndarray, float],
    intr: camera.Intrinsics,
    grow_px: int,
    step_m: float,
    clearance_m: float,
    margin_px: int,
    stable_step_m: float,
    drawn: np.ndarray | None = None,
) -> Silhouette:
    """The silhouette of the selected points in the annotated image.

    Parameters
    ----------
    segment_cam : (s, 3) float64, m, camera frame
        The object's selected points (this view's).
    cloud_cam : (h, w, 3) float64, m
        The image's organised cloud (NaN = no reading).
    support : ((3,) float64, float)
        Support plane ``n . x + d = 0``, ``n`` toward the objects, d in m.
    intr : Intrinsics
    grow_px : int
        The region grows over readings more than ``clearance_m`` above the table, connected to the selected
        points' pixels through neighbours whose depths differ by less than ``step_m``, within ``grow_px``
        of those pixels ...
    step_m, clearance_m : float, m
    margin_px : int
        Then dilated by this many pixels (depth noise at the rim, the mesh's voxels).
    stable_step_m : float, m
        Only readings within this of their 3x3 median are grown over
        (:func:`plausible.pipeline.catalogue.strokes.stable_depth`): a flying pixel would bridge a depth step to
        whatever lies behind.
    drawn : (h, w) bool, optional
        ... or anywhere inside the outline the person drew (a loose outline: the strokes' hull caught only
        part of the object).

    Returns
    -------
    Silhouette
    """
    seg = checks.points("segment_cam", segment_cam)
    h, w = cloud_cam.shape[:2]
    full = np.zeros((h, w), bool)
    uv = np.round(camera.project(seg[seg[:, 2] > 1e-6], intr)).astype(np.int64)
    uv = uv[(uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)]
    if not len(uv):
        return Silhouette(full, full.copy())
    lo_uv, hi_uv = uv.min(axis=0), uv.max(axis=0)
    if drawn is not None and drawn.any():
        dv, du = np.nonzero(drawn)
        lo_uv = np.minimum(lo_uv, [du.min(), dv.min()])
        hi_uv = np.maximum(hi_uv, [du.max(), dv.max()])
    pad = int(grow_px) + int(margin_px) + 3
    u0, v0 = np.maximum(lo_uv - pad, 0)
    u1, v1 = np.minimum(hi_uv + pad + 1, [w, h])
    win = (slice(v0, v1), slice(u0, u1))
    start = np.zeros((v1 - v0, u1 - u0), bool)
    start[uv[:, 1] - v0, uv[:, 0] - u0] = True
    start = ndimage.binary_fill_holes(ndimage.binary_closing(start, iterations=2) | start)
    allowed = ndimage.distance_transform_edt(~start) <= grow_px
    if drawn is not None:
        allowed |= drawn[win]
    # depth, heights and flying pixels over the window alone (its margin keeps every 3x3 median whole)
    cw = cloud_cam[win]
    dw = np.nan_to_num(cw[..., 2], nan=0.0)
    heights = strokes.support_heights(cw, np.asarray(support[0], np.float64), float(support[1]))
    with np.errstate(invalid="ignore"):
        cand = allowed & strokes.stable_depth(dw, stable_step_m) & (np.nan_to_num(heights, nan=-1.0) > clearance_m)
    mask = start | _connected(cand | start, np.where(dw > 0, dw, np.inf), step_m, start)
    grown = full.copy()
    grown[win] = mask & ~start & cand
    if margin_px > 0:
        mask = ndimage.binary_dilation(mask, iterations=int(margin_px))
    full[win] = mask
    return Silhouette(full, grown)


def _connected(cand: np.ndarray, z: np.ndarray, step_m: float, seed: np.ndarray) -> np.ndarray:
    """(h, w) bool: the pixels of ``cand`` connected to ``seed`` through 4-neighbours of ``cand`` whose depths
    ``z`` ((h, w) m) differ by less than ``step_m``."""
    h, w = cand.shape
    idx = np.arange(h * w).reshape(h, w)
    rows, cols = [], []
    for a, b, za, zb in (
        (idx[:, :-1], idx[:, 1:], z[:, :-1], z[:, 1:]),
        (idx[:-1, :], idx[1:, :], z[:-1, :], z[1:, :]),
    ):
        ca = cand.reshape(-1)[a] & cand.reshape(-1)[b]
        with np.errstate(invalid="ignore"):
            ok = ca & (np.abs(za - zb) < step_m)
        rows.append(a[ok])
        cols.append(b[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(h * w, h * w))
    _, labels = connected_components(graph, directed=False)
    hit = np.unique(labels[(seed & cand).reshape(-1)])
    return (np.isin(labels, hit) & cand.reshape(-1)).reshape(h, w)


def outside_view(
    points_cam: np.ndarray,
    sil: Silhouette,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    support: tuple[np.ndarray, float],
    hidden_margin_m: float,
    below_m: float,
) -> np.ndarray:
    """(k,) bool: points the annotated view says the object does not reach.

    A point is outside when it lies more than ``below_m`` below the support plane, projects off the
    image or behind the camera, or projects outside the silhouette where nothing hides it: the depth
    read there (none counts as nothing) is not more than ``hidden_margin_m`` in front of the point.

    Parameters
    ----------
    points_cam : (k, 3) float64, m, camera frame
    sil : Silhouette
    depth_m : (h, w) float64, m, 0 = no reading
    intr : Intrinsics
    support : ((3,) float64, float)
        Support plane ``n . x + d = 0``, ``n`` toward the objects, d in m.
    hidden_margin_m, below_m : float, m
    """
    p = checks.points("points_cam", points_cam)
    n, d = np.asarray(support[0], np.float64), float(support[1])
    out = p @ n + d < -below_m
    h, w = depth_m.shape
    front = p[:, 2] > 1e-6
    out |= ~front
    idx = np.flatnonzero(front)
    uv = np.round(camera.project(p[idx], intr)).astype(np.int64)
    inb = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    out[idx[~inb]] = True
    j, u, v = idx[inb], uv[inb, 0], uv[inb, 1]
    z_obs = depth_m[v, u]
    hidden = (z_obs > 0) & (z_obs < p[j, 2] - hidden_margin_m)
    out[j] |= ~sil.mask[v, u] & ~hidden
    return out
