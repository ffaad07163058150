"""The annotated object on a fused surface: the selected segment grown over the surface that several
views' depth, integrated with their known poses, give (:mod:`plausible.workers.fusion`).

The strokes are drawn on one view, so the selection (strokes, hull, support plane) runs on that
view's depth; the fused surface then supplies the sides that view missed: the points of the
connected pieces of the fused surface above the support plane that touch the selected points,
where the selected points are not. The closed mesh is carved by what every view saw through
(:class:`OtherView`, :func:`plausible.pipeline.catalogue.meshing.closed_mesh`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.voxel_grid import voxel_downsample


@dataclass(frozen=True)
class OtherView:
    """Another posed image of the scene, for carving what it saw through.

    Attributes
    ----------
    depth_m : (h, w) float, m, 0 = no reading
    intrinsics : Intrinsics
    T_view_cam : (4, 4) float64
        Maps the annotated image's camera frame to this view's (m): ``x_view = T @ x_cam``.
    """

    depth_m: np.ndarray
    intrinsics: camera.Intrinsics
    T_view_cam: np.ndarray


def grow_segment(
    segment_cam: np.ndarray,
    fused_cam: np.ndarray,
    plane: tuple[np.ndarray, float],
    clearance_m: float,
    radius_m: float,
    reach_m: float,
    voxel_m: float,
) -> np.ndarray:
    """The selected points, plus the object's points on the fused surface that they lack (its other sides).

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
    grown : (k, 3) float64, m
        The selected points and the fused points they lack.
    fused_object : (o, 3) float64, m
        The object's points on the fused surface alone (empty when none touches the selected points).
    """
    seg = np.asarray(segment_cam, np.float64)
    fused = np.asarray(fused_cam, np.float64)
    n, d = plane
    none = np.zeros((0, 3))
    if not len(fused) or not len(seg):
        return seg, none
    centre = 0.5 * (seg.min(axis=0) + seg.max(axis=0))
    r = 0.5 * float(np.linalg.norm(seg.max(axis=0) - seg.min(axis=0))) + reach_m
    fused = fused[(np.linalg.norm(fused - centre, axis=1) < r) & (fused @ n + d > clearance_m)]
    if not len(fused):
        return seg, none
    fused, _ = voxel_downsample(fused, voxel_m)
    pairs = cKDTree(fused).query_pairs(radius_m, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(fused), len(fused)))
    _, labels = connected_components(g, directed=False)
    touching = cKDTree(seg).query(fused)[0] < radius_m
    obj = fused[np.isin(labels, np.unique(labels[touching]))]
    if not len(obj):
        return seg, none
    # The annotated view's own readings stay: the fused surface is coarser (its voxel) and thins what is
    # thinner than its truncation (a plate); it adds what the annotated view did not see.
    new = obj[cKDTree(seg).query(obj)[0] > radius_m]
    return (np.concatenate([seg, voxel_downsample(new, voxel_m)[0]]) if len(new) else seg), obj
