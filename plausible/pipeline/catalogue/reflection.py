"""Symmetry completion: fitting a mirror plane to a symmetry stroke and reflecting the object through it.

Plane fit. The paper fits the plane to the stroke's 3D points by SVD (normal = direction of
least variance). That is only defined when the stroke is curved in 3D. A stroke that is nearly
straight (second singular value below ``straight_ratio`` of the first; e.g. across a flat box
top, or along a cylinder's side) fixes only a line, and every plane of the pencil through that
line fits it. We break the tie with the surface: **a mirror plane contains the surface normal
wherever it cuts the surface** (the reflection fixes those points, so it fixes their normals).
The normal of the plane therefore minimises

    n^T (C / sigma_p^2 + N / sigma_n^2) n,   C = cov(stroke points),  N = mean(m m^T),

with ``m`` the surface normals at the stroke points. For a curved stroke C dominates and this
is the paper's SVD fit; for a straight one C is flat across the pencil and N picks the plane
that contains the line and the normals. Without normals, a straight stroke gets the plane
through its line that contains ``up`` (objects on a table mostly have vertical mirror planes),
or, if the line is itself vertical, the plane through it and the camera centre. A stroke
shorter than ``min_length_m`` (RMS extent) gives no plane (:class:`DegenerateStrokeError`).

Refinement (``refine``). A stroke fixes its plane only as well as its 3D points are placed,
and they lie where depth is poorest (across silhouettes). When the stroke's plane is plausible
(few reflections into free space), :func:`refine_symmetry_plane` moves it, within a few degrees
and millimetres, to where the mirror image of the observed points agrees best with the depth
(:func:`symmetry_cost`) while the stroke still lies on it.

Reflection. Each accepted plane reflects the current cloud (observed points and earlier
reflections), so two or three planes complete a box or a cylinder on all sides. A reflected
point that would lie in observed free space (in front of the depth the camera measured at its
pixel) cannot be on the object and is dropped; a plane that sends more than
``max_free_space_fraction`` of the points into free space is rejected as wrong.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.catalogue.config import ReflectionConfig
from plausible.pipeline.catalogue.free_space import in_free_space, observed_depth
from plausible.pipeline.geometry import camera, checks
from plausible.pipeline.geometry.voxel_grid import voxel_downsample


class DegenerateStrokeError(ValueError):
    """A symmetry stroke too short (or with too few 3D points) to define a plane."""


@dataclass(frozen=True)
class SymmetryPlane:
    """A mirror plane ``normal . x + d = 0`` in the camera frame.

    Attributes
    ----------
    normal : (3,) float64, unit
    d : float, m
    straight : bool
        The stroke was nearly straight; the normals (or ``up``) chose the plane.
    singular_ratio : float
        Second over first singular value of the stroke's centred points.
    rms_m : float
        RMS distance of the stroke's points to the plane.
    n_points : int
        Stroke points used in the final fit.
    """

    normal: np.ndarray
    d: float
    straight: bool
    singular_ratio: float
    rms_m: float
    n_points: int


def _smallest_eigvec(M: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(M)
    return v[:, 0]


def fit_symmetry_plane(
    points: np.ndarray,
    cfg: ReflectionConfig,
    surface_normals: np.ndarray | None = None,
    up: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> SymmetryPlane:
    """Mirror plane of a symmetry stroke (see the module docstring).

    Parameters
    ----------
    points : (k, 3) float64, m
        The stroke's 3D points (camera frame).
    cfg : ReflectionConfig
    surface_normals : (k, 3) or (j, 3) float64, optional
        Unit surface normals where the stroke crosses the surface (sign irrelevant): one per
        point (then weighted and trimmed with it) or any number; NaN rows are ignored.
    up : (3,) float64, optional
        Support-plane normal, used only for a straight stroke without normals.
    weights : (k,) float64, optional
        Confidence of each point (e.g. how squarely the camera sees the surface there: depth
        at grazing angles, near silhouettes, is poor); uniform when not given.

    Raises
    ------
    DegenerateStrokeError
    ValueError
        When an array has the wrong shape (``points`` not (k, 3), ...).
    """
    pts, wts, nn, per_point = _stroke_samples(points, surface_normals, weights)
    if len(pts) < 3:
        raise DegenerateStrokeError(f"symmetry stroke has {len(pts)} 3D points (need at least 3)")
    with_normals = nn is not None and len(nn) >= 3
    keep = np.ones(len(pts), bool)
    for _ in range(2):  # fit, trim outliers, refit
        normals = None if not with_normals else nn[keep] if per_point else nn
        n, c, w, ratio, straight = _weighted_fit(pts[keep], wts[keep], normals, per_point, up, cfg)
        d = float(-n @ c)
        r = np.abs(pts @ n + d)
        rms = float(np.sqrt(w @ r[keep] ** 2))
        new_keep = r <= max(cfg.trim_sigma * rms, 2.0 * cfg.point_sigma_m)
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    return SymmetryPlane(n, d, bool(straight), ratio, rms, int(keep.sum()))


def _stroke_samples(
    points: np.ndarray, surface_normals: np.ndarray | None, weights: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, bool]:
    """A stroke's finite points (k, 3) and positive weights (k,), its finite unit normals, and
    whether these are one per point (then kept with them) or any number.

    Raises
    ------
    ValueError
        When ``points`` is not (k, 3), ``weights`` not (k,) or ``surface_normals`` not (j, 3).
    """
    pts = checks.points("points", points)
    wts = np.ones(len(pts)) if weights is None else checks.array("weights", weights, (len(pts),), "weights")
    fin = np.isfinite(pts).all(axis=1) & np.isfinite(wts) & (wts > 0)
    nn, per_point = None, False
    if surface_normals is not None:
        nn = checks.points("surface_normals", surface_normals)
        per_point = len(nn) == len(pts)
        if per_point:
            fin &= np.isfinite(nn).all(axis=1)
            nn = nn[fin]
        else:
            nn = nn[np.isfinite(nn).all(axis=1)]
        nn = nn / np.linalg.norm(nn, axis=1, keepdims=True)
    return pts[fin], wts[fin], nn, per_point


def _weighted_fit(
    p: np.ndarray,
    weights: np.ndarray,
    normals: np.ndarray | None,
    per_point: bool,
    up: np.ndarray | None,
    cfg: ReflectionConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]:
    """One weighted fit of the module docstring's plane to points ``p`` (k, 3).

    Returns the unit normal (3,), the weighted centroid (3,) the plane passes through, the
    normalised weights (k,), the second-over-first singular value ratio and whether the stroke
    is straight. ``normals``: the surface normals to use (one per point when ``per_point``), or
    None. Raises :class:`DegenerateStrokeError` when the points span less than ``cfg.min_length_m``.
    """
    w = weights / weights.sum()
    c = w @ p
    q = p - c
    _, s, vt = np.linalg.svd(q * np.sqrt(w)[:, None], full_matrices=False)
    if s[0] < cfg.min_length_m:
        raise DegenerateStrokeError(
            f"symmetry stroke spans {s[0] * 1000:.1f} mm RMS < {cfg.min_length_m * 1000:.1f} mm"
        )
    ratio = float(s[1] / s[0]) if s[0] > 0 else 0.0
    straight = ratio < cfg.straight_ratio
    if normals is not None:
        M = (q * w[:, None]).T @ q / cfg.point_sigma_m**2
        if per_point:
            M = M + (normals * w[:, None]).T @ normals / cfg.normal_sigma**2
        else:
            M = M + normals.T @ normals / len(normals) / cfg.normal_sigma**2
        return _smallest_eigvec(M), c, w, ratio, straight
    if not straight:
        return vt[2], c, w, ratio, straight
    t = vt[0]
    u = np.asarray(up, np.float64) if up is not None else np.array([0.0, -1.0, 0.0])
    n = np.cross(t, u)
    if np.linalg.norm(n) < 0.2:  # vertical line: plane through it and the camera centre
        n = np.cross(t, c)
    return n / np.linalg.norm(n), c, w, ratio, straight


def reflect(points: np.ndarray, normal: np.ndarray, d: float) -> np.ndarray:
    """Mirror images of points through the plane ``n . x + d = 0`` (|n| = 1).

    Parameters
    ----------
    points : (k, 3) float64, m

    Returns
    -------
    (k, 3) float64
    """
    p = np.asarray(points, np.float64)
    n = np.asarray(normal, np.float64)
    return p - 2.0 * (p @ n + d)[:, None] * n


@dataclass(frozen=True)
class ReflectionStats:
    """What one plane did: fraction of reflections in free space, points added, accepted."""

    free_space_fraction: float
    added: int
    accepted: bool


def reflect_into_free_space(
    points: np.ndarray, plane: SymmetryPlane, depth_m: np.ndarray, intr: camera.Intrinsics, cfg: ReflectionConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The points' mirror images through ``plane`` (k, 3) and which of them (k,) bool lie in
    observed free space (more than ``cfg.free_space_margin_m`` in front of the depth)."""
    refl = reflect(points, plane.normal, plane.d)
    return refl, in_free_space(refl, depth_m, intr, cfg.free_space_margin_m)


def complete_by_symmetry(
    points: np.ndarray,
    planes: list[SymmetryPlane],
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    cfg: ReflectionConfig,
) -> tuple[np.ndarray, np.ndarray, list[ReflectionStats]]:
    """Reflect the cloud through each plane in turn, keeping what is consistent with the depth.

    Parameters
    ----------
    points : (k, 3) float64, m
        The observed segment (camera frame).
    planes : list of SymmetryPlane
    depth_m : (h, w) float, m
        The observed depth (for the free-space test).
    intr : Intrinsics
    cfg : ReflectionConfig

    Returns
    -------
    points : (n, 3) float64, m
        Observed and reflected points, voxel-downsampled (``cfg.voxel_m``).
    source : (n,) int64
        0 for observed points, ``i + 1`` for points first added by plane ``i``.
    stats : list of ReflectionStats, one per plane
    """
    cur = checks.points("points", points)
    cur, src = voxel_downsample(cur, cfg.voxel_m, np.zeros(len(cur), np.int64))
    stats = []
    for i, pl in enumerate(planes):
        refl, bad = reflect_into_free_space(cur, pl, depth_m, intr, cfg)
        frac = float(bad.mean()) if len(bad) else 1.0
        if frac > cfg.max_free_space_fraction:
            stats.append(ReflectionStats(frac, 0, False))
            continue
        n_before = len(cur)
        cur = np.concatenate([cur, refl[~bad]])
        src = np.concatenate([src, np.full(int((~bad).sum()), i + 1, np.int64)])
        cur, src = voxel_downsample(cur, cfg.voxel_m, src)
        stats.append(ReflectionStats(frac, int(max(0, len(cur) - n_before)), True))
    return cur, src, stats


def symmetry_cost(
    points: np.ndarray,
    normal: np.ndarray,
    d: float,
    tree,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    tau_m: float,
    band_m: float,
    hidden_cost: float,
) -> float:
    """Mean disagreement (0..1) of a cloud's mirror image with what the camera saw.

    Each reflected point that the camera would see (in front of, or within ``band_m`` behind,
    the depth measured at its pixel) should land on the observed surface: it costs its
    distance to the nearest observed point, squared and truncated at ``tau_m`` (a reflection
    into free space costs the most). A reflection hidden behind the observed surface, or over a
    pixel without a reading, cannot be checked and costs ``hidden_cost``.

    Parameters
    ----------
    points : (k, 3) float64, m
        Observed points to reflect.
    normal, d : (3,) float64, float (m)
        The plane ``normal . x + d = 0``.
    tree : scipy.spatial.cKDTree
        Over the observed points.
    depth_m : (h, w) float, m, 0 = no reading
    intr : Intrinsics
    tau_m, band_m : float, m
    hidden_cost : float
        In units of the truncated cost (1 = a reflection into free space).
    """
    r = reflect(points, normal, d)
    cost = np.full(len(r), float(hidden_cost))
    z_obs = observed_depth(r, depth_m, intr)
    j = np.flatnonzero((z_obs > 0) & (r[:, 2] <= z_obs + band_m))
    if len(j):
        dist = tree.query(r[j], distance_upper_bound=tau_m)[0]
        cost[j] = np.minimum(dist / tau_m, 1.0) ** 2
    return float(cost.mean())


def refine_symmetry_plane(
    plane: SymmetryPlane,
    points: np.ndarray,
    stroke_points: np.ndarray,
    depth_m: np.ndarray,
    intr: camera.Intrinsics,
    cfg: ReflectionConfig,
    max_points: int = 1500,
) -> SymmetryPlane:
    """The plane near a stroke's fit whose mirror image of the observed points agrees best with the depth.

    A stroke fixes its plane only as well as the stroke's 3D points are placed, and these lie
    on the surface where depth is poorest (across silhouettes, where the visible surface turns
    away and lies in front of the true contour). The observed cloud itself says more: through
    the true plane, what the camera sees of the object maps onto what it sees (a box's top onto
    itself, a cylinder's cap onto its far half) or behind it, never into free space. The plane
    is turned by at most ``refine_max_tilt_deg`` about the stroke's centre and shifted by at
    most ``refine_max_shift_m`` along its normal, from the stroke's fit, to
    minimise :func:`symmetry_cost` plus the stroke's own misfit (stroke points should lie on the
    plane, to within ``2 point_sigma``), by Nelder-Mead from the stroke's fit; the stroke's fit
    is kept when nothing does better.

    Parameters
    ----------
    plane : SymmetryPlane
        The stroke's fit.
    points : (k, 3) float64, m
        The observed segment.
    stroke_points : (s, 3) float64, m
    depth_m : (h, w) float, m
    intr : Intrinsics
    cfg : ReflectionConfig
    max_points : int
        The cost is evaluated on at most this many of ``points`` (every j-th).
    """
    from scipy.spatial import cKDTree

    pts = checks.points("points", points)
    if len(pts) < 10:
        return plane
    sub = pts[:: -(-len(pts) // max_points)]
    sp = checks.points("stroke_points", stroke_points)
    # The plane turns about the stroke's centre (on the plane), and shifts along its normal.
    unpack = _turned_plane(plane, sp.mean(axis=0) if len(sp) else pts.mean(axis=0))
    t_max = np.tan(np.radians(cfg.refine_max_tilt_deg))
    objective = _refinement_objective(unpack, sub, cKDTree(pts), sp, depth_m, intr, cfg, t_max)
    f0 = objective(np.zeros(3))
    res = _nelder_mead(objective, t_max, cfg.refine_max_shift_m)
    if res.fun >= f0:
        return plane
    n, d = unpack(res.x)
    r = np.abs(sp @ n + d) if len(sp) else np.zeros(0)
    rms = float(np.sqrt(np.mean(r**2))) if len(r) else plane.rms_m
    return SymmetryPlane(n, d, plane.straight, plane.singular_ratio, rms, plane.n_points)


def _turned_plane(plane: SymmetryPlane, centre: np.ndarray):
    """The planes near ``plane`` by three parameters: ``unpack(x)`` is the plane's normal tilted by
    ``x[0], x[1]`` (tangents of the tilt along two directions on it) about the point of the plane
    nearest ``centre`` (3,), shifted by ``x[2]`` (m) along its normal, as ``(normal (3,), d)``."""
    n0 = np.asarray(plane.normal, np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n0, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n0, e1)
    pivot = centre - (centre @ n0 + plane.d) * n0

    def unpack(x):
        n = n0 + x[0] * e1 + x[1] * e2
        n = n / np.linalg.norm(n)
        return n, float(-(n @ (pivot + x[2] * n0)))

    return unpack


def _refinement_objective(unpack, sub, tree, sp, depth_m, intr, cfg: ReflectionConfig, t_max: float):
    """The cost the refinement minimises over ``x`` (see :func:`_turned_plane`): the
    :func:`symmetry_cost` of the points ``sub`` (observed points, ``tree`` over all of them)
    through the plane, plus the stroke points' ``sp`` squared misfit in units of
    ``2 point_sigma`` (capped at 25), weighted; 1e3 beyond the tilt bound ``t_max``."""
    sigma = 2.0 * cfg.point_sigma_m

    def objective(x):
        if np.hypot(x[0], x[1]) > t_max:  # the tilt is bounded by its size, in any direction
            return 1e3
        n, d = unpack(x)
        stroke = float(np.mean(((sp @ n + d) / sigma) ** 2)) if len(sp) else 0.0
        return symmetry_cost(
            sub, n, d, tree, depth_m, intr, cfg.refine_tau_m, cfg.free_space_margin_m, cfg.refine_hidden_cost
        ) + cfg.refine_stroke_weight * min(stroke, 25.0)

    return objective


def _nelder_mead(objective, t_max: float, max_shift_m: float):
    """scipy's bounded Nelder-Mead from ``x = 0`` over tilts within ``t_max`` and shifts within
    ``max_shift_m``, from a simplex of 30 % of each bound (at most 150 evaluations)."""
    from scipy.optimize import minimize

    x0 = np.zeros(3)
    bounds = [(-t_max, t_max), (-t_max, t_max), (-max_shift_m, max_shift_m)]
    simplex = np.array([x0, [0.3 * t_max, 0, 0], [0, 0.3 * t_max, 0], [0, 0, 0.3 * max_shift_m]])
    return minimize(
        objective,
        x0,
        method="Nelder-Mead",
        bounds=bounds,
        options={"initial_simplex": simplex, "xatol": 1e-4, "fatol": 1e-5, "maxfev": 150},
    )
