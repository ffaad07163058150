"""Objects placed beside a settled scene: unlisted distractors (boxes, cylinders, spheres that
are not among the dataset's models) and listed cans, touching an object of the scene or apart.

Pure geometry and sampling in the world frame (metres): shapes, their support functions and
signed distances, and a placement on the table next to objects already at rest. The generator
settles the result in pybullet and checks it (:func:`min_distance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry.symmetry import box_symmetries, cylinder_symmetries
from plausible.pipeline.geometry.transforms import make_transform


@dataclass(frozen=True)
class Shape:
    """A convex solid in its own frame (centred): ``kind`` ``box`` (``dims_m`` = (3,) sides),
    ``cylinder`` (``dims_m`` = (radius, height), axis z) or ``sphere`` (``dims_m`` = (radius,))."""

    kind: str
    dims_m: tuple

    def rest_height_m(self) -> float:
        """Height of the centre above the table when resting upright."""
        if self.kind == "box":
            return self.dims_m[2] / 2
        if self.kind == "cylinder":
            return self.dims_m[1] / 2
        return self.dims_m[0]


@dataclass(frozen=True)
class DistractorConfig:
    """How often and what unlisted objects a scene gets (probabilities, m)."""

    probability: float = 0.5  # a scene has distractors
    two_probability: float = 0.4  # ... two of them rather than one
    touching_probability: float = 0.5  # a distractor is in contact with a listed object
    kinds: tuple = ("cylinder", "box", "sphere")
    box_side_m: tuple = (0.04, 0.14)
    cylinder_radius_m: tuple = (0.02, 0.05)
    cylinder_height_m: tuple = (0.05, 0.18)
    sphere_radius_m: tuple = (0.025, 0.05)
    apart_gap_m: tuple = (0.02, 0.12)  # the gap to the nearest object when not touching


def sample_distractor(rng: np.random.Generator, config: DistractorConfig = DistractorConfig()) -> Shape:
    """One distractor's shape."""
    kind = str(rng.choice(list(config.kinds)))
    if kind == "box":
        return Shape("box", tuple(float(x) for x in rng.uniform(*config.box_side_m, size=3)))
    if kind == "cylinder":
        return Shape(
            "cylinder", (float(rng.uniform(*config.cylinder_radius_m)), float(rng.uniform(*config.cylinder_height_m)))
        )
    return Shape("sphere", (float(rng.uniform(*config.sphere_radius_m)),))


def symmetries(shape: Shape) -> np.ndarray:
    """(s, 3, 3) the rotations (own frame) that map ``shape`` onto itself, the identity first: a box's
    (:func:`~plausible.pipeline.geometry.symmetry.box_symmetries`), a cylinder's about its z axis; a
    sphere's only the identity (no turn of a sphere is seen, nor reported)."""
    if shape.kind == "box":
        return box_symmetries(np.asarray(shape.dims_m, np.float64))
    if shape.kind == "cylinder":
        return cylinder_symmetries(2)
    return np.eye(3)[None]


def support(shape: Shape, R_world: np.ndarray, direction: np.ndarray) -> float:
    """The support function (m): the farthest extent of ``shape`` turned by ``R_world`` (3, 3) from
    its centre along the unit ``direction`` (3,)."""
    d = np.asarray(R_world).T @ np.asarray(direction, np.float64)
    if shape.kind == "box":
        return float(np.abs(d) @ (np.asarray(shape.dims_m) / 2))
    if shape.kind == "cylinder":
        r, h = shape.dims_m
        return float(r * np.hypot(d[0], d[1]) + h / 2 * abs(d[2]))
    return float(shape.dims_m[0])


def signed_distance(shape: Shape, T_world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k,) signed distance (m, negative inside) from world points (k, 3) to ``shape`` at ``T_world``."""
    p = (np.asarray(points, np.float64) - T_world[:3, 3]) @ T_world[:3, :3]
    if shape.kind == "box":
        q = np.abs(p) - np.asarray(shape.dims_m) / 2
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if shape.kind == "cylinder":
        r, h = shape.dims_m
        q = np.stack([np.hypot(p[:, 0], p[:, 1]) - r, np.abs(p[:, 2]) - h / 2], axis=1)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    return np.linalg.norm(p, axis=1) - shape.dims_m[0]


def surface_points(shape: Shape, T_world: np.ndarray, spacing_m: float = 0.004) -> np.ndarray:
    """(k, 3) world points on the surface of ``shape`` at ``T_world``, about ``spacing_m`` apart."""
    if shape.kind == "sphere":
        r = shape.dims_m[0]
        n = max(int(4 * np.pi * r * r / spacing_m**2), 50)
        i = np.arange(n) + 0.5
        phi, theta = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
        local = r * np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)
    elif shape.kind == "cylinder":
        r, h = shape.dims_m
        ang = np.linspace(0, 2 * np.pi, max(int(2 * np.pi * r / spacing_m), 8), endpoint=False)
        zs = np.linspace(-h / 2, h / 2, max(int(h / spacing_m), 1) + 1)
        a, z = np.meshgrid(ang, zs)
        mantle = np.stack([r * np.cos(a).ravel(), r * np.sin(a).ravel(), z.ravel()], axis=1)
        g = np.linspace(-r, r, max(int(2 * r / spacing_m), 2) + 1)
        x, y = np.meshgrid(g, g)
        disk = np.stack([x.ravel(), y.ravel()], axis=1)
        disk = disk[np.hypot(disk[:, 0], disk[:, 1]) <= r]
        caps = [np.column_stack([disk, np.full(len(disk), sz * h / 2)]) for sz in (-1, 1)]
        local = np.concatenate([mantle, *caps])
    else:
        half = np.asarray(shape.dims_m) / 2
        axes = [np.linspace(-e, e, max(int(2 * e / spacing_m), 2) + 1) for e in half]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        local = grid[np.any(np.isclose(np.abs(grid), half), axis=1)]
    return local @ T_world[:3, :3].T + T_world[:3, 3]


def min_distance(shape: Shape, T_world: np.ndarray, others: list[tuple[Shape, np.ndarray]]) -> float:
    """Smallest distance (m) from ``shape`` at ``T_world`` to any of ``others`` ((shape, T_world)
    pairs): about 0 when in contact, negative when they intersect."""
    pts = surface_points(shape, T_world)
    return float(min((signed_distance(s, T, pts).min() for s, T in others), default=np.inf))


def _upright(shape: Shape, R: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The pose (4, 4) of ``shape`` turned by ``R`` about z, standing on the table 1 mm above it,
    its centre's xy at ``centre``'s."""
    c = np.array([centre[0], centre[1], shape.rest_height_m() + 0.001])
    return make_transform(R, c)


def _slide(shape, R, origin, d, reach, others, gap, steps: int = 14) -> float:
    """The distance along ``d`` from ``origin`` (at most ``reach``) where ``shape`` comes within
    ``gap`` of ``others``: bisection between 0 (inside) and ``reach`` (separated)."""
    lo, hi = 0.0, reach
    for _ in range(steps):
        mid = (lo + hi) / 2
        if min_distance(shape, _upright(shape, R, origin + d * mid), others) > gap:
            hi = mid
        else:
            lo = mid
    return hi


def place_beside(
    rng: np.random.Generator,
    shape: Shape,
    scene: list[tuple[Shape, np.ndarray]],
    touching: bool,
    config: DistractorConfig = DistractorConfig(),
    tries: int = 40,
) -> np.ndarray | None:
    """A world pose (4, 4) for ``shape`` standing upright on the table beside the objects of
    ``scene`` ((shape, T_world) pairs, at rest): 1 mm from one of them (``touching``) or a gap of
    ``config.apart_gap_m`` from the nearest, intersecting none; None when no try fits.

    Along a random horizontal direction from an object's centre, the shape starts at the sum of
    both support functions (separated by a plane) and, when touching, slides in until 1 mm from
    the object; a try that comes closer than that to any other object is rejected.
    """
    yaw = rng.uniform(0, 2 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    for _ in range(tries):
        k = int(rng.integers(len(scene)))
        other, T_other = scene[k]
        ang = rng.uniform(0, 2 * np.pi)
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        gap = 0.001 if touching else rng.uniform(*config.apart_gap_m)
        reach = support(other, T_other[:3, :3], d) + support(shape, R, -d) + gap
        if touching:  # slide in along -d until 1 mm from the object
            reach = _slide(shape, R, T_other[:3, 3], d, reach, [(other, T_other)], gap)
        T = _upright(shape, R, T_other[:3, 3] + d * reach)
        dist = min_distance(shape, T, scene)
        if dist > 0.0005 and (touching or dist >= 0.5 * gap):
            return T
    return None
