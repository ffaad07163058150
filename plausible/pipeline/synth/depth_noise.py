"""A Kinect-class depth-sensor noise model: axial noise growing with distance, disparity
quantisation, and dropouts at depth edges and at random."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of :func:`apply_depth_noise` (defaults: a Kinect v1 at 0.5-3 m)."""

    axial_a_m: float = 0.0012  # axial sigma(z) = a + b (z - z0)^2 (Nguyen, Izadi, Lovell 2012)
    axial_b_m: float = 0.0019
    axial_z0_m: float = 0.4
    baseline_focal_m_px: float = 0.075 * 580.0  # disparity d = baseline * f / z (m * px)
    disparity_step_px: float = 1.0 / 8.0  # sub-pixel disparity resolution
    edge_threshold_m: float = 0.02  # a jump larger than this between neighbours is a depth edge
    edge_dropout: float = 0.6  # probability that a pixel at a depth edge has no reading
    random_dropout: float = 0.002  # probability that any pixel has no reading


def depth_edges(depth_m: np.ndarray, threshold_m: float) -> np.ndarray:
    """Pixels (h, w) bool next to a depth jump larger than ``threshold_m`` (or next to a hole)."""
    d = np.asarray(depth_m, dtype=np.float64)
    edge = np.zeros(d.shape, bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(d, axis=axis))
        hole = (np.diff(d > 0, axis=axis)) != 0
        jump = (diff > threshold_m) | hole
        if axis == 0:
            edge[:-1] |= jump
            edge[1:] |= jump
        else:
            edge[:, :-1] |= jump
            edge[:, 1:] |= jump
    return edge & (d > 0)


def apply_depth_noise(depth_m: np.ndarray, rng: np.random.Generator, noise: DepthNoise = DepthNoise()) -> np.ndarray:
    """A noisy copy of a clean depth image.

    Parameters
    ----------
    depth_m : (h, w) float
        Clean depth (m), 0 = nothing.
    rng : numpy.random.Generator
    noise : DepthNoise

    Returns
    -------
    (h, w) float32
        Noisy depth (m), 0 = no reading.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    valid = d > 0
    sigma = noise.axial_a_m + noise.axial_b_m * (d - noise.axial_z0_m) ** 2
    noisy = d + rng.normal(0.0, 1.0, d.shape) * sigma
    # Quantise in disparity, as a structured-light sensor measures it.
    disparity = noise.baseline_focal_m_px / np.where(valid, np.maximum(noisy, 1e-3), 1.0)
    disparity = np.round(disparity / noise.disparity_step_px) * noise.disparity_step_px
    noisy = noise.baseline_focal_m_px / np.maximum(disparity, 1e-6)
    drop = depth_edges(d, noise.edge_threshold_m) & (rng.random(d.shape) < noise.edge_dropout)
    drop |= rng.random(d.shape) < noise.random_dropout
    return np.where(valid & ~drop, noisy, 0.0).astype(np.float32)
