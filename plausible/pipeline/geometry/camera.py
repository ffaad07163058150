"""Pinhole camera geometry: intrinsics, projection, back-projection, depth downsampling.

Pixel convention (FORMATS.md): ``(u, v)`` = (column, row), the centre of the top-left pixel
is ``(0, 0)``, ``u = fx * X / Z + cx``. Camera frame is OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import checks


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels (focal lengths in pixels)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> Intrinsics:
        """From a 3x3 (or 9-vector) camera matrix ``[fx, 0, cx, 0, fy, cy, 0, 0, 1]``; any other
        shape raises ValueError."""
        K = np.asarray(K, dtype=np.float64)
        K = checks.camera_matrix("K", K.reshape(3, 3) if K.shape == (9,) else K)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(width), int(height))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def cropped(self, u0: int, v0: int, width: int, height: int) -> Intrinsics:
        """Intrinsics of the window whose top-left pixel is ``(u0, v0)`` of this image."""
        return Intrinsics(self.fx, self.fy, self.cx - u0, self.cy - v0, int(width), int(height))

    def downsampled(self, factor: int) -> Intrinsics:
        """Intrinsics of an image reduced by ``factor`` x ``factor`` blocks.

        Block ``(u', v')`` covers pixels ``factor*u' .. factor*u' + factor - 1``, whose centre is
        ``u = factor*u' + (factor - 1)/2``; hence ``cx' = (cx - (factor - 1)/2) / factor``.
        """
        if factor == 1:
            return self
        off = (factor - 1) / 2.0
        return Intrinsics(
            self.fx / factor,
            self.fy / factor,
            (self.cx - off) / factor,
            (self.cy - off) / factor,
            self.width // factor,
            self.height // factor,
        )


def project(points_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixel coordinates of camera-frame points.

    Parameters
    ----------
    points_cam : (k, 3) float64
        Points in the camera frame (m); Z > 0.

    Returns
    -------
    (k, 2) float64
        ``(u, v)`` in pixels.

    Raises
    ------
    ValueError
        When ``points_cam`` is not (k, 3).
    """
    p = checks.points("points_cam", points_cam)
    z = p[:, 2]
    return np.stack([intr.fx * p[:, 0] / z + intr.cx, intr.fy * p[:, 1] / z + intr.cy], axis=1)


def backproject(uv: np.ndarray, depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points from pixel coordinates and their depths.

    Parameters
    ----------
    uv : (k, 2) float64
        Pixel coordinates.
    depth_m : (k,) float64
        Depth (Z, metres) at each pixel.

    Returns
    -------
    (k, 3) float64

    Raises
    ------
    ValueError
        When ``uv`` is not (k, 2) or ``depth_m`` not (k,).
    """
    uv = checks.pixels("uv", uv)
    z = checks.array("depth_m", depth_m, (len(uv),), "depths (one per pixel)")
    x = (uv[:, 0] - intr.cx) * z / intr.fx
    y = (uv[:, 1] - intr.cy) * z / intr.fy
    return np.stack([x, y, z], axis=1)


def organized_cloud(depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Organised point cloud of a depth image.

    Parameters
    ----------
    depth_m : (h, w) float
        Depth in metres; 0 (or NaN) where there is no reading.

    Returns
    -------
    (h, w, 3) float64
        Camera-frame points; NaN where there is no reading.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    z = np.where(depth > 0, depth, np.nan)
    return np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=-1)


def valid_points(depth_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points (k, 3) of the pixels with a depth reading."""
    cloud = organized_cloud(depth_m, intr)
    mask = np.isfinite(cloud[..., 2])
    return cloud[mask]


def downsample_depth(depth_m: np.ndarray, factor: int) -> np.ndarray:
    """Block median of the valid readings of a depth image (0 where a block has none).

    Parameters
    ----------
    depth_m : (h, w) float
        Depth in metres, 0 = no reading.
    factor : int
        Block size; ``h`` and ``w`` are cropped to multiples of it.

    Returns
    -------
    (h // factor, w // factor) float32
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    if factor == 1:
        return depth.astype(np.float32)
    h, w = depth.shape[0] // factor, depth.shape[1] // factor
    blocks = depth[: h * factor, : w * factor].reshape(h, factor, w, factor).transpose(0, 2, 1, 3).reshape(h, w, -1)
    blocks = np.where(blocks > 0, blocks, np.nan)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(blocks, axis=-1)
    return np.nan_to_num(med, nan=0.0).astype(np.float32)


def region_of_interest(uv: np.ndarray, width: int, height: int, margin_px: int) -> tuple[int, int, int, int]:
    """Pixel window ``(u0, v0, w, h)`` around pixel coordinates (k, 2), padded and clipped to the image."""
    uv = np.asarray(uv, dtype=np.float64)
    u0 = int(max(np.floor(uv[:, 0].min()) - margin_px, 0))
    v0 = int(max(np.floor(uv[:, 1].min()) - margin_px, 0))
    u1 = int(min(np.ceil(uv[:, 0].max()) + margin_px + 1, width))
    v1 = int(min(np.ceil(uv[:, 1].max()) + margin_px + 1, height))
    return u0, v0, u1 - u0, v1 - v0
