"""Cuboid scenes in the paper's Table I categories: the box models, initial layouts, and the test that a
settled scene is what its category asks for. Pure sampling; the generator job settles and renders.

Two model sets: the ``tabletop`` profile's eight boxes (:data:`BOXES_MM`, ids 1-8) and the
``realistic`` profile's, which adds near-square boxes (sides 5-10 % apart, :data:`EXTRA_BOXES_MM`)
and cylinders (cans, :data:`CYLINDERS_MM`). :class:`ModelPools` says which models each category
draws from.

Besides the paper's categories (:data:`CATEGORIES`, the default datasets'), harder ones are
selected by name (:data:`EXTRA_CATEGORIES`, the realistic profile's models): ``clutter6`` and
``clutter8``, exactly 6 or 8 boxes, some in columns two or three high (``clutter8`` always has
one of three) and the rest beside them, touching or a few centimetres off; ``mixed``, 4-6
objects, boxes and cylinders together, each cylinder upright or lying on the table or
standing on a box. Their roles name the layer: ``bottom``, ``middle`` and ``top`` of a column
(a ``middle`` or ``top`` object rests on the one listed just before it), ``clutter`` for a box
on the table with nothing on it, ``upright`` and ``lying`` for a cylinder on the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix

CATEGORIES = ("touching", "stacked", "slant", "occluded", "clutter")
EXTRA_CATEGORIES = ("clutter6", "clutter8", "mixed")  # harder scenes, selected by name (realistic profile)
ALL_CATEGORIES = CATEGORIES + EXTRA_CATEGORIES
ON_PREVIOUS = ("middle", "top")  # roles of an object resting on the one listed just before it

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
    if category in EXTRA_CATEGORIES:
        return extra_layout(category, rng, pools)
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
        raise ValueError(f"unknown category {category!r}; choose from {ALL_CATEGORIES}")
    return [int(i) for i in ids], np.array(poses), roles


def tilt_deg(q: np.ndarray) -> float:
    """Angle (deg) between the body's nearest-to-vertical axis and world z."""
    R = quat_to_matrix(q)
    return float(np.degrees(np.arccos(np.clip(np.max(np.abs(R[2, :])), -1, 1))))


def acceptable(
    category: str, ids: list[int], settled: np.ndarray, moved: float, visib: list[float], roles: list[str] | None = None
) -> bool:
    """Whether a settled scene (world poses (m, 7)) is what its category asks for: in place, at rest as
    laid out (``moved``: largest horizontal displacement while settling, m), visible as needed.
    The :data:`EXTRA_CATEGORIES` need the layout's ``roles`` (:func:`extra_acceptable`)."""
    if np.any(settled[:, 2] < -0.005) or np.any(np.linalg.norm(settled[:, :2], axis=1) > 0.4):
        return False
    if category in EXTRA_CATEGORIES:
        return extra_acceptable(ids, settled, moved, visib, roles)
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


# --------------------------------------------------------------------------- the harder categories
@dataclass
class _Item:
    """Objects that stand on the table as one: the one on the table first, then each on the last;
    ``members`` are (obj_id, R (3, 3), centre (3,), role), relative to the item's footprint frame
    (origin on the table under the footprint's centre, yaw 0)."""

    members: list
    half_xy: np.ndarray  # (2,) half sides of a footprint holding every member (item frame)


def _size_along(obj_id: int, R: np.ndarray) -> np.ndarray:
    """(3,) the extent (m) of model ``obj_id`` turned by ``R`` along the frame's axes."""
    if is_cylinder(obj_id):
        r, h = cylinder_dims_m(obj_id)
        a = np.abs(R[:, 2])  # the axis
        return h * a + 2 * r * np.sqrt(np.clip(1 - a * a, 0, 1))
    return np.abs(R) @ box_size_m(obj_id)


def _lying(yaw: float) -> np.ndarray:
    """A cylinder on its side, its axis along ``yaw``, a face of its 48-sided mesh down."""
    return _yaw(yaw) @ rpy_to_matrix(np.array([0.0, np.pi / 2, 0.0])) @ _yaw(np.pi / 48)


def _column(ids: list[int], rng: np.random.Generator) -> _Item:
    """``ids`` stacked upright in this order, each near the middle of the one below, turned a little
    (one alone: ``clutter``)."""
    members, z, xy_reach = [], 0.0, np.zeros(2)
    roles = ["clutter"] if len(ids) == 1 else ["bottom"] + ["middle"] * (len(ids) - 2) + ["top"]
    below = None
    for obj_id, role in zip(ids, roles):
        R = _yaw(rng.uniform(-0.4, 0.4)) if below is not None else np.eye(3)
        size = _size_along(obj_id, R)
        xy = np.zeros(2)
        if below is not None:
            slack = np.maximum((_size_along(below[0], below[1])[:2] - size[:2]) / 2, 0.0)
            xy = below[2][:2] + rng.uniform(-0.5, 0.5, 2) * slack
        centre = np.array([xy[0], xy[1], z + size[2] / 2 + 0.001 * (below is not None)])
        members.append((int(obj_id), R, centre, role))
        z, below = centre[2] + size[2] / 2, (obj_id, R, centre)
        xy_reach = np.maximum(xy_reach, np.abs(xy) + size[:2] / 2)
    return _Item(members, xy_reach)


def _cylinder_item(obj_id: int, lying: bool, rng: np.random.Generator) -> _Item:
    r, h = cylinder_dims_m(obj_id)
    if lying:
        R = _lying(0.0)
        return _Item([(obj_id, R, np.array([0.0, 0.0, r * np.cos(np.pi / 48)]), "lying")], np.array([h / 2, r]))
    R = _yaw(rng.uniform(0, 2 * np.pi))
    return _Item([(obj_id, R, np.array([0.0, 0.0, h / 2]), "upright")], np.array([r, r]))


def _corners(c: np.ndarray, yaw: float, half: np.ndarray) -> np.ndarray:
    """(4, 2) corners of a rectangle centred at ``c``, turned by ``yaw``, of half sides ``half``."""
    R = _yaw(yaw)[:2, :2]
    return c + (np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * half) @ R.T


def _overlap(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Whether convex polygons ``a`` and ``b`` ((k, 2) corners in turn) come within ``margin`` (separating axes)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
            pa, pb = a @ n, b @ n
            if pa.max() + margin <= pb.min() or pb.max() + margin <= pa.min():
                return False
    return True


def _place_beside(item: _Item, placed: list, rng: np.random.Generator) -> tuple[np.ndarray, float] | None:
    """Footprint centre and yaw of ``item`` against a face of an item in ``placed`` ((centre, yaw,
    half) each): touching (1 mm off) or near (1-3 cm off), turned square to it or a little off; None
    when 30 tries found no free spot."""
    for _ in range(30):
        c0, yaw0, half0 = placed[int(rng.integers(len(placed)))]
        turn = rng.integers(4) * np.pi / 2 + (rng.uniform(-0.15, 0.15) if rng.random() < 0.7 else rng.uniform(0, np.pi))
        yaw = yaw0 + turn
        k, sign = int(rng.integers(2)), rng.choice([-1.0, 1.0])
        R0 = _yaw(yaw0)[:2, :2]
        n, tang = R0[:, k] * sign, R0[:, 1 - k]
        reach = np.abs(_yaw(yaw)[:2, :2].T @ n) @ item.half_xy
        gap = 0.001 if rng.random() < 0.6 else rng.uniform(0.01, 0.03)
        c = c0 + n * (half0[k] + reach + gap) + tang * rng.uniform(-0.7, 0.7) * half0[1 - k]
        mine = _corners(c, yaw, item.half_xy)
        if np.linalg.norm(c) < 0.16 and not any(_overlap(mine, _corners(*p), 0.0005) for p in placed):
            return c, yaw
    return None


def _arrange(items: list[_Item], rng: np.random.Generator) -> tuple[list[int], np.ndarray, list[str]] | None:
    """The items on the table, the first at the origin, each next beside one before it (in a
    random order): ids, initial poses (m, 7) and roles; None when one found no room."""
    placed, ids, poses, roles = [], [], [], []
    for j in rng.permutation(len(items)):
        item = items[j]
        got = (np.zeros(2), rng.uniform(0, 2 * np.pi)) if not placed else _place_beside(item, placed, rng)
        if got is None:
            return None
        c, yaw = got
        placed.append((c, yaw, item.half_xy))
        Ry = _yaw(yaw)
        for obj_id, R, centre, role in item.members:
            t = Ry @ centre + np.array([c[0], c[1], 0.001])
            ids.append(obj_id), poses.append(_pose(Ry @ R, t)), roles.append(role)
    return ids, np.array(poses), roles


def _clutter_columns(n: int, rng: np.random.Generator, pools: ModelPools) -> list[_Item]:
    """``n`` boxes: a column of three (always with 8 boxes, else half the time, else of two), a
    second column of three or two by chance, the rest one by one; wider boxes lower."""
    if len(pools.clutter) < n:
        raise ValueError(f"clutter{n} needs {n} boxes in the pool, it has {len(pools.clutter)}")
    ids = [int(i) for i in rng.choice(list(pools.clutter), size=n, replace=False)]
    heights = [3 if n >= 8 or rng.random() < 0.5 else 2]
    if rng.random() < 0.6:
        heights.append(3 if n >= 8 and rng.random() < 0.3 else 2)
    heights += [1] * (n - sum(heights))
    items, k = [], 0
    for h in heights:
        members = sorted(ids[k : k + h], key=lambda i: -float(np.prod(box_size_m(i)[:2])))
        items.append(_column(members, rng))
        k += h
    return items


def _mixed_items(rng: np.random.Generator, pools: ModelPools) -> list[_Item]:
    """4-6 objects: one or two cylinders, each standing on a box it fits on (a third of the time),
    upright or lying on the table, and boxes."""
    n = int(rng.integers(4, 7))
    cyls = [int(i) for i in rng.choice(list(CYLINDERS_MM), size=int(rng.integers(1, 3)), replace=False)]
    boxes = [int(i) for i in rng.choice(list(pools.clutter), size=n - len(cyls), replace=False)]
    carried: dict[int, int] = {}
    items = []
    for c in cyls:
        fits = [b for b in boxes if b not in carried and min(box_size_m(b)[:2]) >= 2 * cylinder_dims_m(c)[0] + 0.01]
        u = rng.random()
        if fits and u < 1 / 3:
            carried[int(rng.choice(fits))] = c
        else:
            items.append(_cylinder_item(c, u > 2 / 3, rng))
    for b in boxes:
        items.append(_column([b, carried[b]], rng) if b in carried else _column([b], rng))
    return items


def extra_layout(
    category: str, rng: np.random.Generator, pools: ModelPools = REALISTIC_POOLS
) -> tuple[list[int], np.ndarray, list[str]]:
    """:func:`initial_layout` of an :data:`EXTRA_CATEGORIES` category: columns and single objects
    pushed together on the table (laid out again until everything found room)."""
    for _ in range(100):
        if category == "mixed":
            items = _mixed_items(rng, pools)
        else:
            items = _clutter_columns(int(category.removeprefix("clutter")), rng, pools)
        got = _arrange(items, rng)
        if got is not None:
            return got
    raise RuntimeError(f"no room for a {category!r} layout in 100 tries")


def _vertical_half(obj_id: int, q: np.ndarray) -> float:
    """Half the vertical extent (m) of model ``obj_id`` at orientation ``q``."""
    return float(_size_along(obj_id, quat_to_matrix(q))[2]) / 2


def rests_on(upper: tuple[int, np.ndarray], lower: tuple[int, np.ndarray], tol_m: float = 0.004) -> bool:
    """Whether ``upper`` (obj_id, pose (7,)) sits on top of ``lower``: its bottom within ``tol_m`` of
    the other's top and its centre over the other's footprint."""
    (iu, pu), (il, pl) = upper, lower
    gap = (pu[2] - _vertical_half(iu, pu[3:])) - (pl[2] + _vertical_half(il, pl[3:]))
    d = quat_to_matrix(pl[3:]).T @ (pu[:3] - pl[:3])
    return abs(gap) < tol_m and bool(np.all(np.abs(d[:2]) < model_size_m(il)[:2] / 2))


def extra_acceptable(ids, settled: np.ndarray, moved: float, visib: list[float], roles: list[str] | None) -> bool:
    """:func:`acceptable` for the :data:`EXTRA_CATEGORIES`: at rest where laid out (``moved`` under
    3 cm), boxes and upright cylinders standing straight, lying ones flat, each ``middle``/``top``
    still on the object before it, everything a little visible."""
    if roles is None:
        raise ValueError("the harder categories' check needs the layout's roles")
    if moved > 0.03 or min(visib) <= 0.05:
        return False
    for k, (obj_id, role) in enumerate(zip(ids, roles)):
        q = settled[k, 3:]
        if is_cylinder(obj_id):
            a = abs(quat_to_matrix(q)[2, 2])  # the axis's vertical component
            if (a > np.sin(np.radians(3.0))) if role == "lying" else (a < np.cos(np.radians(3.0))):
                return False
        elif tilt_deg(q) > 3.0:
            return False
        if role in ON_PREVIOUS and (k == 0 or not rests_on((obj_id, settled[k]), (ids[k - 1], settled[k - 1]))):
            return False
    return True
