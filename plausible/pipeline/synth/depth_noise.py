"""Depth-sensor noise models. :func:`apply_depth_noise`: a Kinect-class model (axial noise growing
with distance, disparity quantisation, dropouts at depth edges and at random; the tabletop
profile's). :func:`apply_sensor_noise`: that and a real capture's artefacts besides (flying pixels
along depth edges, the emitter's shadow, missing returns on steep surfaces, small holes, range
limits; the realistic profile's)."""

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


@dataclass(frozen=True)
class SensorNoise:
    """Parameters of :func:`apply_sensor_noise`: the artefacts of a real structured-light or
    active-stereo sensor (defaults: Kinect / RealSense class at 0.5-3 m)."""

    axial: DepthNoise = DepthNoise(edge_dropout=0.25)  # axial noise, quantisation, edge and random dropouts
    flying_probability: float = 0.5  # an edge pixel reads a mix of the fore- and background depths
    shadow_baseline_m: float = 0.05  # emitter-to-sensor baseline, along the image's +u: the background
    #                                  just right of a near edge is in the emitter's shadow (no reading)
    shadow_max_px: int = 24  # widest shadow band considered
    steep_start_deg: float = 70.0  # incidence angle where readings start to go missing ...
    steep_full_deg: float = 86.0  # ... and where none is left
    holes_per_image: tuple = (2, 8)  # range of small blob-shaped holes (dark or specular spots)
    hole_radius_px: tuple = (2.0, 7.0)
    max_range_m: float = 4.0  # nothing read beyond
    min_range_m: float = 0.25  # nor nearer than


def incidence_deg(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(h, w) angle (deg) between each pixel's ray and its surface normal, from a clean depth
    (normals from the back-projected neighbours); 0 where there is no reading or at a depth edge."""
    d = np.asarray(depth_m, np.float64)
    h, w = d.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    pts = np.stack([(u - cx) / fx * d, (v - cy) / fy * d, d], axis=-1)
    du = np.zeros_like(pts)
    dv = np.zeros_like(pts)
    du[:, 1:-1] = pts[:, 2:] - pts[:, :-2]
    dv[1:-1] = pts[2:] - pts[:-2]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1)
    ray = pts / np.maximum(np.linalg.norm(pts, axis=-1, keepdims=True), 1e-9)
    cos = np.abs(np.sum(n * ray, axis=-1)) / np.maximum(norm, 1e-12)
    ang = np.rad2deg(np.arccos(np.clip(cos, 0.0, 1.0)))
    ok = (d > 0) & (norm > 0) & ~depth_edges(d, 0.02)
    return np.where(ok, ang, 0.0)


def _local(d: np.ndarray, reduce) -> np.ndarray:
    """3x3 neighbourhood min or max of the readings (h, w), ignoring zeros."""
    fill = np.inf if reduce is np.minimum else 0.0
    x = np.pad(np.where(d > 0, d, fill), 1, constant_values=fill)
    h, w = d.shape
    out = x[1 : h + 1, 1 : w + 1].copy()
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out = reduce(out, x[dy : dy + h, dx : dx + w])
    return out


def flying_pixels(depth_m: np.ndarray, rng: np.random.Generator, probability: float, threshold_m: float) -> np.ndarray:
    """A copy of ``depth_m`` (h, w) where pixels at depth edges read, with ``probability``, a random
    mix of the nearest and farthest depth around them: the mixed returns along an object's outline
    that float between it and the background."""
    d = np.asarray(depth_m, np.float64)
    near, far = _local(d, np.minimum), _local(d, np.maximum)
    edge = (d > 0) & np.isfinite(near) & (far - near > threshold_m)
    fly = edge & (rng.random(d.shape) < probability)
    alpha = rng.random(d.shape)
    return np.where(fly, alpha * near + (1 - alpha) * far, d)


def emitter_shadow(depth_m: np.ndarray, baseline_focal_m_px: float, max_px: int) -> np.ndarray:
    """(h, w) bool: background pixels the emitter (offset along +u) cannot light, because a nearer
    surface to their left covers them: pixel u at depth z is shadowed by u - j at depth z' < z when
    j < baseline * f * (1/z' - 1/z)."""
    d = np.asarray(depth_m, np.float64)
    inv = np.where(d > 0, 1.0 / np.maximum(d, 1e-6), 0.0)
    shadow = np.zeros(d.shape, bool)
    for j in range(1, max_px + 1):
        left = np.zeros_like(inv)
        left[:, j:] = inv[:, :-j]
        shadow |= (d > 0) & (left > 0) & (baseline_focal_m_px * (left - inv) > j)
    return shadow


def blob_holes(shape: tuple, rng: np.random.Generator, count: tuple, radius_px: tuple) -> np.ndarray:
    """(h, w) bool: a random number of small elliptic holes."""
    h, w = shape
    holes = np.zeros(shape, bool)
    v, u = np.ogrid[:h, :w]
    for _ in range(int(rng.integers(count[0], count[1] + 1))):
        cu, cv = rng.uniform(0, w), rng.uniform(0, h)
        ru, rv = rng.uniform(*radius_px, size=2)
        holes |= ((u - cu) / ru) ** 2 + ((v - cv) / rv) ** 2 <= 1.0
    return holes


def apply_sensor_noise(
    depth_m: np.ndarray, K: np.ndarray, rng: np.random.Generator, noise: SensorNoise = SensorNoise()
) -> np.ndarray:
    """A realistic capture from a clean depth image: flying pixels at depth edges, the emitter's
    shadow beside near edges, missing returns on steep surfaces, small holes, the range limits,
    then the axial noise, quantisation and dropouts of :func:`apply_depth_noise`.

    Parameters
    ----------
    depth_m : (h, w) float
        Clean depth (m), 0 = nothing.
    K : (3, 3) float
        Camera intrinsics (px).
    rng : numpy.random.Generator
    noise : SensorNoise

    Returns
    -------
    (h, w) float32
        Noisy depth (m), 0 = no reading.
    """
    d = np.asarray(depth_m, np.float64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    ang = incidence_deg(d, fx, fy, cx, cy)
    p_steep = np.clip((ang - noise.steep_start_deg) / (noise.steep_full_deg - noise.steep_start_deg), 0.0, 1.0)
    drop = rng.random(d.shape) < p_steep
    drop |= emitter_shadow(d, noise.shadow_baseline_m * fx, noise.shadow_max_px)
    drop |= blob_holes(d.shape, rng, noise.holes_per_image, noise.hole_radius_px)
    drop |= (d > noise.max_range_m) | (d < noise.min_range_m)
    mixed = flying_pixels(d, rng, noise.flying_probability, noise.axial.edge_threshold_m)
    noisy = apply_depth_noise(mixed, rng, noise.axial)  # its edge dropouts follow the mixed image's edges
    return np.where(drop, 0.0, noisy).astype(np.float32)
