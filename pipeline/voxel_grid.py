"""Voxel-grid downsampling of point clouds."""

from __future__ import annotations

import numpy as np


def voxel_downsample(
    points: np.ndarray, voxel_m: float, labels: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """One point per occupied voxel: the centroid of the points in it.

    Parameters
    ----------
    points : (k, 3) float64, m
    voxel_m : float
        Voxel edge (m); voxels are aligned to the origin.
    labels : (k,) int, optional
        Per-point labels; a voxel gets the smallest label among its points.

    Returns
    -------
    points : (n, 3) float64
    labels : (n,) int or None
    """
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts) == 0 or voxel_m <= 0:
        return pts.copy(), None if labels is None else np.asarray(labels).copy()
    keys = np.floor(pts / voxel_m).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inv, pts)
    out = sums / counts[:, None]
    if labels is None:
        return out, None
    lab = np.full(len(counts), np.iinfo(np.int64).max, np.int64)
    np.minimum.at(lab, inv, np.asarray(labels, np.int64))
    return out, lab
