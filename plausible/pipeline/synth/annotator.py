"""A simulated annotator: strokes a person with a pen would draw over an object in an image.

Given the object's visible mask (and, for symmetry strokes, its true 3D surface points and
mirror planes), it draws: an outline near (not on) the silhouette, with a smooth wobble and
jitter, starting anywhere and overshooting a little; one or two scribbles over the surface;
and, for objects with mirror planes, strokes along the image of the planes that face the
camera most, running a little past the object's edges. Points come at irregular spacing, as
from a tablet. All randomness comes from the ``rng`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class AnnotatorConfig:
    """How the simulated person draws (pixels unless stated)."""

    max_strokes: int = 6  # strokes per object, all kinds together
    outline_offset_px: tuple = (-2.5, 4.0)  # mean distance outside the silhouette (negative: inside)
    outline_wobble_px: float = 2.0  # amplitude of the slow wobble about that distance
    outline_overshoot: tuple = (1.0, 1.12)  # turns of the outline
    outline_inside_share: float = 0.0  # probability that the outline's offset is drawn inside the silhouette
    #                                    (|offset| then at most ``max_inside_radius`` of the object's radius)
    max_inside_radius: float = 0.3
    outline_gap_share: float = 0.0  # probability that the pen is lifted once: the outline in two strokes with
    #                                 a gap of ``outline_gap_turn`` of a turn between them
    outline_gap_turn: tuple = (0.05, 0.15)
    jitter_px: float = 0.6  # hand tremor, per point
    spacing_px: tuple = (2.0, 5.0)  # distance between consecutive device samples
    scribbles: tuple = (1, 2)  # how many scribbles (inclusive range)
    scribble_waypoints: tuple = (3, 5)
    max_symmetry: int = 3  # symmetry strokes at most
    min_facing: float = 0.2  # |plane normal . line of sight| below this: the plane is not drawn
    symmetry_overshoot_px: tuple = (0.0, 5.0)  # run past the object's edge by up to this
    min_inside: float = 0.08  # a plane whose curve runs closer to the silhouette than this share of the
    #                           object's radius (median over the curve) is not drawn: it hugs the outline
    symmetry_wobble_px: float = 1.0
    symmetry_offset_px: tuple = (0.0, 0.0)  # the whole symmetry stroke drawn beside the plane's curve by this
    min_symmetry_extent: float = 0.3  # a plane's visible curve shorter than this share of the object: skipped
    plane_tolerance_m: float = 0.0015  # surface points this close to a plane draw its curve


# A careless annotator (other people's strokes): the outline 5-15 px off the silhouette (a quarter of the
# time inside it), a wider wobble, the pen lifted once in half the outlines, overshooting up to a third
# of a turn; symmetry strokes 1-4 px beside the plane, wobbling more.
SLOPPY = AnnotatorConfig(
    outline_offset_px=(5.0, 15.0),
    outline_wobble_px=3.0,
    outline_overshoot=(1.0, 1.3),
    outline_inside_share=0.25,
    outline_gap_share=0.5,
    jitter_px=0.9,
    symmetry_wobble_px=2.0,
    symmetry_offset_px=(1.0, 4.0),
    symmetry_overshoot_px=(0.0, 10.0),
)


def _device_resample(curve: np.ndarray, rng: np.random.Generator, spacing: tuple) -> np.ndarray:
    """Resample a dense polyline at irregular arc-length steps (a pen tablet's samples)."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return curve[:1].copy()
    steps = rng.uniform(spacing[0], spacing[1], size=int(s[-1] / spacing[0]) + 2)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    t = t[t <= s[-1]]
    return np.stack([np.interp(t, s, curve[:, 0]), np.interp(t, s, curve[:, 1])], axis=1)


def _smooth_noise(
    n: int, rng: np.random.Generator, amplitude: float, periods: int = 3, closed: bool = True
) -> np.ndarray:
    """(n,) smooth random function: a few random sinusoids."""
    x = np.linspace(0.0, 2 * np.pi, n, endpoint=not closed)
    out = np.zeros(n)
    for k in range(1, periods + 1):
        out += rng.normal(0, 1) / k * np.sin(k * x + rng.uniform(0, 2 * np.pi))
    return amplitude * out / max(np.abs(out).max(), 1e-9)


def outline_strokes(mask: np.ndarray, rng: np.random.Generator, cfg: AnnotatorConfig) -> list[np.ndarray]:
    """An outline traced around the mask's silhouette: one stroke, or two when the pen is lifted once
    (``outline_gap_share``) and leaves a gap.

    Parameters
    ----------
    mask : (h, w) bool
        The object's visible pixels.

    Returns
    -------
    list of (k, 2) float64, px: ``(u, v)`` in drawing order.
    """
    vs, us = np.nonzero(mask)
    c = np.array([us.mean(), vs.mean()])
    edge = mask & ~ndimage.binary_erosion(mask)
    ev, eu = np.nonzero(edge)
    ang = np.arctan2(ev - c[1], eu - c[0])
    rad = np.hypot(eu - c[0], ev - c[1]) + 0.5
    nb = 256
    b = ((ang + np.pi) / (2 * np.pi) * nb).astype(int) % nb
    r = np.full(nb, np.nan)
    np.fmax.at(r, b, rad)
    ok = np.isfinite(r)
    centers = (np.arange(nb) + 0.5) / nb * 2 * np.pi - np.pi
    r = np.interp(centers, centers[ok], r[ok], period=2 * np.pi)
    r = ndimage.uniform_filter1d(r, 3, mode="wrap")
    turns = rng.uniform(*cfg.outline_overshoot)
    n = int(2000 * turns)
    theta0 = rng.uniform(-np.pi, np.pi)
    direction = rng.choice([-1.0, 1.0])
    theta = theta0 + direction * np.linspace(0.0, 2 * np.pi * turns, n)
    rr = np.interp(np.mod(theta + np.pi, 2 * np.pi) - np.pi, centers, r, period=2 * np.pi)
    bias = rng.uniform(*cfg.outline_offset_px)
    if cfg.outline_inside_share > 0 and rng.random() < cfg.outline_inside_share:
        bias = -min(abs(bias), cfg.max_inside_radius * float(np.sqrt(mask.sum() / np.pi)))
    rr = np.maximum(rr + bias + _smooth_noise(n, rng, cfg.outline_wobble_px), 1.0)
    curve = c + rr[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    pieces = [curve]
    if cfg.outline_gap_share > 0 and rng.random() < cfg.outline_gap_share:
        gap = int(n / turns * rng.uniform(*cfg.outline_gap_turn))
        at = int(rng.integers(n // 5, max(n // 5 + 1, 4 * n // 5 - gap)))
        pieces = [curve[:at], curve[at + gap :]]
    out = []
    for piece in pieces:
        if len(piece) >= 2:
            pts = _device_resample(piece, rng, cfg.spacing_px)
            out.append(pts + rng.normal(0.0, cfg.jitter_px, pts.shape))
    return out


def _catmull_rom(p: np.ndarray, per_segment: int = 40) -> np.ndarray:
    p = np.concatenate([p[:1], p, p[-1:]])
    out = []
    t = np.linspace(0, 1, per_segment, endpoint=False)[:, None]
    for i in range(1, len(p) - 2):
        p0, p1, p2, p3 = p[i - 1], p[i], p[i + 1], p[i + 2]
        out.append(
            0.5
            * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3)
        )
    out.append(p[-2:-1])
    return np.concatenate(out)


def scribble_stroke(mask: np.ndarray, rng: np.random.Generator, cfg: AnnotatorConfig) -> np.ndarray:
    """A smooth scribble through a few points well inside the mask.

    Returns
    -------
    (k, 2) float64, px
    """
    area = int(mask.sum())
    erode = max(2, int(0.25 * np.sqrt(area / np.pi)))
    inner = ndimage.binary_erosion(mask, iterations=erode)
    if inner.sum() < 3:
        inner = mask
    vs, us = np.nonzero(inner)
    k = int(rng.integers(cfg.scribble_waypoints[0], cfg.scribble_waypoints[1] + 1))
    pick = rng.choice(len(us), size=min(k, len(us)), replace=False)
    way = np.stack([us[pick], vs[pick]], axis=1).astype(np.float64)
    # Visit the waypoints greedily, nearest next, from a random one.
    order = [0]
    left = list(range(1, len(way)))
    while left:
        j = min(left, key=lambda i: np.linalg.norm(way[i] - way[order[-1]]))
        order.append(j)
        left.remove(j)
    curve = _catmull_rom(way[order])
    pts = _device_resample(curve, rng, cfg.spacing_px)
    return pts + rng.normal(0.0, cfg.jitter_px, pts.shape)


def plane_curve(
    points_cam: np.ndarray,
    mask: np.ndarray,
    normal: np.ndarray,
    d: float,
    tolerance_m: float,
    centre_cam: np.ndarray,
    bin_deg: float = 3.0,
) -> np.ndarray:
    """The image of a plane's intersection with the visible surface, as an ordered polyline.

    The intersection is a loop around the object's section; its visible part is ordered by
    the angle about ``centre_cam`` (projected onto the plane), starting after the widest gap.

    Parameters
    ----------
    points_cam : (h, w, 3) float64, m
        True (noise-free) surface points per pixel.
    mask : (h, w) bool
        The object's visible pixels.
    normal, d : (3,) float64, float
        The plane in the camera frame.
    tolerance_m : float
    centre_cam : (3,) float64, m
        A point inside the object (e.g. its bounding-box centre).
    bin_deg : float
        Angular bin of the ordering; each bin gives its median pixel.

    Returns
    -------
    (k, 2) float64, px; empty when the plane misses the visible surface.
    """
    n = np.asarray(normal, np.float64)
    with np.errstate(invalid="ignore"):
        near = mask & (np.abs(points_cam @ n + d) < tolerance_m)
    vs, us = np.nonzero(near)
    if len(us) < 5:
        return np.zeros((0, 2))
    uv = np.stack([us, vs], axis=1).astype(np.float64)
    p = points_cam[vs, us]
    c = np.asarray(centre_cam, np.float64)
    c = c - (c @ n + d) * n
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    ang = np.degrees(np.arctan2((p - c) @ e2, (p - c) @ e1))
    order = np.sort(ang)
    gaps = np.diff(np.concatenate([order, order[:1] + 360.0]))
    start = order[(int(np.argmax(gaps)) + 1) % len(order)]
    rel = np.mod(ang - start, 360.0)
    bins = np.floor(rel / bin_deg).astype(int)
    out = [np.median(uv[bins == b], axis=0) for b in np.unique(bins)]
    return np.array(out)


def symmetry_stroke(curve: np.ndarray, rng: np.random.Generator, cfg: AnnotatorConfig) -> np.ndarray:
    """A stroke along a plane's image curve, running a little past both ends.

    Parameters
    ----------
    curve : (k, 2) float64, px, k >= 2

    Returns
    -------
    (n, 2) float64, px
    """
    c = ndimage.uniform_filter1d(curve, size=min(5, len(curve)), axis=0, mode="nearest")
    ends = []
    for p, q in ((c[0], c[min(3, len(c) - 1)]), (c[-1], c[max(len(c) - 4, 0)])):
        d = p - q
        d = d / max(np.linalg.norm(d), 1e-9)
        ends.append(p + d * rng.uniform(*cfg.symmetry_overshoot_px))
    c = np.concatenate([ends[0][None], c, ends[1][None]])
    if rng.random() < 0.5:
        c = c[::-1]
    dense = []
    for a, b in zip(c[:-1], c[1:]):
        n = max(2, int(np.linalg.norm(b - a)))
        dense.append(a + (b - a) * np.linspace(0, 1, n, endpoint=False)[:, None])
    dense.append(c[-1:])
    dense = np.concatenate(dense)
    tang = np.gradient(dense, axis=0)
    nrm = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
    offset = rng.uniform(*cfg.symmetry_offset_px) * rng.choice([-1.0, 1.0]) if cfg.symmetry_offset_px[1] > 0 else 0.0
    wobble = _smooth_noise(len(dense), rng, cfg.symmetry_wobble_px, periods=2, closed=False) + offset
    dense = dense + nrm * wobble[:, None]
    pts = _device_resample(dense, rng, cfg.spacing_px)
    return pts + rng.normal(0.0, cfg.jitter_px, pts.shape)


def annotate_object(
    mask: np.ndarray,
    points_cam: np.ndarray,
    planes_cam: list[tuple[np.ndarray, float]],
    centre_cam: np.ndarray,
    rng: np.random.Generator,
    cfg: AnnotatorConfig = AnnotatorConfig(),
) -> list[tuple[str, np.ndarray]]:
    """All strokes for one object.

    Parameters
    ----------
    mask : (h, w) bool
        Visible pixels of the object.
    points_cam : (h, w, 3) float64, m
        True surface points per pixel (noise-free).
    planes_cam : list of ((3,), float)
        The object's mirror planes in the camera frame (may be empty).
    centre_cam : (3,) float64, m
        A point inside the object (its bounding-box centre).
    rng : numpy.random.Generator
    cfg : AnnotatorConfig

    Returns
    -------
    list of (kind, (k, 2) float64 px), kind in {"geometric", "symmetry"}
    """
    strokes = [("geometric", uv) for uv in outline_strokes(mask, rng, cfg)]
    n_scr = int(rng.integers(cfg.scribbles[0], cfg.scribbles[1] + 1))
    for _ in range(n_scr):
        strokes.append(("geometric", scribble_stroke(mask, rng, cfg)))
    budget = min(cfg.max_symmetry, cfg.max_strokes - len(strokes))
    if budget <= 0 or not planes_cam:
        return strokes
    vs, us = np.nonzero(mask)
    obj = points_cam[vs, us]
    obj = obj[np.isfinite(obj).all(axis=1)]
    view = obj.mean(axis=0) / np.linalg.norm(obj.mean(axis=0))
    extent = float(np.hypot(us.max() - us.min(), vs.max() - vs.min()))
    inside = ndimage.distance_transform_edt(mask)
    radius = np.sqrt(mask.sum() / np.pi)
    ranked = sorted(planes_cam, key=lambda p: -abs(np.asarray(p[0]) @ view))
    chosen: list[np.ndarray] = []
    for n, d in ranked:
        n = np.asarray(n, np.float64)
        if len(chosen) >= budget or abs(n @ view) < cfg.min_facing:
            break
        if any(abs(n @ m) > 0.95 for m in chosen):
            continue
        curve = plane_curve(points_cam, mask, n, d, cfg.plane_tolerance_m, centre_cam)
        if len(curve) < 3 or np.linalg.norm(np.ptp(curve, axis=0)) < cfg.min_symmetry_extent * extent:
            continue
        cu = np.clip(np.round(curve).astype(int), 0, [mask.shape[1] - 1, mask.shape[0] - 1])
        if np.median(inside[cu[:, 1], cu[:, 0]]) < cfg.min_inside * radius:
            continue
        strokes.append(("symmetry", symmetry_stroke(curve, rng, cfg)))
        chosen.append(n)
    return strokes
