"""Depth-image likelihood: clipped sum of squared differences over the observed pixels."""

from __future__ import annotations

from dataclasses import dataclass, replace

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


def log_likelihood(
    rendered_m: np.ndarray, observed_m: np.ndarray, sigma_m: float, clip_m: float, pixel_weight: float = 1.0
) -> np.ndarray:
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


@dataclass(frozen=True)
class ObservedDepth:
    """An observed depth image prepared for scoring many renders against it.

    The pixels without a reading never count, so they are dropped once; :meth:`log_likelihood`
    then equals :func:`log_likelihood` (up to float32 rounding) at a fraction of its cost.

    Attributes
    ----------
    index : (k,) int64
        Flat indices of the pixels with a reading.
    values_m : (k,) float32
        Their observed depth, m.
    shape : (h, w)
    segments : (k,) int64 or None
        Each pixel's smooth surface segment (``pipeline/pose/surface_segments.py``), -1 for none;
        None: no segment accounting.
    segment_px : (s,) int64 or None
        Pixels per segment.
    background_m : (k,) float32 or None
        What the table alone renders at each pixel (m, 0: nothing), to tell the objects' silhouettes
        from the table's (:meth:`with_background`); None: every rendered pixel is an object's.
    """

    index: np.ndarray
    values_m: np.ndarray
    shape: tuple
    segments: np.ndarray | None = None
    segment_px: np.ndarray | None = None
    background_m: np.ndarray | None = None

    @classmethod
    def of(cls, observed_m: np.ndarray, segments: np.ndarray | None = None) -> ObservedDepth:
        """Prepare ``observed_m`` (h, w) float, m, 0 = no reading, with its segment labels
        ``segments`` (h, w) int (-1: none) when given."""
        flat = np.asarray(observed_m, dtype=np.float32).reshape(-1)
        index = np.flatnonzero(flat > 0)
        if segments is None or np.max(segments, initial=-1) < 0:
            return cls(index, flat[index], tuple(np.shape(observed_m)))
        if np.shape(segments) != np.shape(observed_m):
            raise ValueError(f"segments: expected shape {np.shape(observed_m)}, got {np.shape(segments)}")
        labels = np.asarray(segments, dtype=np.int64).reshape(-1)[index]
        sizes = np.bincount(labels[labels >= 0], minlength=int(labels.max()) + 1)
        return cls(index, flat[index], tuple(np.shape(observed_m)), labels, sizes)

    def with_background(self, table_m: np.ndarray) -> ObservedDepth:
        """This observation with the render of the table alone, (h, w) float m, 0 = nothing."""
        flat = np.asarray(table_m, dtype=np.float32).reshape(-1)[self.index]
        return replace(self, background_m=flat)

    def log_likelihood(
        self,
        rendered_m: np.ndarray,
        sigma_m: float,
        clip_m: float,
        pixel_weight: float = 1.0,
        occluder_clip_m: float | None = None,
        partial: PartialCover | None = None,
    ) -> float:
        """``-pixel_weight * SSD / (2 sigma^2)`` of a render (h, w) float, m, 0 = nothing there.

        With ``occluder_clip_m`` (< ``clip_m``), the robust pixel model of
        :func:`robust_differences`: a pixel observed nearer than the render costs at most
        ``occluder_clip_m``; None (or ``clip_m``) is the paper's clipped SSD. With ``partial``
        (and segments), the segment accounting of :func:`segment_penalty` is added to the SSD.
        """
        r = np.asarray(rendered_m, dtype=np.float32).reshape(-1)[self.index]
        if occluder_clip_m is None or occluder_clip_m >= clip_m:
            d = np.where(r > 0, r - self.values_m, np.float32(clip_m))
            d = np.minimum(np.abs(d), np.float32(clip_m))
        else:
            d = robust_differences(r, self.values_m, clip_m, occluder_clip_m)
        ssd = float(np.dot(d, d))
        if partial is not None and self.segments is not None and occluder_clip_m is not None:
            ssd += segment_penalty(
                r, self.values_m, self.segments, self.segment_px, occluder_clip_m, partial, self.background_m
            )
        return -pixel_weight * ssd / (2.0 * sigma_m * sigma_m)


@dataclass(frozen=True)
class PartialCover:
    """The segment accounting's constants (``LikelihoodConfig.partial_clip_m``, ``partial_share``,
    ``covered_tol_m``), m and shares."""

    clip_m: float
    share: float
    covered_tol_m: float


def segment_penalty(
    rendered_m: np.ndarray,
    observed_m: np.ndarray,
    segments: np.ndarray,
    segment_px: np.ndarray,
    occluder_clip_m: float,
    partial: PartialCover,
    background_m: np.ndarray | None = None,
) -> float:
    """What the pixels of partly covered segments cost beyond the robust pixel model (m^2).

    A segment's covered share ``c`` is the share of its pixels where a model is drawn, at most
    ``partial.covered_tol_m`` behind the reading, the table not counted (the silhouette's share of the segment: how well
    the model is aligned in depth is the pixel model's business). Its uncovered pixels (nothing
    drawn, or drawn farther behind: the robust model charges them as outliers) cost
    ``min(c / partial.share, 1) * (partial.clip_m^2 - occluder_clip_m^2)`` more each: nothing
    more for a segment no model covers (an unlisted object: the outlier rate), the full amount
    for one a model covers half of. A model is then worth placing only where its silhouette
    covers whole segments.

    Parameters
    ----------
    rendered_m, observed_m : (k,) float32
        Rendered (0 = nothing there) and observed depth of the compared pixels (m).
    segments : (k,) int64
        Each pixel's segment, -1 for none.
    segment_px : (s,) int64
        Pixels per segment.
    occluder_clip_m : float
        The robust model's outlier bound (m).
    partial : PartialCover
    background_m : (k,) float32, optional
        The table alone's render (0 = nothing): a pixel is an object's only where the render is
        nearer than that. None: every rendered pixel is an object's.

    Returns
    -------
    float (>= 0), m^2
    """
    labelled = segments >= 0
    drawn = rendered_m > 0
    if background_m is not None:
        drawn &= (background_m <= 0) | (rendered_m < background_m - 1e-4)
    covered = drawn & (rendered_m - observed_m <= partial.covered_tol_m)
    outlier = labelled & ~covered
    s = len(segment_px)
    share = np.bincount(segments[covered & labelled], minlength=s) / np.maximum(segment_px, 1)
    uncovered = np.bincount(segments[outlier], minlength=s)
    extra = max(partial.clip_m**2 - occluder_clip_m**2, 0.0)
    return float(extra * np.dot(np.minimum(share / partial.share, 1.0), uncovered))


def robust_differences(
    rendered_m: np.ndarray, observed_m: np.ndarray, clip_m: float, occluder_clip_m: float
) -> np.ndarray:
    """Per-pixel differences (m) of a pixel model with an explicit outlier term for occluders.

    A reading nearer the camera than the rendered scene (or where nothing is rendered) may
    belong to something the scene does not list (a distractor, an occluder, a hand): as in
    3DP3's mixture of a Gaussian and a uniform outlier term, its cost saturates early, at
    ``occluder_clip_m``. A reading farther than the render means the camera sees through where
    the scene puts matter: that saturates only at ``clip_m``. A listed object is therefore not
    worth moving onto an unlisted one: covering the unlisted one gains little, leaving its own
    place costs as much, and any part of it hanging in free space costs the full amount.

    Parameters
    ----------
    rendered_m, observed_m : (k,) float32
        Rendered (0 = nothing there) and observed depth of the compared pixels (m).
    clip_m, occluder_clip_m : float
        Saturation of rendered-nearer and of observed-nearer differences (m).

    Returns
    -------
    (k,) float32
        Absolute differences, saturated; their squares summed are the SSD.
    """
    occ = np.float32(occluder_clip_m)
    d = np.where(rendered_m > 0, rendered_m - observed_m, occ)
    return np.where(d > 0, np.minimum(d, occ), np.minimum(-d, np.float32(clip_m)))


def out_of_view_log_penalty(
    centres_cam: np.ndarray, radii_m: np.ndarray, intr, sigma_m: float, clip_m: float, pixel_weight: float = 1.0
) -> float:
    """Log-likelihood charge for objects outside the compared window.

    An object rendered outside the window would otherwise cost nothing; it is charged as if
    the part of its image outside the window disagreed by ``clip_m`` everywhere: its image is
    approximated by the square of side ``2 f r / z`` around its projected centre.

    Parameters
    ----------
    centres_cam : (m, 3) float64
        Object centres in the camera frame (m).
    radii_m : (m,) float64
        Object radii (half diagonals, m).
    intr : plausible.pipeline.geometry.camera.Intrinsics
        The window's intrinsics.

    Returns
    -------
    float (<= 0)
    """
    c = np.asarray(centres_cam, dtype=np.float64)
    z = np.maximum(c[:, 2], 1e-3)
    u = intr.fx * c[:, 0] / z + intr.cx
    v = intr.fy * c[:, 1] / z + intr.cy
    half = intr.fx * np.asarray(radii_m) / z
    side = 2.0 * half
    inside_u = np.clip(np.minimum(u + half, intr.width) - np.maximum(u - half, 0.0), 0.0, None)
    inside_v = np.clip(np.minimum(v + half, intr.height) - np.maximum(v - half, 0.0), 0.0, None)
    outside_px = side * side - inside_u * inside_v
    outside_px = np.where(c[:, 2] > 1e-3, outside_px, side * side)
    return float(-pixel_weight * np.sum(outside_px) * clip_m * clip_m / (2.0 * sigma_m * sigma_m))
