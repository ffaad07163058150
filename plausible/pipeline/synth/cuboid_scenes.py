"""Cuboid scenes in the paper's Table I categories: the box models, initial layouts, and the test that a
settled scene is what its category asks for. Pure sampling; the generator job settles and renders.

Two model sets: the ``tabletop`` profile's eight boxes (:data:`BOXES_MM`, ids 1-8) and the
``realistic`` profile's, which adds near-square boxes (sides 5-10 % apart, :data:`EXTRA_BOXES_MM`)
and cylinders (cans, :data:`CYLINDERS_MM`). :class:`ModelPools` says which models each category
draws from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix

CATEGORIES = ("touching", "stacked", "slant", "occluded", "clutter")

# The box models (mm): obj_id -> (name, size_x, size_y, size_z). Distinct sizes, so that
# every instance of a scene has its own obj_id.
BOXES_MM = {
    1: ("box_medium", 120.0, 80.0, 60.0),
    2: ("box_square", 100.0, 100.0, 50.0),
    3: ("box_small", 80.0, 60.0, 40.0),
    4: ("box_large", 160.0, 120.0, 80.0),
    5: ("box_tiny", 60.0, 45.0, 30.0),
    6: ("box_lid", 220.0, 180.0, 50.0),
    7: ("box_support", 55.0, 50.0, 35.0),
    8: ("box_slab", 180.0, 70.0, 30.0),
}


# The realistic profile's extra boxes (mm): near-square, two sides 7 % apart, so that a turn by
# 90 degrees about the third axis nearly fits the depth too.
EXTRA_BOXES_MM = {
    9: ("box_nearsquare", 105.0, 98.0, 60.0),
    10: ("box_nearsquare_flat", 150.0, 140.0, 45.0),
}

# Cylinders (mm): obj_id -> (name, diameter, height); the axis is the model's z.
CYLINDERS_MM = {
    11: ("can", 66.0, 122.0),
    12: ("tin", 84.0, 100.0),
}


def box_size_m(obj_id: int) -> np.ndarray:
    """(3,) size of a box model in metres (either profile's boxes)."""
    return np.array({**BOXES_MM, **EXTRA_BOXES_MM}[obj_id][1:]) / 1000.0


def is_cylinder(obj_id: int) -> bool:
    """Whether ``obj_id`` is one of :data:`CYLINDERS_MM`."""
    return obj_id in CYLINDERS_MM


def cylinder_dims_m(obj_id: int) -> tuple[float, float]:
    """(radius, height) of a cylinder model, m."""
    _, diameter, height = CYLINDERS_MM[obj_id]
    return diameter / 2000.0, height / 1000.0


def model_size_m(obj_id: int) -> np.ndarray:
    """(3,) bounding-box size (m) of any model of either profile, in its box-aligned frame."""
    if is_cylinder(obj_id):
        r, h = cylinder_dims_m(obj_id)
        return np.array([2 * r, 2 * r, h])
    return box_size_m(obj_id)


@dataclass(frozen=True)
class ModelPools:
    """The box models each category draws from (the defaults are the ``tabletop`` profile's)."""

    touching_pair: tuple = (1, 2, 3, 4)  # the two boxes side by side
    touching_third: tuple = (1, 2, 3, 5)  # the optional third box against the other side
    stacked_large_top: tuple = (1, 3, 5)  # boxes stacked on the large box 4
    stacked_medium_top: tuple = (3, 5)  # boxes stacked on box 1
    slant_support: tuple = (1, 4)  # the box the slab leans on
    clutter: tuple = (1, 2, 3, 4, 5, 7, 8)  # boxes dropped together


TABLETOP_POOLS = ModelPools()
REALISTIC_POOLS = ModelPools(
    touching_pair=(1, 2, 3, 4, 9, 10),
    touching_third=(1, 2, 3, 5, 9),
    stacked_large_top=(1, 3, 5, 9),
    stacked_medium_top=(3, 5),
    slant_support=(1, 4, 9),
    clutter=(1, 2, 3, 4, 5, 7, 8, 9, 10),
)


def _yaw(yaw: float) -> np.ndarray:
    """(3, 3) rotation about world z."""
    return rpy_to_matrix(np.array([0.0, 0.0, yaw]))


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(7,) pose from a rotation and a translation."""
    return np.concatenate([t, matrix_to_quat(R)])


def initial_layout(
    category: str, rng: np.random.Generator, pools: ModelPools = TABLETOP_POOLS
) -> tuple[list[int], np.ndarray, list[str]]:
    """Object ids, initial world poses (m, 7) before settling, and each instance's role, of a scene of
    ``category``, centred on the world origin, drawing its boxes from ``pools``."""
    yaw0 = rng.uniform(0, 2 * np.pi)
    R0 = _yaw(yaw0)
    ex, ey = R0[:, 0], R0[:, 1]
    if category == "touching":
        a, b = rng.choice(list(pools.touching_pair), size=2, replace=False)
        sa, sb = box_size_m(a), box_size_m(b)
        off = rng.uniform(-0.3, 0.3) * min(sa[1], sb[1])
        pa = np.array([0.0, 0.0, sa[2] / 2])
        pb = pa + ex * (sa[0] / 2 + sb[0] / 2 + 0.001) + ey * off
        pb[2] = sb[2] / 2
        ids, poses = [a, b], [_pose(R0, pa), _pose(R0 @ _yaw(rng.uniform(-0.1, 0.1)), pb)]
        roles = ["touching", "touching"]
        if rng.random() < 0.5:  # a third box against the other side
            c = int(rng.choice([x for x in pools.touching_third if x not in (a, b)]))
            sc = box_size_m(c)
            pc = pa - ex * (sa[0] / 2 + sc[0] / 2 + 0.001)
            pc[2] = sc[2] / 2
            ids.append(c), poses.append(_pose(R0, pc)), roles.append("touching")
    elif category == "stacked":
        a, b = (
            (4, int(rng.choice(list(pools.stacked_large_top))))
            if rng.random() < 0.5
            else (1, int(rng.choice(list(pools.stacked_medium_top))))
        )
        sa, sb = box_size_m(a), box_size_m(b)
        pa = np.array([0.0, 0.0, sa[2] / 2])
        slack = (sa[:2] - sb[:2]) / 2
        pb = pa + ex * rng.uniform(-0.6, 0.6) * max(slack[0], 0.0) + ey * rng.uniform(-0.6, 0.6) * max(slack[1], 0.0)
        pb[2] = sa[2] + sb[2] / 2 + 0.001
        ids, poses, roles = [a, b], [_pose(R0, pa), _pose(R0 @ _yaw(rng.uniform(-0.4, 0.4)), pb)], ["bottom", "top"]
    elif category == "slant":
        a, b = int(rng.choice(list(pools.slant_support))), 8
        sa, sb = box_size_m(a), box_size_m(b)
        H = sa[2]
        phi = np.deg2rad(rng.uniform(25.0, 40.0))  # lean of the slab's long axis from vertical
        ez = np.array([0.0, 0.0, 1.0])
        u = -np.sin(phi) * ex + np.cos(phi) * ez  # slab long axis (body x): up, toward box a
        nrm = np.cos(phi) * ex + np.sin(phi) * ez  # slab thickness axis (body z): away from a
        R_b = np.stack([u, np.cross(nrm, u), nrm], axis=1)
        # The slab's inner face passes through a's top edge; its inner bottom edge (the foot)
        # is on the table, H tan(phi) out from a's face.
        foot = ex * (sa[0] / 2 + H * np.tan(phi)) + ey * rng.uniform(-0.3, 0.3) * sa[1] / 2
        centre = foot + u * sb[0] / 2 + nrm * sb[2] / 2 + ez * 0.002
        ids = [a, b]
        poses = [_pose(R0, np.array([0.0, 0.0, H / 2])), _pose(R_b, centre)]
        roles = ["support", "leaning"]
    elif category == "occluded":
        small, big = 7, 6
        ss, sbg = box_size_m(small), box_size_m(big)
        ps = np.array([0.0, 0.0, ss[2] / 2])
        pbg = np.array([0.0, 0.0, ss[2] + sbg[2] / 2 + 0.001]) + ex * rng.uniform(-0.01, 0.01)
        ids = [small, big]
        poses = [_pose(R0 @ _yaw(rng.uniform(-0.5, 0.5)), ps), _pose(R0, pbg)]
        roles = ["hidden support", "occluder"]
    elif category == "clutter":
        k = int(rng.integers(4, 7))
        ids = [int(i) for i in rng.choice(list(pools.clutter), size=k, replace=False)]
        poses, roles = [], []
        for j, i in enumerate(ids):
            s = box_size_m(i)
            xy = rng.uniform(-0.12, 0.12, size=2)
            R = _yaw(rng.uniform(0, 2 * np.pi))
            poses.append(_pose(R, np.array([xy[0], xy[1], s[2] / 2 + 0.001 + 0.09 * j])))
            roles.append("clutter")
    else:
        raise ValueError(f"unknown category {category!r}; choose from {CATEGORIES}")
    return [int(i) for i in ids], np.array(poses), roles


def tilt_deg(q: np.ndarray) -> float:
    """Angle (deg) between the body's nearest-to-vertical axis and world z."""
    R = quat_to_matrix(q)
    return float(np.degrees(np.arccos(np.clip(np.max(np.abs(R[2, :])), -1, 1))))


def acceptable(category: str, ids: list[int], settled: np.ndarray, moved: float, visib: list[float]) -> bool:
    """Whether a settled scene (world poses (m, 7)) is what its category asks for: in place, at rest as
    laid out (``moved``: largest horizontal displacement while settling, m), visible as needed."""
    if np.any(settled[:, 2] < -0.005) or np.any(np.linalg.norm(settled[:, :2], axis=1) > 0.4):
        return False
    if category == "touching":
        return all(tilt_deg(q) < 2.0 for q in settled[:, 3:]) and moved < 0.03
    if category == "stacked":
        return settled[1, 2] > box_size_m(ids[0])[2] and moved < 0.03
    if category == "slant":
        t = tilt_deg(settled[1, 3:])
        return 12.0 < t < 75.0
    if category == "occluded":
        return settled[1, 2] > box_size_m(ids[0])[2] and visib[0] == 0.0 and tilt_deg(settled[1, 3:]) < 2.0
    return min(visib) > 0.05
