"""How deep two posed boxes overlap, by the separating-axis test.

Oriented boxes are given as poses (7,) (x, y, z, qw, qx, qy, qz; world frame, m) with their half
extents (3,) m. Two boxes are apart exactly when some axis separates their projections; of the 15
candidate axes (each box's three face normals and the 9 cross products of an edge of each), the
smallest overlap of the projections is how far one box must move to leave the other (the
penetration depth of convex bodies, exact for boxes up to the edge-edge axes' approximation).
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix


def penetration_depth(state_a: np.ndarray, half_a: np.ndarray, state_b: np.ndarray, half_b: np.ndarray) -> float:
    """The smallest overlap (m) of the two boxes' projections over the separating axes; <= 0 when
    some axis separates them (its magnitude then a lower bound of their distance).

    Parameters
    ----------
    state_a, state_b : (7,) float64
        Box poses (x, y, z, qw, qx, qy, qz), world frame, m.
    half_a, half_b : (3,) float64
        Their half extents (m).
    """
    Ra, Rb = quat_to_matrix(np.asarray(state_a)[3:7]), quat_to_matrix(np.asarray(state_b)[3:7])
    d = np.asarray(state_b, np.float64)[:3] - np.asarray(state_a, np.float64)[:3]
    axes = [Ra[:, i] for i in range(3)] + [Rb[:, i] for i in range(3)]
    for i in range(3):
        for k in range(3):
            c = np.cross(Ra[:, i], Rb[:, k])
            n = np.linalg.norm(c)
            if n > 1e-6:
                axes.append(c / n)
    A = np.array(axes)  # (s, 3) unit axes
    ra = np.abs(A @ Ra) @ np.asarray(half_a, np.float64)
    rb = np.abs(A @ Rb) @ np.asarray(half_b, np.float64)
    return float(np.min(ra + rb - np.abs(A @ d)))


def box_corners(state: np.ndarray, half_extent: np.ndarray) -> np.ndarray:
    """(8, 3) the world corners of a box posed at ``state`` (7,) (``half_extent`` (3,), m), in the order of
    :data:`plausible.pipeline.geometry.raycast.CORNER_SIGNS`."""
    from plausible.pipeline.geometry.raycast import CORNER_SIGNS

    state = np.asarray(state, np.float64)
    return (CORNER_SIGNS * np.asarray(half_extent, np.float64)) @ quat_to_matrix(state[3:7]).T + state[:3]


def footprint_overlap_m(state_a: np.ndarray, half_a: np.ndarray, state_b: np.ndarray, half_b: np.ndarray) -> float:
    """How deep the two boxes' footprints (their outlines seen from above, world xy) overlap (m): the
    smallest overlap of their projections over the edge normals of both outlines; <= 0 when apart.
    Arguments as :func:`penetration_depth`."""
    from scipy.spatial import ConvexHull

    outlines = []
    for state, half in ((state_a, half_a), (state_b, half_b)):
        xy = box_corners(state, half)[:, :2]
        try:
            outlines.append(xy[ConvexHull(xy).vertices])
        except Exception:  # a degenerate outline (a box seen edge-on from above): its points
            outlines.append(xy)
    axes = []
    for poly in outlines:
        edges = np.roll(poly, -1, axis=0) - poly
        n = np.column_stack([-edges[:, 1], edges[:, 0]])
        norm = np.linalg.norm(n, axis=1)
        axes.append(n[norm > 1e-9] / norm[norm > 1e-9, None])
    A = np.concatenate(axes)
    pa, pb = outlines[0] @ A.T, outlines[1] @ A.T  # (k, s) projections
    overlap = np.minimum(pa.max(axis=0), pb.max(axis=0)) - np.maximum(pa.min(axis=0), pb.min(axis=0))
    return float(overlap.min())
