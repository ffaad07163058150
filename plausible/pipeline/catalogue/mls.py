"""Moving least squares: normals, outlier removal and projection onto a locally fitted surface.

Each point's neighbourhood (its ``neighbours`` nearest points, Gaussian-weighted with sigma
``radius/2`` and cut at ``radius``) defines a local frame (weighted PCA) and a polynomial height
field over it (order 1: plane, order 2: quadric). The point is moved onto that surface; a point
with too few neighbours within ``radius``, or farther from its surface than ``outlier_factor``
times the neighbourhood's weighted RMS residual, is dropped.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from plausible.pipeline.catalogue.config import MLSConfig
from plausible.pipeline.geometry import checks


def estimate_normals(points: np.ndarray, k: int = 16, viewpoint: np.ndarray | None = None) -> np.ndarray:
    """Unit normals by PCA of each point's ``k`` nearest neighbours.

    Parameters
    ----------
    points : (n, 3) float64, m
    k : int
    viewpoint : (3,) float64, optional
        Normals are turned to face it (e.g. the camera centre, the origin of the camera frame).

    Returns
    -------
    (n, 3) float64; NaN rows when ``n < 3``.
    """
    pts = checks.points("points", points)
    n = len(pts)
    if n < 3:
        return np.full((n, 3), np.nan)
    k = min(k, n)
    _, idx = cKDTree(pts).query(pts, k=k)
    nb = pts[idx]  # (n, k, 3)
    q = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", q, q)
    _, vecs = np.linalg.eigh(cov)
    nrm = vecs[:, :, 0]
    if viewpoint is not None:
        flip = np.einsum("ij,ij->i", nrm, np.asarray(viewpoint, np.float64) - pts) < 0
        nrm[flip] *= -1
    return nrm


def statistical_inliers(points: np.ndarray, k: int, std_ratio: float) -> np.ndarray:
    """(n,) bool: points whose mean distance to their ``k`` neighbours is within
    ``std_ratio`` standard deviations above the cloud's average of it.

    Parameters
    ----------
    points : (n, 3) float64, m
    """
    pts = checks.points("points", points)
    if len(pts) <= k:
        return np.ones(len(pts), bool)
    dist, _ = cKDTree(pts).query(pts, k=k + 1)
    mean = dist[:, 1:].mean(axis=1)
    return mean <= mean.mean() + std_ratio * mean.std()


def _design(u: np.ndarray, v: np.ndarray, order: int) -> np.ndarray:
    one = np.ones_like(u)
    if order == 1:
        return np.stack([one, u, v], axis=-1)
    return np.stack([one, u, v, u * u, u * v, v * v], axis=-1)


def mls_project(points: np.ndarray, cfg: MLSConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project points onto their moving-least-squares surface, dropping outliers.

    Parameters
    ----------
    points : (n, 3) float64, m
    cfg : MLSConfig

    Returns
    -------
    projected : (m, 3) float64, m
        The kept points, moved onto the surface.
    keep : (n,) bool
        Which input points were kept.
    normals : (m, 3) float64
        Unit normals of the fitted surface at the projected points (unoriented).
    """
    pts = checks.points("points", points)
    n = len(pts)
    if n < max(cfg.min_neighbours + 1, 4):
        return pts[:0].copy(), np.zeros(n, bool), np.zeros((0, 3))
    k = min(cfg.neighbours + 1, n)
    dist, idx = cKDTree(pts).query(pts, k=k)
    sigma = cfg.radius_m / 2.0
    w = np.exp(-0.5 * (dist / sigma) ** 2) * (dist <= cfg.radius_m)
    support = (dist[:, 1:] <= cfg.radius_m).sum(axis=1)
    nb = pts[idx]  # (n, k, 3)
    wsum = w.sum(axis=1, keepdims=True)
    c = np.einsum("nk,nki->ni", w, nb) / wsum
    q = nb - c[:, None, :]
    cov = np.einsum("nk,nki,nkj->nij", w, q, q) / wsum[:, :, None]
    _, vecs = np.linalg.eigh(cov)
    nrm, e1, e2 = vecs[:, :, 0], vecs[:, :, 2], vecs[:, :, 1]
    lu = np.einsum("nki,ni->nk", q, e1)
    lv = np.einsum("nki,ni->nk", q, e2)
    lh = np.einsum("nki,ni->nk", q, nrm)
    order = 2 if cfg.order >= 2 else 1
    A = _design(lu, lv, order)  # (n, k, p)
    p = A.shape[-1]
    AtWA = np.einsum("nk,nkp,nkq->npq", w, A, A) + 1e-12 * np.eye(p)
    AtWh = np.einsum("nk,nkp,nk->np", w, A, lh)
    # Quadrics need enough support; fall back to planes where it is thin.
    if order == 2:
        thin = support < 8
        if thin.any():
            AtWA[thin, 3:, :] = 0.0
            AtWA[thin, :, 3:] = 0.0
            AtWA[thin, 3:, 3:] = np.eye(3)
            AtWh[thin, 3:] = 0.0
    coef = np.linalg.solve(AtWA, AtWh[..., None])[..., 0]  # (n, p)
    fit = np.einsum("nkp,np->nk", A, coef)
    res = lh - fit
    rms = np.sqrt(np.einsum("nk,nk->n", w, res**2) / wsum[:, 0])
    # The point itself is neighbour 0 (distance 0).
    u0, v0 = lu[:, 0], lv[:, 0]
    a0 = _design(u0, v0, order)
    h0 = np.einsum("np,np->n", a0, coef)
    r0 = np.abs(lh[:, 0] - h0)
    keep = (support >= cfg.min_neighbours) & (r0 <= np.maximum(cfg.outlier_factor * rms, cfg.outlier_floor_m))
    proj = c + u0[:, None] * e1 + v0[:, None] * e2 + h0[:, None] * nrm
    if order == 2:
        fu = coef[:, 1] + 2 * coef[:, 3] * u0 + coef[:, 4] * v0
        fv = coef[:, 2] + coef[:, 4] * u0 + 2 * coef[:, 5] * v0
    else:
        fu, fv = coef[:, 1], coef[:, 2]
    sn = nrm - fu[:, None] * e1 - fv[:, None] * e2
    sn /= np.linalg.norm(sn, axis=1, keepdims=True)
    return proj[keep], keep, sn[keep]
