"""The realistic scene profile's objects and images, shared by the cuboid and the sequence generators.

The cuboid models (boxes and cans, :mod:`plausible.pipeline.synth.cuboid_scenes`) as ``models/``
writes them (:func:`write_models`), their meshes and pybullet bodies (:func:`model_mesh`,
:func:`model_body`), the meshes and bodies of companions (:func:`shape_mesh`, :func:`shape_body`),
and the colour image under a room's light (:func:`realistic_rgb`). The profile's pure draws are
:mod:`plausible.pipeline.synth.realistic`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from plausible.datasets import bop_io
from plausible.pipeline.geometry import symmetry
from plausible.pipeline.geometry.transforms import make_transform
from plausible.pipeline.synth.cuboid_scenes import (
    BOXES_MM,
    CYLINDERS_MM,
    EXTRA_BOXES_MM,
    box_size_m,
    cylinder_dims_m,
    is_cylinder,
)
from plausible.pipeline.synth.distractors import Shape
from plausible.pipeline.synth.realistic import room_light
from plausible.workers.physics.collision_shapes import BodySpec

DENSITY_KG_M3 = 400.0  # every generated object's density
FRICTION = 0.6  # ... and friction


def model_ids(profile: str) -> list[int]:
    """The obj_ids a profile writes into ``models/``."""
    if profile == "tabletop":
        return list(BOXES_MM)
    return list(BOXES_MM) + list(EXTRA_BOXES_MM) + list(CYLINDERS_MM)


def model_mesh(obj_id: int):
    """The model's mesh (trimesh, metres) in its box-aligned frame: a box, or a cylinder along z."""
    import trimesh

    if is_cylinder(obj_id):
        r, h = cylinder_dims_m(obj_id)
        return trimesh.creation.cylinder(radius=r, height=h, sections=48)
    return trimesh.creation.box(box_size_m(obj_id))


def model_name(obj_id: int) -> str:
    """The model's name (``models_physics.json``)."""
    return {**BOXES_MM, **EXTRA_BOXES_MM, **CYLINDERS_MM}[obj_id][0]


def _sym4(R: np.ndarray) -> list:
    T = np.eye(4)
    T[:3, :3] = R
    return T.reshape(-1).tolist()


def model_symmetries(obj_id: int, R_mb: np.ndarray) -> dict:
    """``symmetries_discrete`` (and a cylinder's ``symmetries_continuous``) in the model frame."""
    if is_cylinder(obj_id):
        flip = R_mb @ np.diag([1.0, -1.0, -1.0]) @ R_mb.T  # upside down
        return {
            "symmetries_discrete": [_sym4(flip)],
            "symmetries_continuous": [{"axis": (R_mb @ [0.0, 0.0, 1.0]).tolist(), "offset": [0.0, 0.0, 0.0]}],
        }
    syms = [R_mb @ R @ R_mb.T for R in symmetry.box_symmetries(box_size_m(obj_id))[1:]]
    return {"symmetries_discrete": [_sym4(R) for R in syms]}


def write_models(root: Path, obj_ids=None, axes: dict | None = None) -> None:
    """``models/``: PLYs (mm, centred), models_info.json with symmetries, models_physics.json.

    ``obj_ids`` default to the tabletop boxes; ``axes`` (obj_id -> ``R_model_box``) turns a
    model's mesh (and its symmetries) against the box's axes.
    """
    info, phys = {}, {}
    for obj_id in list(BOXES_MM) if obj_ids is None else obj_ids:
        R_mb = np.eye(3) if axes is None else axes[obj_id]
        mesh = model_mesh(obj_id)
        if is_cylinder(obj_id):
            r, h = cylinder_dims_m(obj_id)
            volume = float(np.pi * r * r * h)
        else:
            volume = float(np.prod(box_size_m(obj_id)))
        if axes is not None:
            mesh.apply_transform(make_transform(R_mb, np.zeros(3)))
        bop_io.save_mesh(bop_io.model_path(root, obj_id), mesh)
        lo, hi = mesh.bounds * 1000.0
        size = hi - lo
        entry = {
            "diameter": float(np.max(np.linalg.norm(mesh.vertices[:, None] - mesh.vertices[None], axis=-1)) * 1000.0),
            "min_x": float(lo[0]),
            "min_y": float(lo[1]),
            "min_z": float(lo[2]),
            "size_x": float(size[0]),
            "size_y": float(size[1]),
            "size_z": float(size[2]),
        }
        if obj_ids is None:  # the tabletop profile's files, exactly as they always were
            size_mm = np.array(BOXES_MM[obj_id][1:])
            entry = {"diameter": float(np.linalg.norm(size_mm))}
            entry.update({f"min_{a}": -size_mm[i] / 2 for i, a in enumerate("xyz")})
            entry.update({f"size_{a}": size_mm[i] for i, a in enumerate("xyz")})
        info[obj_id] = {**entry, **model_symmetries(obj_id, R_mb)}
        phys[obj_id] = {
            "name": model_name(obj_id),
            "mass_kg": float(volume * DENSITY_KG_M3),
            "friction": FRICTION,
            "restitution": 0.0,
        }
    bop_io.save_models_info(root / "models" / "models_info.json", info)
    bop_io.save_models_physics(root / "models" / "models_physics.json", phys)


def model_body(obj_id: int) -> BodySpec:
    """The pybullet body of cuboid model ``obj_id``: an exact box, or a can's convex hull."""
    if is_cylinder(obj_id):
        return shape_body(model_mesh(obj_id), model_shape(obj_id))
    size = box_size_m(obj_id)
    return BodySpec(size / 2, None, np.zeros(3), float(np.prod(size) * DENSITY_KG_M3), FRICTION, 0.0)


def shape_mesh(shape: Shape):
    """The trimesh (metres, centred) of a :class:`~plausible.pipeline.synth.distractors.Shape`
    (a sphere as an icosphere of 320 faces)."""
    import trimesh

    if shape.kind == "box":
        return trimesh.creation.box(shape.dims_m)
    if shape.kind == "cylinder":
        return trimesh.creation.cylinder(radius=shape.dims_m[0], height=shape.dims_m[1], sections=40)
    return trimesh.creation.icosphere(subdivisions=2, radius=shape.dims_m[0])


def shape_body(mesh, shape: Shape) -> BodySpec:
    """A pybullet body for a shape and its ``mesh``: an exact box, else the mesh's convex hull
    (400 kg/m^3, friction 0.6)."""
    mass = float(mesh.volume) * DENSITY_KG_M3
    if shape.kind == "box":
        return BodySpec(np.asarray(shape.dims_m) / 2, None, np.zeros(3), mass, FRICTION, 0.0)
    return BodySpec(None, np.asarray(mesh.convex_hull.vertices, np.float64), np.zeros(3), mass, FRICTION, 0.0)


def model_shape(obj_id: int) -> Shape:
    """The :class:`~plausible.pipeline.synth.distractors.Shape` of cuboid model ``obj_id``."""
    if is_cylinder(obj_id):
        return Shape("cylinder", cylinder_dims_m(obj_id))
    return Shape("box", tuple(box_size_m(obj_id)))


def realistic_rgb(renderer, intr, T_world_cam, meshes, colors, T_all, rng, sigma: float, light=None) -> np.ndarray:
    """The colour image (h, w, 3) uint8 of ``meshes`` (trimesh, m) at ``T_all`` (k, 4, 4) in their
    ``colors`` (k RGB in [0, 1]): a room's light from above casting shadows (``light``, or one
    drawn by :func:`room_light`), a weaker one at the camera, ambient light, and sensor noise of
    ``sigma`` (of 255)."""
    T_light, intensity = room_light(rng) if light is None else light
    scene = renderer.make_scene(
        meshes,
        intr,
        T_world_cam,
        with_table=False,
        colors=colors,
        ambient=0.12,
        light_intensity=0.6,
        lights=((T_light, intensity),),
    )
    rgb, _ = renderer.render_rgbd(scene, T_all, shadows=True)
    noisy = rgb.astype(np.float64) + rng.normal(0.0, sigma, rgb.shape)
    return np.clip(np.round(noisy), 0, 255).astype(np.uint8)
