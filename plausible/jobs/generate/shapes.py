"""The shape families of the realistic stroke generator, each drawn at a random size (5-40 cm).

Boxes of several aspect ratios, cubes, thin plates, hexagonal and triangular prisms, cones,
cylinders, spheres, a shape-sorter toy (a box with a round, a square and a triangular hole
in its top: concave), capsules, tall thin cans, bottles (a body, a shoulder and a neck, revolved),
thin-walled bowls and cups (open, revolved) and organic blobs (a sphere stretched and bumped by
low-frequency waves), built with trimesh (the toy as a voxel solid, iso-surfaced), each with its
mirror planes and axes of revolution in the model frame (metres, centred on its bounding box).
Meshes of pybullet_data (mug, duck, ...) are drawn at a random diameter by the generator.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from plausible.pipeline.geometry.mesh import is_watertight, largest_shell, marching_tetrahedra
from plausible.pipeline.synth.mirror_symmetry import MirrorSymmetry

SHAPE_KINDS = (
    "cube", "plate", "hex_prism", "tri_prism", "cone", "shape_sorter", "capsule", "can", "bottle", "blob",
    "bowl", "cup",
)  # fmt: skip
# Kinds whose model has an axis of revolution (model z): BOP's continuous symmetry.
REVOLUTION_KINDS = ("cylinder", "sphere", "cone", "capsule", "can", "bottle", "bowl", "cup")
MESH_DIAMETER_M = (0.08, 0.30)  # diameters of the pybullet_data meshes in the realistic profile


def _prism_symmetry(sections: int) -> MirrorSymmetry:
    """Mirror planes of a regular prism made by ``trimesh.creation.cylinder(sections=...)`` (a vertex at
    angle 0): the base's mid plane and the vertical planes through a vertex or an edge's midpoint."""
    step = np.pi / sections
    angles = [np.pi / 2 + k * 2 * step for k in range(sections)]
    if sections % 2 == 0:
        angles += [k * 2 * step + step + np.pi / 2 for k in range(sections)]
    normals = {tuple(np.round([np.cos(a), np.sin(a), 0.0], 9)) for a in angles}
    unique = []
    for n in normals:
        if not any(np.allclose(n, -np.asarray(m)) for m in unique):
            unique.append(n)
    planes = [(np.array([0.0, 0.0, 1.0]), 0.0)] + [(np.asarray(n, np.float64), 0.0) for n in sorted(unique)]
    return MirrorSymmetry(planes=tuple(planes))


def _box_symmetry() -> MirrorSymmetry:
    e = np.eye(3)
    return MirrorSymmetry(planes=tuple((e[i], 0.0) for i in range(3)))


def _shape_sorter(size: np.ndarray, rng: np.random.Generator):
    """A box ``size`` (3,) m with three holes (round, square, triangular) in its top, 60 % deep."""
    import trimesh

    voxel = float(size.max()) / 90.0
    half = size / 2.0
    axes = [np.arange(-h - 3 * voxel, h + 3 * voxel, voxel) for h in half]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    solid = (np.abs(x) <= half[0]) & (np.abs(y) <= half[1]) & (np.abs(z) <= half[2])
    r = 0.16 * min(size[0], size[1]) * rng.uniform(0.8, 1.1)
    deep = z > half[2] - 0.6 * size[2]
    cx = (-size[0] / 3.0, 0.0, size[0] / 3.0)
    holes = ((x - cx[0]) ** 2 + y**2 < r**2) | ((np.abs(x - cx[1]) < 0.85 * r) & (np.abs(y) < 0.85 * r))
    u = x - cx[2]  # a triangle pointing along +x, symmetric about y = 0
    holes |= (u > -0.6 * r) & (u < 1.1 * r) & (np.abs(y) < (1.1 * r - u) * 0.58)
    solid &= ~(holes & deep)
    field = ndimage.gaussian_filter(solid.astype(np.float64), 0.5)
    field[[0, -1], :, :] = field[:, [0, -1], :] = field[:, :, [0, -1]] = 0.0
    origin = np.array([a[0] for a in axes])
    v, f = marching_tetrahedra(field, 0.5, origin, voxel)
    v, f = largest_shell(v, f)
    if not is_watertight(f):
        raise RuntimeError("the shape sorter's surface is not closed")
    e = np.eye(3)
    return trimesh.Trimesh(v, f, process=False), MirrorSymmetry(planes=((e[1], 0.0),))


def _revolution_symmetry() -> MirrorSymmetry:
    """A body of revolution about model z: the axis and two vertical mirror planes through it."""
    e = np.eye(3)
    return MirrorSymmetry(planes=((e[0], 0.0), (e[1], 0.0)), axes=((e[2], np.zeros(3)),))


def _bottle(rng: np.random.Generator):
    """A bottle standing on model z: a body, a shoulder and a neck, revolved (48 sections)."""
    import trimesh

    r, h = rng.uniform(0.025, 0.06), rng.uniform(0.15, 0.32)
    body, neck = rng.uniform(0.5, 0.7), rng.uniform(0.3, 0.45)
    profile = np.array([[0, 0], [r, 0], [r, body * h], [neck * r, (body + 0.2) * h], [neck * r, h], [0, h]], np.float64)
    return trimesh.creation.revolve(profile, sections=48), _revolution_symmetry()


def _vessel(rng: np.random.Generator, bowl: bool):
    """A thin-walled open vessel standing on model z, revolved (48 sections): a bowl (wide, shallow, flaring
    out) or a cup (straight, tall); walls 3-6 mm, the bottom as thick."""
    import trimesh

    if bowl:
        top = rng.uniform(0.06, 0.13)
        h, base = top * rng.uniform(0.4, 0.7), top * rng.uniform(0.4, 0.6)
    else:
        top = rng.uniform(0.03, 0.055)
        h, base = top * rng.uniform(1.6, 2.8), top * rng.uniform(0.8, 0.95)
    t = rng.uniform(0.003, 0.006)
    outer = [[0, 0], [base, 0], [top, h]]
    inner = [[top - t, h], [base - t, t], [0, t]]
    return trimesh.creation.revolve(np.array(outer + inner, np.float64), sections=48), _revolution_symmetry()


def _blob(rng: np.random.Generator):
    """An organic blob: an icosphere stretched to random semi-axes (3-12 cm) and bumped radially by
    three low-frequency waves (up to 15 %); no symmetry."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    u = np.asarray(sphere.vertices)
    bump = np.ones(len(u))
    for _ in range(3):
        k = rng.normal(size=3)
        bump += rng.uniform(0.04, 0.15) * np.sin(
            rng.uniform(1.5, 3.0) * u @ (k / np.linalg.norm(k)) + rng.uniform(0, 6.3)
        )
    semi = np.sort(rng.uniform(0.03, 0.12, 3))[::-1]
    return trimesh.Trimesh(u * bump[:, None] * semi, sphere.faces, process=False), MirrorSymmetry()


def random_shape(kind: str, rng: np.random.Generator):
    """A model of a shape family at a random size: (trimesh in metres, MirrorSymmetry).

    Parameters
    ----------
    kind : str
        ``box``, ``cube``, ``plate``, ``hex_prism``, ``tri_prism``, ``cone``, ``cylinder``, ``sphere`` or
        ``shape_sorter``, ``capsule``, ``can``, ``bottle``, ``blob``, ``bowl`` or ``cup``.
    rng : numpy.random.Generator
        Draws the size.
    """
    import trimesh

    if kind in ("box", "plate", "cube"):
        if kind == "box":
            a = rng.uniform(0.08, 0.40)
            size = np.array([a, max(0.03, a * rng.uniform(0.35, 0.9)), max(0.03, a * rng.uniform(0.2, 0.7))])
        elif kind == "plate":
            a = rng.uniform(0.12, 0.35)
            size = np.array([a, a * rng.uniform(0.5, 1.0), rng.uniform(0.008, 0.02)])
        else:
            size = np.full(3, rng.uniform(0.05, 0.20))
        return trimesh.creation.box(size), _box_symmetry()
    if kind in ("hex_prism", "tri_prism"):
        sections = 6 if kind == "hex_prism" else 3
        r, h = rng.uniform(0.025, 0.08), rng.uniform(0.04, 0.25)
        return trimesh.creation.cylinder(radius=r, height=h, sections=sections), _prism_symmetry(sections)
    if kind == "cone":
        r, h = rng.uniform(0.03, 0.10), rng.uniform(0.06, 0.30)
        mesh = trimesh.creation.cone(radius=r, height=h, sections=64)
        return mesh, MirrorSymmetry(axes=((np.array([0.0, 0.0, 1.0]), np.zeros(3)),))
    if kind == "cylinder":
        r, h = rng.uniform(0.025, 0.08), rng.uniform(0.05, 0.30)
        e = np.eye(3)
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=64)
        return mesh, MirrorSymmetry(planes=((e[2], 0.0),), axes=((e[2], np.zeros(3)),))
    if kind == "sphere":
        e = np.eye(3)
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=rng.uniform(0.03, 0.12))
        sym = MirrorSymmetry(
            planes=tuple((e[i], 0.0) for i in range(3)), axes=tuple((e[i], np.zeros(3)) for i in range(3))
        )
        return mesh, sym
    if kind == "capsule":
        r = rng.uniform(0.02, 0.06)
        mesh = trimesh.creation.capsule(height=rng.uniform(0.5, 3.0) * 2 * r, radius=r, count=[32, 32])
        return mesh, _revolution_symmetry()
    if kind == "can":  # tall and thin
        r = rng.uniform(0.02, 0.045)
        mesh = trimesh.creation.cylinder(radius=r, height=rng.uniform(3.0, 6.0) * r, sections=64)
        e = np.eye(3)
        return mesh, MirrorSymmetry(planes=((e[2], 0.0),), axes=((e[2], np.zeros(3)),))
    if kind == "bottle":
        return _bottle(rng)
    if kind == "blob":
        return _blob(rng)
    if kind in ("bowl", "cup"):
        return _vessel(rng, bowl=kind == "bowl")
    if kind == "shape_sorter":
        a = rng.uniform(0.12, 0.30)
        return _shape_sorter(np.array([a, a * rng.uniform(0.7, 1.0), rng.uniform(0.08, 0.18)]), rng)
    raise ValueError(f"no random shape of kind {kind!r}")
