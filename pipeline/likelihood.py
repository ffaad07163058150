"""Depth-image likelihood: clipped sum of squared differences over the observed pixels."""

from __future__ import annotations

import numpy as np


def depth_ssd(rendered_m: np.ndarray, observed_m: np.ndarray, clip_m: float) -> np.ndarray:
    """Sum over valid observed pixels of the squared, clipped depth difference.

    Pixels with no observed reading (0) are ignored; a rendered 0 (nothing there) against a
    reading counts as a full ``clip_m`` difference.

    Parameters
    ----------
    rendered_m : (..., h, w) float
        Rendered depth (m), 0 where nothing is rendered.
    observed_m : (h, w) float
        Observed depth (m), 0 = no reading.
    clip_m : float
        Per-pixel difference bound (m).

    Returns
    -------
    (...,) float64
        SSD in m^2.
    """
    rendered = np.asarray(rendered_m, dtype=np.float64)
    observed = np.asarray(observed_m, dtype=np.float64)
    valid = observed > 0
    diff = np.where(rendered > 0, rendered - observed, clip_m)
    diff = np.minimum(np.abs(diff), clip_m)
    return np.sum(np.where(valid, diff * diff, 0.0), axis=(-2, -1))


def log_likelihood(rendered_m: np.ndarray, observed_m: np.ndarray, sigma_m: float, clip_m: float,
                   pixel_weight: float = 1.0) -> np.ndarray:
    """Log-likelihood ``-pixel_weight * SSD / (2 sigma^2)`` of rendered against observed depth.

    Parameters
    ----------
    rendered_m : (..., h, w) float
    observed_m : (h, w) float
    sigma_m : float
        Per-pixel noise standard deviation (m).
    clip_m : float
        Per-pixel difference bound (m), see :func:`depth_ssd`.
    pixel_weight : float
        Down-weights correlated neighbouring pixels (1 = independent pixels).

    Returns
    -------
    (...,) float64
    """
    return -pixel_weight * depth_ssd(rendered_m, observed_m, clip_m) / (2.0 * sigma_m * sigma_m)
