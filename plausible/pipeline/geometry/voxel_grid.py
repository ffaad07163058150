"""Voxel grids: downsampling of point clouds, occupancy grids and the solids their shells enclose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry import checks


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
    pts = checks.points("points", points)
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


def _ball(radius: int) -> np.ndarray:
    r = int(radius)
    g = np.mgrid[-r : r + 1, -r : r + 1, -r : r + 1]
    return (g**2).sum(axis=0) <= r * r + 0.5


@dataclass(frozen=True)
class Grid:
    """A voxel grid: voxel ``(i, j, k)`` has its centre at ``origin + voxel * (i, j, k)``."""

    origin: np.ndarray
    voxel: float
    shape: tuple

    def centres(self) -> np.ndarray:
        """(nx*ny*nz, 3) float64 voxel centres, m, in C order."""
        idx = np.indices(self.shape).reshape(3, -1).T
        return self.origin + self.voxel * idx


def make_grid(points: np.ndarray, voxel_m: float, max_cells: int, pad: int) -> Grid:
    """Grid covering the points with ``pad`` empty voxels around; the voxel grows so that the
    longest side has at most ``max_cells`` voxels."""
    pts = checks.points("points", points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    voxel = max(voxel_m, float((hi - lo).max()) / max_cells)
    shape = tuple(int(s) for s in np.ceil((hi - lo) / voxel).astype(int) + 1 + 2 * pad)
    return Grid(lo - pad * voxel, voxel, shape)


def occupancy(points: np.ndarray, grid: Grid) -> np.ndarray:
    """(nx, ny, nz) bool: voxels holding at least one point."""
    idx = np.round((np.asarray(points, np.float64) - grid.origin) / grid.voxel).astype(np.int64)
    idx = np.clip(idx, 0, np.array(grid.shape) - 1)
    occ = np.zeros(grid.shape, bool)
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    return occ


def shell_solid(occ: np.ndarray, closing_voxels: int) -> tuple[np.ndarray, float]:
    """Solid enclosed by surface voxels: dilate, fill enclosed cavities, erode back.

    Returns
    -------
    solid : (nx, ny, nz) bool
    enclosed : float
        Share of the filled volume that the filling added (0 when the shell is open).
    """
    ball = _ball(closing_voxels)
    dil = ndimage.binary_dilation(occ, ball)
    filled = ndimage.binary_fill_holes(dil)
    enclosed = float((filled & ~dil).sum()) / max(float(filled.sum()), 1.0)
    return ndimage.binary_erosion(filled, ball, border_value=0) | occ, enclosed
