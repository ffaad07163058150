"""The simulated annotator: outline near the silhouette, scribbles inside, symmetry strokes on planes."""

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry import camera
from plausible.pipeline.synth import annotator

INTR = camera.Intrinsics(400.0, 400.0, 99.5, 99.5, 200, 200)


def _ball_view():
    # A 5 cm ball 0.5 m in front of the camera: its true surface points per pixel.
    v, u = np.mgrid[0:200, 0:200].astype(float)
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], -1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    c, r = np.array([0, 0, 0.5]), 0.05
    b = rays @ c
    disc = b**2 - (c @ c - r * r)
    t = b - np.sqrt(np.maximum(disc, 0))
    mask = disc > 0
    pts = np.where(mask[..., None], rays * t[..., None], np.nan)
    return mask, pts, c


def test_outline_runs_near_the_silhouette_all_round():
    mask, _, _ = _ball_view()
    rng = np.random.default_rng(0)
    (uv,) = annotator.outline_strokes(mask, rng, annotator.AnnotatorConfig())
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    ui, vi = np.clip(np.round(uv).astype(int), 0, 199).T
    dist = np.where(mask[vi, ui], -inside[vi, ui], outside[vi, ui])
    assert np.all(np.abs(dist) < 10)
    ang = np.arctan2(uv[:, 1] - 99.5, uv[:, 0] - 99.5)
    assert len(np.unique(np.floor((ang + np.pi) / (2 * np.pi) * 12))) == 12  # goes all the way round
    steps = np.linalg.norm(np.diff(uv, axis=0), axis=1)
    assert 1.0 < np.median(steps) < 6.0


def test_a_careless_outline_is_off_by_its_offset_and_may_break_in_two():
    mask, _, _ = _ball_view()
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    cfg = annotator.SLOPPY
    offsets, pieces = [], []
    for seed in range(12):
        drawn = annotator.outline_strokes(mask, np.random.default_rng(seed), cfg)
        pieces.append(len(drawn))
        uv = np.concatenate(drawn)
        ui, vi = np.clip(np.round(uv).astype(int), 0, 199).T
        offsets.append(np.median(np.where(mask[vi, ui], -inside[vi, ui], outside[vi, ui])))
    offsets = np.abs(offsets)
    assert np.median(offsets) > 4.0 and offsets.max() < 20.0  # 5-15 px off, give or take the wobble
    assert 1 in pieces and 2 in pieces  # the pen is lifted in some of them


def test_scribbles_stay_on_the_object():
    mask, _, _ = _ball_view()
    uv = annotator.scribble_stroke(mask, np.random.default_rng(1), annotator.AnnotatorConfig())
    ui, vi = np.round(uv).astype(int).T
    assert mask[vi, ui].mean() > 0.95 and len(uv) > 5


def test_symmetry_strokes_follow_their_planes_and_respect_the_budget():
    mask, pts, c = _ball_view()
    planes = [(np.array([0.0, 1.0, 0.0]), -c[1]), (np.array([1.0, 0.0, 0.0]), -c[0])]  # through the centre
    cfg = annotator.AnnotatorConfig()
    strokes = annotator.annotate_object(mask, pts, planes, c, np.random.default_rng(2), cfg)
    kinds = [k for k, _ in strokes]
    assert kinds[0] == "geometric" and len(strokes) <= cfg.max_strokes
    sym = [uv for k, uv in strokes if k == "symmetry"]
    assert len(sym) == 0  # both planes contain the line of sight: useless, not drawn
    tilted = [(np.array([0.0, 0.8, -0.6]), -(np.array([0.0, 0.8, -0.6]) @ c))]
    strokes = annotator.annotate_object(mask, pts, tilted, c, np.random.default_rng(3), cfg)
    sym = [uv for k, uv in strokes if k == "symmetry"]
    assert len(sym) == 1
    ui, vi = np.round(sym[0]).astype(int).T
    on = mask[vi, ui]
    d = np.abs(pts[vi[on], ui[on]] @ tilted[0][0] + tilted[0][1])
    assert np.median(d) < 0.002
