"""Bounding-volume hierarchy (AABB tree) over line segments: build, nearest-distance and radius queries.

The tree is a set of flat arrays (no Python objects per node), built by recursive median
splits of the segment midpoints along the widest axis. Queries are vectorised over all query
points at once: a frontier of (point, node) pairs descends the tree level by level and is
pruned with each pair's box distance against the point's best distance so far.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline.geometry import checks


@dataclass(frozen=True)
class AABBTree:
    """Flat AABB tree over segments ``a[i] -> b[i]``.

    Attributes
    ----------
    seg_a, seg_b : (m, 3) float64, m
        Segment endpoints, reordered so that each leaf covers a contiguous range.
    lo, hi : (n_nodes, 3) float64, m
        Node boxes.
    left, right : (n_nodes,) int64
        Children; -1 at leaves.
    start, count : (n_nodes,) int64
        A leaf's range of segments (``count`` is 0 at internal nodes).
    segment_id : (m,) int64
        Original index of each reordered segment.
    """

    seg_a: np.ndarray
    seg_b: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    start: np.ndarray
    count: np.ndarray
    segment_id: np.ndarray

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return len(self.seg_a)


def polyline_segments(polylines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Segments of polylines; a single-point polyline gives a zero-length segment.

    Parameters
    ----------
    polylines : list of (n_i, 3) float64, m

    Returns
    -------
    a, b : (m, 3) float64
    """
    a, b = [], []
    for p in polylines:
        p = checks.points("polyline", p)
        if len(p) == 1:
            a.append(p)
            b.append(p)
        elif len(p) > 1:
            a.append(p[:-1])
            b.append(p[1:])
    if not a:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(a), np.concatenate(b)


def build(seg_a: np.ndarray, seg_b: np.ndarray, leaf_size: int = 8) -> AABBTree:
    """Build the tree.

    Parameters
    ----------
    seg_a, seg_b : (m, 3) float64, m, m >= 1
    leaf_size : int
        Most segments per leaf.
    """
    seg_a = checks.points("seg_a", seg_a)
    seg_b = checks.points("seg_b", seg_b)
    if len(seg_a) == 0 or len(seg_a) != len(seg_b):
        raise ValueError(f"need matching non-empty segment arrays, got {len(seg_a)} and {len(seg_b)}")
    order = np.arange(len(seg_a))
    mid = 0.5 * (seg_a + seg_b)
    smin, smax = np.minimum(seg_a, seg_b), np.maximum(seg_a, seg_b)
    lo, hi, left, right, start, count = [], [], [], [], [], []
    # Stack of (node index, range start, range end) over ``order``.
    lo.append(None), hi.append(None), left.append(-1), right.append(-1), start.append(0), count.append(0)
    stack = [(0, 0, len(order))]
    while stack:
        node, s, e = stack.pop()
        idx = order[s:e]
        lo[node], hi[node] = smin[idx].min(axis=0), smax[idx].max(axis=0)
        if e - s <= leaf_size:
            start[node], count[node] = s, e - s
            continue
        c = mid[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        half = (e - s) // 2
        part = np.argpartition(c[:, axis], half)
        order[s:e] = idx[part]
        for child, (cs, ce) in zip(("l", "r"), ((s, s + half), (s + half, e))):
            k = len(lo)
            lo.append(None), hi.append(None), left.append(-1), right.append(-1), start.append(0), count.append(0)
            if child == "l":
                left[node] = k
            else:
                right[node] = k
            stack.append((k, cs, ce))
    return AABBTree(
        seg_a=seg_a[order],
        seg_b=seg_b[order],
        lo=np.array(lo),
        hi=np.array(hi),
        left=np.array(left, np.int64),
        right=np.array(right, np.int64),
        start=np.array(start, np.int64),
        count=np.array(count, np.int64),
        segment_id=order.copy(),
    )


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance from points to segments, elementwise.

    Parameters
    ----------
    p, a, b : (k, 3) float64

    Returns
    -------
    (k,) float64
    """
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.where(denom > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    q = a + t[:, None] * ab
    return np.linalg.norm(p - q, axis=1)


def _box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    d = np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0)  # per axis, one of the two is 0
    return np.linalg.norm(d, axis=1)


def query(tree: AABBTree, points: np.ndarray, max_distance: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point to its nearest segment.

    Parameters
    ----------
    tree : AABBTree
    points : (k, 3) float64, m
    max_distance : float, m
        Distances beyond it are not resolved: such points get ``inf`` and segment -1.

    Returns
    -------
    distance : (k,) float64, m
    segment : (k,) int64
        Original index of the nearest segment.
    """
    pts = checks.points("points", points)
    k = len(pts)
    best = np.full(k, np.inf)
    best_seg = np.full(k, -1, np.int64)
    if k == 0:
        return best, best_seg
    # Upper bound from the segment with the nearest midpoint: tightens pruning from the start.
    mids = 0.5 * (tree.seg_a + tree.seg_b)
    _, j = cKDTree(mids).query(pts)
    d0 = point_segment_distance(pts, tree.seg_a[j], tree.seg_b[j])
    take = d0 <= max_distance
    best[take], best_seg[take] = d0[take], j[take]
    bound = np.where(take, d0, max_distance)
    pi = np.arange(k)
    ni = np.zeros(k, np.int64)
    while len(pi):
        bd = _box_distance(pts[pi], tree.lo[ni], tree.hi[ni])
        keep = bd <= bound[pi]
        pi, ni = pi[keep], ni[keep]
        leaf = tree.count[ni] > 0
        lp, ln = pi[leaf], ni[leaf]
        if len(lp):
            cnt = tree.count[ln]
            rep_p = np.repeat(lp, cnt)
            offs = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            seg = np.repeat(tree.start[ln], cnt) + offs
            d = point_segment_distance(pts[rep_p], tree.seg_a[seg], tree.seg_b[seg])
            # Per point, the minimum over its candidate segments.
            order = np.lexsort((d, rep_p))
            rp, dd, ss = rep_p[order], d[order], seg[order]
            first = np.concatenate([[True], rp[1:] != rp[:-1]])
            rp, dd, ss = rp[first], dd[first], ss[first]
            better = dd < best[rp]
            best[rp[better]], best_seg[rp[better]] = dd[better], ss[better]
            bound[rp[better]] = np.minimum(bound[rp[better]], dd[better])
        ip, inn = pi[~leaf], ni[~leaf]
        pi = np.concatenate([ip, ip])
        ni = np.concatenate([tree.left[inn], tree.right[inn]])
    found = (best_seg >= 0) & (best <= max_distance)
    out_seg = np.full(k, -1, np.int64)
    out_seg[found] = tree.segment_id[best_seg[found]]
    best[~found] = np.inf
    return best, out_seg


def within(tree: AABBTree, points: np.ndarray, radius: float) -> np.ndarray:
    """(k,) bool: points within ``radius`` (m) of some segment."""
    d, _ = query(tree, points, max_distance=radius)
    return d <= radius
