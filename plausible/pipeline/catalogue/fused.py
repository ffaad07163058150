"""The annotated object on a fused surface: the selected segment grown over the surface that several
views' depth, integrated with their known poses, give (:mod:`plausible.workers.fusion`).

The strokes are drawn on one view, so the selection (strokes, hull, support plane) runs on that
view's depth; the fused surface then supplies the object's points, the sides that view missed
included: the connected pieces of the fused surface above the support plane that touch the
selected points. Observed points the fusion lacks are kept.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from plausible.pipeline.geometry.voxel_grid import voxel_downsample


def grow_segment(
    segment_cam: np.ndarray,
    fused_cam: np.ndarray,
    plane: tuple[np.ndarray, float],
    clearance_m: float,
    radius_m: float,
    reach_m: float,
    voxel_m: float,
) -> np.ndarray:
    """The object's points on the fused surface, plus the selected points it lacks.

    Parameters
    ----------
    segment_cam : (s, 3) float64, m
        The points selected on the annotated view (camera frame).
    fused_cam : (f, 3) float64, m
        The fused surface, same frame.
    plane : ((3,) float64, float)
        Support plane ``n . x + d = 0``, n up (m).
    clearance_m : float
        Fused points lower than this above the plane are the table.
    radius_m : float
        Points closer than this are connected; a fused piece belongs to the object when one of
        its points is this close to a selected point.
    reach_m : float
        Only fused points within the segment's bounding sphere grown by this are considered.
    voxel_m : float
        Downsampling of the result.

    Returns
    -------
    (k, 3) float64, m
    """
    seg = np.asarray(segment_cam, np.float64)
    fused = np.asarray(fused_cam, np.float64)
    n, d = plane
    if not len(fused) or not len(seg):
        return seg
    centre = 0.5 * (seg.min(axis=0) + seg.max(axis=0))
    r = 0.5 * float(np.linalg.norm(seg.max(axis=0) - seg.min(axis=0))) + reach_m
    fused = fused[(np.linalg.norm(fused - centre, axis=1) < r) & (fused @ n + d > clearance_m)]
    if not len(fused):
        return seg
    fused, _ = voxel_downsample(fused, voxel_m)
    pairs = cKDTree(fused).query_pairs(radius_m, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(fused), len(fused)))
    _, labels = connected_components(g, directed=False)
    touching = cKDTree(seg).query(fused)[0] < radius_m
    obj = fused[np.isin(labels, np.unique(labels[touching]))]
    if not len(obj):
        return seg
    missing = cKDTree(obj).query(seg)[0] > radius_m
    out, _ = voxel_downsample(np.concatenate([obj, seg[missing]]), voxel_m)
    return out
