"""Bodies of revolution completed about their axis, found from the visible surface.

A can, a bottle, a ball or a mug's body shows the camera less than half of its round side; the
mirror planes of its symmetry strokes see at most a few degrees of it reflected where it should
be. If the visible points lie on circles about one axis, one circle per height along the axis,
the hidden side is the rest of those circles. The axis is looked for standing (along the support
plane's normal) and lying (along the points' longest direction in the plane), the circles'
centre by a robust least-squares fit (:func:`fit_revolution`); a fit is accepted when the points
sit on their circles within the sensor's noise, cover enough of an arc, and face the camera
(:func:`accept`). Points far off their circle (a mug's handle) are outliers of the fit and stay
in the cloud as observed; only the round body is completed (:func:`revolve`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from plausible.pipeline.geometry import checks


@dataclass(frozen=True)
class RevolutionFit:
    """Circles about one axis that the visible points lie on (camera frame, m).

    Attributes
    ----------
    axis : (3,) float64
        Unit direction of the axis.
    origin : (3,) float64
        The axis' point at height 0.
    heights : (b,) float64, m
        Height of each circle along ``axis`` from ``origin`` (bin centres).
    radii : (b,) float64, m
        Radius of each circle.
    rms_m : float
        RMS distance of the inliers from the profile (the circles' radii interpolated between the slices).
    inlier_share : float
        Share of the side points on the outer side (normals away from the axis) within three RMS (and
        5 mm) of their circle.
    arc_rad : float
        Angle about the axis that the inliers cover.
    facing : bool
        Whether the camera is outside the circles and the points lie on its side of the axis.
    """

    axis: np.ndarray
    origin: np.ndarray
    heights: np.ndarray
    radii: np.ndarray
    rms_m: float
    inlier_share: float
    arc_rad: float
    facing: bool

    @property
    def mean_radius_m(self) -> float:
        """The circles' mean radius (m)."""
        return float(np.mean(self.radii))


def _basis(axis: np.ndarray) -> np.ndarray:
    """(2, 3) two unit vectors perpendicular to ``axis`` and to each other."""
    a = axis / np.linalg.norm(axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, ref)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(a, e1)])


def _bin_radii(q: np.ndarray, centre: np.ndarray, bins: np.ndarray, n_bins: int) -> np.ndarray:
    """(n_bins,) mean distance from ``centre`` of the 2D points ``q`` (k, 2) in each bin (0 where empty)."""
    d = np.linalg.norm(q - centre, axis=1)
    total = np.bincount(bins, weights=d, minlength=n_bins)
    count = np.bincount(bins, minlength=n_bins)
    return total / np.maximum(count, 1)


def _kasa(q: np.ndarray) -> np.ndarray:
    """(2,) centre of the algebraic least-squares circle through the 2D points ``q`` (k, 2)."""
    A = np.column_stack([2.0 * q, np.ones(len(q))])
    sol, *_ = np.linalg.lstsq(A, (q**2).sum(axis=1), rcond=None)
    return sol[:2]


def fit_revolution(
    points_cam: np.ndarray,
    axis: np.ndarray,
    bin_m: float,
    noise_m: float,
    normals_cam: np.ndarray | None = None,
    max_cap_cos: float = 0.8,
) -> RevolutionFit | None:
    """The circles about an axis of direction ``axis`` that best carry ``points_cam``.

    The axis' position (2 numbers in the plane perpendicular to it) is fitted with a soft-L1 loss
    of scale ``noise_m``, each height bin (``bin_m`` thick) having its own radius, then refitted on
    the inliers (within three RMS, and 5 mm). With ``normals_cam``, only the round side is fitted:
    points whose normal is within ``acos(max_cap_cos)`` of the axis (a flat cap) are left out, and
    after the first fit so are the points whose normal faces the axis (a cup's inner wall).

    Parameters
    ----------
    points_cam : (k, 3) float64, m
        The object's observed points (camera frame).
    axis : (3,) float64
        Direction of the axis (camera frame).
    bin_m, noise_m : float, m
    normals_cam : (k, 3) float64, optional
        Unit normals of the points, facing the camera.
    max_cap_cos : float

    Returns
    -------
    RevolutionFit, or None with fewer than 30 side points or a degenerate fit.
    """
    p = checks.points("points_cam", points_cam)
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    side = np.ones(len(p), bool) if normals_cam is None else np.abs(normals_cam @ a) < max_cap_cos
    p = p[side]
    nrm = None if normals_cam is None else normals_cam[side]
    if len(p) < 30:
        return None
    E = _basis(a)
    h, q = p @ a, p @ E.T
    h0 = float(h.min())
    bins = np.floor((h - h0) / bin_m).astype(np.int64)
    n_bins = int(bins.max()) + 1
    fitted = _fit_centre(q, bins, n_bins, noise_m, None if nrm is None else nrm @ E.T)
    if fitted is None:
        return None
    centre, keep, outer = fitted
    counts = np.bincount(bins[keep], minlength=n_bins)
    radii = _bin_radii(q[keep], centre, bins[keep], n_bins)
    full = counts >= 5
    if not full.any():
        return None
    heights = h0 + (np.flatnonzero(full) + 0.5) * bin_m
    # the residuals about the profile interpolated between the slices (a cone's taper is no misfit)
    profile = np.interp(h[keep], heights, radii[full])
    rms = float(np.sqrt(np.mean((np.linalg.norm(q[keep] - centre, axis=1) - profile) ** 2)))
    ang = np.arctan2(*(q[keep] - centre).T[::-1])
    return RevolutionFit(
        axis=a,
        origin=centre @ E,
        heights=heights,
        radii=radii[full],
        rms_m=rms,
        inlier_share=float(keep.sum() / max(outer.sum(), 1)),
        arc_rad=_arc(ang),
        facing=_faces_camera(radii[full].mean(), -centre),
    )


def _fit_centre(q: np.ndarray, bins: np.ndarray, n_bins: int, noise_m: float, normals_2d: np.ndarray | None):
    """The circles' centre (2,) fitted to the 2D points ``q`` (k, 2) in their height ``bins``, three rounds
    of a soft-L1 fit on the inliers of the last; with ``normals_2d`` (k, 2) the outer side only after the
    first. Returns ``(centre, inliers (k,) bool, outer side (k,) bool)``, or None with fewer than 30 inliers."""
    keep = np.ones(len(q), bool)
    outer = np.ones(len(q), bool)
    centre = _kasa(q)
    for it in range(3):
        qk, bk = q[keep], bins[keep]

        def residual(c, qk=qk, bk=bk):
            return np.linalg.norm(qk - c, axis=1) - _bin_radii(qk, c, bk, n_bins)[bk]

        centre = least_squares(residual, centre, loss="soft_l1", f_scale=noise_m).x
        radial = q - centre
        res = np.abs(np.linalg.norm(radial, axis=1) - _bin_radii(q[keep], centre, bins[keep], n_bins)[bins])
        rms = float(np.sqrt(np.mean(res[keep] ** 2)))
        keep = res < min(max(3.0 * rms, noise_m), 0.005)
        if normals_2d is not None and it == 0:  # the outer side only: normals point away from the axis
            outer = np.einsum("ij,ij->i", normals_2d, radial) >= 0.0
        keep &= outer
        if keep.sum() < 30:
            return None
    return centre, keep, outer


def _arc(angles: np.ndarray, step_rad: float = np.deg2rad(10.0)) -> float:
    """The angle covered by ``angles`` (rad): occupied bins of ``step_rad``."""
    n = int(round(2 * np.pi / step_rad))
    idx = np.floor((angles + np.pi) / (2 * np.pi) * n).astype(np.int64) % n
    return float(len(np.unique(idx)) * step_rad)


def _faces_camera(radius: float, to_camera: np.ndarray) -> bool:
    """The camera (at ``centre + to_camera`` in the axis' plane) is well outside the circles."""
    return bool(np.linalg.norm(to_camera) > 1.5 * radius)


def accept(
    fit: RevolutionFit | None,
    max_rms: float,
    max_rms_ratio: float,
    min_inliers: float,
    min_arc_rad: float,
    noise_m: float,
    max_radius_m: float,
):
    """Whether a fit shows a body of revolution: its inliers within ``max_rms`` (m) of their profile and
    within ``max_rms_ratio`` of its mean radius (or ``noise_m``, the depth noise where the object is, for
    thin ones), at least ``min_inliers`` of the side points, over an arc of at least ``min_arc_rad``, the
    circles no wider than ``max_radius_m`` and the camera outside them."""
    if fit is None:
        return False
    return (
        fit.facing
        and fit.mean_radius_m <= max_radius_m
        and fit.rms_m <= max_rms
        and fit.rms_m <= max(max_rms_ratio * fit.mean_radius_m, noise_m)
        and fit.inlier_share >= min_inliers
        and fit.arc_rad >= min_arc_rad
    )


def extend_to(fit: RevolutionFit, height_m: float, bin_m: float) -> RevolutionFit:
    """``fit`` with circles added down (or up) to ``height_m`` along its axis, one per ``bin_m``: the profile
    hidden between the lowest slice seen and the table (a ball's underside, a can's foot), from a
    quadratic in the height fitted to the squared radii of the slices seen (a cylinder's is constant,
    a cone's and a ball's exactly quadratic), clipped to 1.2 times the widest slice; a circle whose
    squared radius comes out negative closes the profile."""
    lo = fit.heights.min()
    if len(fit.heights) < 3 or not np.isfinite(height_m) or abs(lo - height_m) < bin_m:
        return fit
    c = np.polyfit(fit.heights, fit.radii**2, 2 if len(fit.heights) >= 6 else 0)
    step = -bin_m if height_m < lo else bin_m
    new_h = np.arange(lo + step, height_m, step)
    r2 = np.polyval(c, new_h)
    ok = np.cumprod(r2 > 0).astype(bool)
    new_r = np.minimum(np.sqrt(np.maximum(r2[ok], 0.0)), 1.2 * fit.radii.max())
    from dataclasses import replace

    return replace(fit, heights=np.concatenate([new_h[ok], fit.heights]), radii=np.concatenate([new_r, fit.radii]))


def end_disc(fit: RevolutionFit, spacing_m: float, top: bool, height_m: float | None = None) -> np.ndarray:
    """(c, 3) float64, m, camera frame: points ``spacing_m`` apart on the disc that closes the profile at its
    highest (``top``) or lowest circle (a can's lid or bottom), at that circle's height or ``height_m``
    (a standing body's bottom on the table). The caller drops what the camera sees through (a cup's opening)."""
    E = _basis(fit.axis)
    k = int(np.argmax(fit.heights) if top else np.argmin(fit.heights))
    r = fit.radii[k]
    h = fit.heights[k] if height_m is None else height_m
    g = np.arange(-r, r + spacing_m, spacing_m)
    u, v = np.meshgrid(g, g)
    inside = u**2 + v**2 < r**2
    return fit.origin + h * fit.axis + u[inside, None] * E[0] + v[inside, None] * E[1]


def height_at_plane(fit: RevolutionFit, plane: tuple[np.ndarray, float]) -> float:
    """The height along ``fit``'s axis (m, as ``fit.heights``) where the axis meets ``plane`` (``n . x + d = 0``);
    NaN for an axis within 60 deg of parallel to the plane."""
    n, d = np.asarray(plane[0], np.float64), float(plane[1])
    c = float(n @ fit.axis)
    return float(-(d + n @ fit.origin) / c) if abs(c) > 0.5 else float("nan")


def inside(fit: RevolutionFit, points_cam: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """(k,) bool: points (k, 3) m (camera frame) inside the solid of revolution: between its lowest and highest
    circles (half a slice beyond), no farther from the axis than the profile there (plus ``margin_m``)."""
    p = checks.points("points_cam", points_cam)
    rel = p - fit.origin
    h = rel @ fit.axis
    r = np.linalg.norm(rel - np.outer(h, fit.axis), axis=1)
    order = np.argsort(fit.heights)
    hs, rs = fit.heights[order], fit.radii[order]
    half = 0.5 * float(np.median(np.diff(hs))) if len(hs) > 1 else 0.0
    within = (h >= hs[0] - half - margin_m) & (h <= hs[-1] + half + margin_m)
    return within & (r <= np.interp(h, hs, rs) + margin_m)


def revolve(fit: RevolutionFit, spacing_m: float) -> np.ndarray:
    """(r, 3) float64, m, camera frame: points on every circle of ``fit``, ``spacing_m`` apart."""
    E = _basis(fit.axis)
    out = []
    for h, r in zip(fit.heights, fit.radii):
        n = max(8, int(np.ceil(2 * np.pi * r / spacing_m)))
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        ring = r * (np.cos(t)[:, None] * E[0] + np.sin(t)[:, None] * E[1])
        out.append(fit.origin + h * fit.axis + ring)
    return np.concatenate(out) if out else np.zeros((0, 3))


def candidate_axes(points_cam: np.ndarray, up: np.ndarray) -> list[np.ndarray]:
    """Directions an object's axis may have (camera frame): standing, along the support plane's normal ``up``;
    lying, along the points' longest direction in the plane."""
    p = checks.points("points_cam", points_cam)
    n = np.asarray(up, np.float64) / np.linalg.norm(up)
    flat = p - np.outer(p @ n, n)
    flat = flat - flat.mean(axis=0)
    _, _, vt = np.linalg.svd(flat, full_matrices=False)
    lying = vt[0] - (vt[0] @ n) * n
    return [n, lying / np.linalg.norm(lying)]


def accepted_fits(
    points_cam: np.ndarray, up: np.ndarray, bin_m: float, noise_m: float, accept_kw: dict, normals_cam=None
) -> list:
    """The accepted fits of :func:`candidate_axes`, smallest RMS relative to the radius first.

    ``noise_m`` is the depth noise at 1 m; it grows with the square of the points' mean depth.
    ``accept_kw``: :func:`accept`'s thresholds but ``noise_m``."""
    fits = [fit_revolution(points_cam, a, bin_m, noise_m, normals_cam) for a in candidate_axes(points_cam, up)]
    z = float(np.mean(np.asarray(points_cam)[:, 2]))
    accept_kw = {**accept_kw, "noise_m": noise_m * z**2}
    return sorted([f for f in fits if accept(f, **accept_kw)], key=lambda f: f.rms_m / f.mean_radius_m)
