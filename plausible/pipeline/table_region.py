"""The part of the scene that is on the table: points above the support plane *and* over it.

Real captures show more than the table: the floor beyond it (below the plane), but also walls,
shelves and people above the plane's height. Everything above the plane is not an object on the
table; what is over the table's observed extent (the convex hull of the plane's inliers, seen
from above, padded for objects that overhang its edge) and not far above it may be.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

TABLE_BAND_M = 0.015  # points this close to the support plane are the table's
MIN_TABLE_POINTS = 200  # fewer table points than this: no region (everything above the plane counts)
MIN_TABLE_AREA_M2 = 0.02  # a smaller hull is not a table top (a box top taken for the plane, say)
OVERHANG_M = 0.06  # objects may stand this far beyond the table's observed edge
MAX_HEIGHT_M = 0.6  # nothing on the table stands higher than this above it
MAX_HULL_POINTS = 5000  # table points the hull is computed from (an evenly strided subset)
WALL_MIN_HEIGHT_M = 0.45  # what stands higher above the table than any object may be a wall ...
WALL_FIT_HEIGHT_M = 0.2  # ... fitted on the points above this height ...
MIN_WALL_POINTS = 300  # ... when at least this many ...
WALL_MIN_SPREAD_M = 0.05  # ... span a surface (its second extent, a standard deviation) ...
WALL_TOL_M = 0.02  # ... and the points this close to its plane are the wall's
CELL_M = 0.03  # the table points are gridded in cells this size to find the table's connected extent ...
MIN_PART_SHARE = 0.2  # ... and parts with at least this share of the largest part's points are the table


@dataclass(frozen=True)
class TableRegion:
    """The table's observed extent in the world frame (z up, the plane at z = 0).

    Attributes
    ----------
    equations : (f, 3) float64
        The hull's edges as half-planes ``a x + b y + c <= 0`` with ``|(a, b)| = 1`` (m).
    area_m2 : float
    """

    equations: np.ndarray
    area_m2: float

    def contains(
        self, points_world: np.ndarray, overhang_m: float = OVERHANG_M, max_height_m: float = MAX_HEIGHT_M
    ) -> np.ndarray:
        """(k,) bool: which world points (k, 3) lie over the table (within ``overhang_m`` of its
        hull) and at most ``max_height_m`` above it."""
        p = np.asarray(points_world, dtype=np.float64)
        signed = p[:, :2] @ self.equations[:, :2].T + self.equations[:, 2]
        return np.all(signed <= overhang_m, axis=1) & (p[:, 2] <= max_height_m)


def table_region(points_world: np.ndarray, band_m: float = TABLE_BAND_M) -> TableRegion | None:
    """The table's observed extent from the points (k, 3) of a depth image in the world frame
    whose support plane is z = 0; None when too few points are on the plane to tell."""
    p = np.asarray(points_world, dtype=np.float64)
    on = _connected_table(p[np.abs(p[:, 2]) < band_m, :2])
    if len(on) < MIN_TABLE_POINTS:
        return None
    if len(on) > MAX_HULL_POINTS:
        on = on[:: int(np.ceil(len(on) / MAX_HULL_POINTS))]
    try:
        hull = ConvexHull(on)
    except QhullError:
        return None
    if hull.volume < MIN_TABLE_AREA_M2:  # a 2-D hull's "volume" is its area
        return None
    return TableRegion(np.asarray(hull.equations, dtype=np.float64), float(hull.volume))


def _connected_table(xy: np.ndarray) -> np.ndarray:
    """The points (k, 2) of the plane that form the table: its large connected parts on a grid, not
    the line where a wall or a shelf beyond the table crosses the plane's height."""
    if len(xy) < MIN_TABLE_POINTS:
        return xy
    cell = np.floor((xy - xy.min(axis=0)) / CELL_M).astype(np.int64)
    occupied = np.zeros(cell.max(axis=0) + 1, bool)
    occupied[cell[:, 0], cell[:, 1]] = True
    labels, n = ndimage.label(ndimage.binary_dilation(occupied), structure=np.ones((3, 3), bool))
    point_label = labels[cell[:, 0], cell[:, 1]]
    counts = np.bincount(point_label, minlength=n + 1)
    counts[0] = 0
    keep = counts >= MIN_PART_SHARE * counts.max()
    return xy[keep[point_label]]


def drop_walls(points_world: np.ndarray, keep: np.ndarray, max_walls: int = 2) -> np.ndarray:
    """``keep`` (k,) bool without the points of walls standing at the table's edge.

    A wall flush with the table rises over its edge, within the overhang, and so passes the
    extent test. Where something stands higher than any object (``WALL_MIN_HEIGHT_M``), the kept
    points above ``WALL_FIT_HEIGHT_M`` are fitted with a plane; if most of them lie on it and it
    spans a surface (not a line), it is a wall (or another large surface behind the table) and
    every kept point within ``WALL_TOL_M`` of it is dropped, down to the table. Up to
    ``max_walls`` walls (a corner)."""
    keep = np.array(keep, dtype=bool, copy=True)
    p = np.asarray(points_world, dtype=np.float64)
    for _ in range(max_walls):
        if np.count_nonzero(keep & (p[:, 2] > WALL_MIN_HEIGHT_M)) < MIN_WALL_POINTS // 10:
            break
        high = p[keep & (p[:, 2] > WALL_FIT_HEIGHT_M)]
        if len(high) < MIN_WALL_POINTS:
            break
        near = np.ones(len(high), bool)
        for _ in range(4):  # refit on the points near the plane (objects or a shelf beside it)
            c = high[near].mean(axis=0)
            _, sv, vt = np.linalg.svd(high[near] - c, full_matrices=False)
            n = vt[2]
            near = np.abs((high - c) @ n) < 2 * WALL_TOL_M
            if near.sum() < MIN_WALL_POINTS:
                break
        spread = sv[1] / np.sqrt(max(near.sum(), 1))  # the plane's second extent (m, a std)
        if near.mean() < 0.5 or spread < WALL_MIN_SPREAD_M:
            keep &= p[:, 2] <= WALL_MIN_HEIGHT_M  # no wall: only what is too high for an object goes
            break
        keep &= np.abs((p - c) @ n) >= WALL_TOL_M
    return keep


def on_table(points_world: np.ndarray, above_m: float) -> np.ndarray:
    """(k,) bool: the points (k, 3), world frame, that may belong to objects on the table: more
    than ``above_m`` above the plane and, where the table's extent can be told, over it."""
    p = np.asarray(points_world, dtype=np.float64)
    above = p[:, 2] > above_m
    region = table_region(p)
    if region is None:
        return above
    idx = np.flatnonzero(above)
    above[idx] = region.contains(p[idx])
    return drop_walls(p, above)
