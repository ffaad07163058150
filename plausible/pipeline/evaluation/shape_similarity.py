"""Comparing an extracted cloud with a true surface: Hausdorff similarity, Chamfer distance, F-score.

Similarity (Desingh et al.): ``100 * max(0, 1 - H / diameter)`` with ``H`` the symmetric
Hausdorff distance between the extracted cloud and the true surface (densely sampled) and
``diameter`` the object's diameter. Chamfer distance here is the mean of the two directed mean
nearest-neighbour distances. F-score at ``tau``: harmonic mean of precision (share of extracted
points within ``tau`` of the true surface) and recall (share of true-surface samples within
``tau`` of the extracted cloud).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def directed_distances(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(k,) float64: distance from each source point (k, 3) to its nearest target point (m, 3)."""
    d, _ = cKDTree(np.asarray(target, np.float64)).query(np.asarray(source, np.float64))
    return d


def similarity(hausdorff: float, diameter: float) -> float:
    """``100 * max(0, 1 - hausdorff / diameter)`` (same units for both)."""
    return 100.0 * max(0.0, 1.0 - float(hausdorff) / float(diameter))


def fscore(d_pred_to_true: np.ndarray, d_true_to_pred: np.ndarray, tau: float) -> tuple[float, float, float]:
    """(F, precision, recall) at threshold ``tau`` from the two sets of directed distances."""
    p = float(np.mean(d_pred_to_true <= tau)) if len(d_pred_to_true) else 0.0
    r = float(np.mean(d_true_to_pred <= tau)) if len(d_true_to_pred) else 0.0
    f = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return f, p, r


def compare(extracted: np.ndarray, true_surface: np.ndarray, diameter: float, tau: float) -> dict:
    """All metrics of an extracted cloud against true-surface samples (one unit throughout).

    Parameters
    ----------
    extracted : (k, 3) float64
    true_surface : (m, 3) float64
        Dense samples of the true surface, same frame.
    diameter : float
    tau : float
        F-score threshold.

    Returns
    -------
    dict with ``hausdorff``, ``hausdorff_pred_to_true``, ``hausdorff_true_to_pred``, ``chamfer``,
    ``similarity`` (percent), ``fscore``, ``precision``, ``recall``.
    """
    return metrics(
        directed_distances(extracted, true_surface), directed_distances(true_surface, extracted), diameter, tau
    )


def metrics(d_pred_to_true: np.ndarray, d_true_to_pred: np.ndarray, diameter: float, tau: float) -> dict:
    """The metrics of :func:`compare` from the two sets of directed distances (k,), (m,) (one unit)."""
    a, b = np.asarray(d_pred_to_true, np.float64), np.asarray(d_true_to_pred, np.float64)
    h_ab, h_ba = float(a.max()), float(b.max())
    h = max(h_ab, h_ba)
    f, p, r = fscore(a, b, tau)
    return {
        "hausdorff": h,
        "hausdorff_pred_to_true": h_ab,
        "hausdorff_true_to_pred": h_ba,
        "chamfer": 0.5 * (float(a.mean()) + float(b.mean())),
        "similarity": similarity(h, diameter),
        "fscore": f,
        "precision": p,
        "recall": r,
    }
