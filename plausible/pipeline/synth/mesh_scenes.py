"""Layouts of cluttered mesh scenes before settling: objects stacked, leaning, touching, apart.

Pure sampling in the world frame (z up, the table the plane z = 0, metres). Each object is
given by its :class:`ObjectShape` (hull vertices and the rotation that stands it upright); the
generator (:mod:`plausible.jobs.generate.meshes`) builds the bodies, lets pybullet settle the
layout and keeps the scenes that came to rest.

:data:`LAYOUT_PROFILES` names whole configurations: ``default`` (2-6 objects, some apart) and
``crowded`` (4-6 objects pushed together: none set down apart, most stacked or leaning, and a
scene kept only when at least one object settled stacked or leaning).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry.transforms import make_transform, quat_to_matrix, rotvec_to_quat, rpy_to_matrix

RELATIONS = ("apart", "touching", "stacked", "leaning")


@dataclass(frozen=True)
class MeshSceneConfig:
    """Ranges and odds of the layouts."""

    objects: tuple = (2, 6)  # inclusive range of objects per scene
    max_instances: int = 2  # copies of one model in a scene at most
    area_half_m: float = 0.14  # objects apart are placed in this square (half side)
    relation_odds: tuple = (0.15, 0.35, 0.3, 0.2)  # apart, touching, stacked, leaning (of RELATIONS)
    upright: float = 0.65  # odds of standing on its base, else a random stable pose
    gap_m: tuple = (0.0, 0.0015)  # touching: the gap left between the footprints
    lean_deg: tuple = (12.0, 30.0)  # leaning: the tilt toward the neighbour before the fall
    drop_m: float = 0.002  # everything starts this far above what it rests on
    min_piled: int = 0  # the generator keeps a scene only when this many objects settled stacked or leaning


LAYOUT_PROFILES = {
    "default": MeshSceneConfig(),
    "crowded": MeshSceneConfig(
        objects=(4, 6), area_half_m=0.10, relation_odds=(0.0, 0.35, 0.35, 0.3), gap_m=(0.0, 0.001), min_piled=1
    ),
}


@dataclass(frozen=True)
class ObjectShape:
    """What a layout needs of an object model (model frame, m)."""

    hull_m: np.ndarray  # (k, 3) hull vertices
    R_upright: np.ndarray  # (3, 3) world-from-model rotation standing it on its base
    rest_R: np.ndarray  # (n, 3, 3) stable resting rotations ...
    rest_p: np.ndarray  # (n,) ... and their probabilities
    holds_others: bool  # a flat, wide enough top to stack on (a box, a can)


def _yaw(angle: float) -> np.ndarray:
    return rpy_to_matrix(np.array([0.0, 0.0, angle]))


def _support(points_xy: np.ndarray, direction: np.ndarray) -> float:
    """Support function: the farthest extent of ``points_xy`` (k, 2) along the unit ``direction``."""
    return float(np.max(points_xy @ direction))


def _orientation(shape: ObjectShape, rng: np.random.Generator, cfg: MeshSceneConfig) -> np.ndarray:
    yaw = _yaw(rng.uniform(0, 2 * np.pi))
    if rng.random() < cfg.upright or len(shape.rest_R) == 0:
        return yaw @ shape.R_upright
    p = np.asarray(shape.rest_p, np.float64)
    return yaw @ shape.rest_R[int(rng.choice(len(p), p=p / p.sum()))]


@dataclass
class _Placed:
    R: np.ndarray  # (3, 3)
    t: np.ndarray  # (3,)
    pts: np.ndarray  # (k, 3) world hull points
    holds: bool
    on_table: bool


def _place(pts_local: np.ndarray, R: np.ndarray, xy: np.ndarray, z_floor: float, drop: float) -> tuple:
    """Translation putting rotated hull points ``pts_local`` with their xy centre at ``xy`` and
    their lowest point ``drop`` above ``z_floor``; returns (t, world points)."""
    w = pts_local @ R.T
    t = np.array([xy[0] - w[:, 0].mean(), xy[1] - w[:, 1].mean(), z_floor + drop - w[:, 2].min()])
    return t, w + t


def _clear(pts: np.ndarray, placed: list[_Placed], ignore: int = -1) -> bool:
    """No overlap of the points' xy box with any placed object's on the table (but ``ignore``),
    for objects that overlap in height."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    for k, p in enumerate(placed):
        if k == ignore:
            continue
        plo, phi = p.pts.min(axis=0), p.pts.max(axis=0)
        if np.all(lo[:2] < phi[:2]) and np.all(hi[:2] > plo[:2]) and lo[2] < phi[2] and hi[2] > plo[2]:
            return False
    return True


def _beside(shape, R, target: _Placed, rng, cfg, lean: bool) -> tuple:
    """Next to ``target``, footprints ``gap_m`` apart along a random direction (tilted toward it
    when ``lean``)."""
    d = rng.normal(size=2)
    d /= np.linalg.norm(d)
    if lean:
        axis = np.array([-d[1], d[0], 0.0])  # turns the top toward the target (it lies along -d)
        R = quat_to_matrix(rotvec_to_quat(-axis * np.radians(rng.uniform(*cfg.lean_deg)))) @ R
    w = shape.hull_m @ R.T
    centre_t = target.pts[:, :2].mean(axis=0)
    reach = _support(target.pts[:, :2] - centre_t, d) + _support(w[:, :2] - w[:, :2].mean(axis=0), -d)
    gap = 0.0 if lean else rng.uniform(*cfg.gap_m)
    t, pts = _place(shape.hull_m, R, centre_t + d * (reach + gap), 0.0, cfg.drop_m)
    return R, t, pts


def _on_top(shape, R, target: _Placed, rng, cfg) -> tuple:
    top = target.pts[:, 2].max()
    centre_t = target.pts[:, :2].mean(axis=0)
    spread = 0.15 * (target.pts[:, :2].max(axis=0) - target.pts[:, :2].min(axis=0))
    t, pts = _place(shape.hull_m, R, centre_t + rng.uniform(-1, 1, 2) * spread, top, cfg.drop_m)
    return R, t, pts


def sample_layout(
    shapes: list[ObjectShape], rng: np.random.Generator, cfg: MeshSceneConfig = MeshSceneConfig()
) -> tuple[np.ndarray, list[str]] | None:
    """Initial poses of ``shapes`` (one per instance, in order) in a cluttered arrangement.

    Each object after the first is, by ``cfg.relation_odds``, set down apart from the others,
    beside one (touching), on top of one that holds others (stacked; one object per support),
    or tilted against one (leaning); a relation that finds no room falls back to apart.

    Returns
    -------
    T_world_obj : (m, 4, 4) float64
        Poses before settling, the lowest points ``drop_m`` above their support.
    relations : list of str
        The relation each object was placed in (the first: ``apart``).
    None
        When no room was found for some object.
    """
    placed: list[_Placed] = []
    relations: list[str] = []
    supports_used: set[int] = set()
    odds = np.asarray(cfg.relation_odds, np.float64)
    for shape in shapes:
        R = _orientation(shape, rng, cfg)
        got, rel = None, "apart"
        if placed:
            rel = RELATIONS[int(rng.choice(len(RELATIONS), p=odds / odds.sum()))]
            candidates = list(range(len(placed)))
            if rel == "stacked":
                candidates = [k for k in candidates if placed[k].holds and k not in supports_used]
            rng.shuffle(candidates)
            for k in candidates[:3]:
                if rel == "stacked":
                    got = _on_top(shape, R, placed[k], rng, cfg)
                    ok = _clear(got[2], placed, ignore=k)
                elif rel in ("touching", "leaning"):
                    got = _beside(shape, R, placed[k], rng, cfg, rel == "leaning")
                    ok = _clear(got[2], placed, ignore=k)
                else:
                    break
                if ok:
                    if rel == "stacked":
                        supports_used.add(k)
                    break
                got = None
        if got is None:
            rel = "apart"
            for _ in range(100):
                xy = rng.uniform(-cfg.area_half_m, cfg.area_half_m, 2)
                t, pts = _place(shape.hull_m, R, xy, 0.0, cfg.drop_m)
                if _gap_ok(pts, placed):
                    got = (R, t, pts)
                    break
            else:
                return None
        R, t, pts = got
        placed.append(_Placed(R, t, pts, shape.holds_others, rel != "stacked"))
        relations.append(rel)
    return np.stack([make_transform(p.R, p.t) for p in placed]), relations


def _gap_ok(pts: np.ndarray, placed: list[_Placed], min_gap_m: float = 0.01) -> bool:
    """An object set down apart keeps ``min_gap_m`` between its xy box and every other's."""
    lo, hi = pts[:, :2].min(axis=0) - min_gap_m, pts[:, :2].max(axis=0) + min_gap_m
    for p in placed:
        plo, phi = p.pts[:, :2].min(axis=0), p.pts[:, :2].max(axis=0)
        if np.all(lo < phi) and np.all(hi > plo):
            return False
    return True


def draw_objects(obj_ids: list[int], rng: np.random.Generator, cfg: MeshSceneConfig = MeshSceneConfig()) -> list[int]:
    """The models of one scene: ``cfg.objects`` of them, at most ``cfg.max_instances`` of each."""
    n = int(rng.integers(cfg.objects[0], cfg.objects[1] + 1))
    pool = [i for i in obj_ids for _ in range(cfg.max_instances)]
    return [int(i) for i in rng.choice(pool, size=min(n, len(pool)), replace=False)]
