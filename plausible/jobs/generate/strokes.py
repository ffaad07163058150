"""Synthetic stroke-annotated BOP datasets: real pybullet_data meshes and primitives on a table,
noisy RGB-D, and a simulated annotator's strokes.

Objects: the meshes that ship with pybullet (duck, teddy, mug, lego, bunny, a random_urdfs
object, ...) and primitives (box, cylinder, sphere). Each mesh is remeshed into one closed
outer surface (pybullet's meshes are unions of overlapping parts with internal faces), scaled
to a household size and centred on its bounding box. Scenes hold 1 to 3 objects dropped in a
resting pose (trimesh's stable poses, then settled by pybullet) with gaps between them; each
image is rendered with pyrender (colour, clean depth, per-object masks) and the depth degraded
by :mod:`plausible.pipeline.synth.depth_noise`. Every object seen whole enough gets an annotation from
:mod:`plausible.pipeline.synth.annotator`: at most 6 strokes, symmetry strokes only for objects with mirror
planes. The dataset also holds what the BOP toolkit's evaluation reads: ``camera.json``,
``models_eval/``, the instance masks ``mask/`` and ``mask_visib/`` and ``scene_gt_info.json``.

Profiles (``PROFILES``, ``--profile``): ``realistic`` (the command line's default) puts the camera
0.7-1.5 m from the scene and draws every model at a random size of its shape family, 5-40 cm
(:mod:`plausible.jobs.generate.shapes`: boxes, cubes, plates, prisms, cones, a shape sorter, ...);
``multiview`` adds 2-4 posed views around the table per scene, strokes on the first only (the
others are there to be fused); ``anyview`` puts the camera 0.7-1.3 m away at 35-70 deg and adds
capsules, tall cans, bottles and organic blobs; ``anyview_multi`` gives it 4 views per scene from
cameras drawn independently (any azimuth); ``careless`` (and ``careless_multi``, 4 views) is closer to other
people's annotations: outlines 5-15 px off, broken and overshooting, most objects lying, and more of the
hard families (lying cylinders, prisms, mugs, cups, bowls, blobs); ``close`` (the dataclass defaults)
is the earlier 0.4-0.6 m view of fixed-size objects.

Run ``plausible generate strokes --out DIR --annotations 50`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io, strokes_io
from plausible.jobs.common import cli
from plausible.jobs.generate import bop_scene
from plausible.jobs.generate import shapes as synth_shapes
from plausible.jobs.generate.bop_scene import DEPTH_SCALE
from plausible.pipeline.geometry import box_faces, camera
from plausible.pipeline.geometry.mesh import is_watertight
from plausible.pipeline.geometry.transforms import (
    invert_transform,
    make_transform,
    matrix_to_pose7,
    pose7_to_matrix,
    rpy_to_matrix,
)
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth import annotator, depth_noise, mirror_symmetry
from plausible.pipeline.synth.remesh import remesh_closed
from plausible.pipeline.synth.views import look_at, touches_border

# kind -> (file under pybullet_data, target diameter m, the model axis that is up when it stands).
MESH_KINDS = {
    "duck": ("duck.obj", 0.13, "+y"),
    "teddy": ("teddy2_VHACD_CHs.obj", 0.16, "+y"),
    "mug": ("objects/mug.obj", 0.13, "+z"),
    "lego": ("lego/lego.obj", 0.09, "+y"),
    "bunny": ("bunny.obj", 0.13, "+z"),
    "random_urdf": ("random_urdfs/000/000.obj", 0.11, "+z"),
    "prism": ("toys/prism.obj", 0.11, "+z"),
}
PRIMITIVE_UP = {"box": "+z", "cylinder": "+z", "sphere": "+z"} | {k: "+z" for k in synth_shapes.SHAPE_KINDS}
PRIMITIVE_KINDS = {"box": (0.10, 0.07, 0.05), "cylinder": (0.035, 0.11), "sphere": (0.04,)}  # sizes (m)
ALL_KINDS = tuple(PRIMITIVE_KINDS) + synth_shapes.SHAPE_KINDS + tuple(MESH_KINDS)
DEFAULT_KINDS = ("box", "cylinder", "sphere", "duck", "teddy", "mug", "lego", "bunny", "random_urdf")
# The realistic profile's models: several boxes (one size each), every shape family, concave toys.
REALISTIC_KINDS = (
    "box", "box", "box", "cube", "cube", "plate", "hex_prism", "tri_prism", "cone", "cylinder", "sphere",
    "shape_sorter", "mug", "duck", "teddy", "bunny", "lego",
)  # fmt: skip

DENSITY_KG_M3 = 400.0
FRICTION = 0.7


@dataclass(frozen=True)
class StrokeGeneratorConfig:
    """Options of the generator."""

    annotations: int = 50  # stop once this many objects are annotated
    kinds: tuple = DEFAULT_KINDS  # object kinds; one model each
    objects_per_scene: tuple = (1, 3)  # inclusive range
    images_per_scene: int = 1
    seed: int = 0
    width: int = 640
    height: int = 480
    camera_distance_m: tuple = (0.4, 0.6)  # camera to scene centre
    camera_elevation_deg: tuple = (35.0, 60.0)  # above the table
    gap_m: tuple = (0.03, 0.07)  # free space between neighbouring objects' footprints
    min_visible_fraction: float = 0.8  # objects less visible than this are not annotated
    min_pixels: int = 400  # ... nor objects smaller than this in the image
    model_resolution: float = 1.0 / 70.0  # remeshing voxel as a share of the diameter
    model_faces: int = 8000  # remeshed models are decimated to about this many triangles
    upright: float = 0.75  # probability that an object stands the way it is made to stand (a mug on
    #                        its base); otherwise it rests in a random stable pose (a mug on its side)
    rgb_noise: float = 3.0  # std of the colour noise (8-bit levels)
    random_sizes: bool = False  # each model at a random size of its family (synth_shapes), else the fixed sizes
    layout_half_m: float = 0.12  # objects are placed within this of the scene centre (x and y)
    look_at_height_m: float | None = 0.04  # the cameras aim this high above the table (None: the objects' mean
    #                                        centre height)
    views_per_scene: tuple | None = None  # (lo, hi): that many views around the table, strokes on the first
    #                                       only (the others for fusion); None: images_per_scene, all annotated
    view_azimuths: str = "around"  # "around": the views spread evenly around the scene (+-20 deg); "random":
    #                                each view's azimuth drawn on its own, anywhere
    annotator: annotator.AnnotatorConfig = annotator.AnnotatorConfig()  # how the simulated person draws
    profile: str = "close"  # the name recorded in dataset_info.json


# Named generator configurations. ``close`` (the dataclass defaults): the camera 0.4-0.6 m from the
# scene, fixed-size objects. ``realistic`` (the command line's default): a robot head camera 0.7-1.5 m
# away, every shape family at 5-40 cm, boxes lying on any face. ``multiview``: realistic scenes seen from
# 2-4 views around the table, strokes on the first.
PROFILES = {
    "close": StrokeGeneratorConfig(),
    "realistic": StrokeGeneratorConfig(
        kinds=REALISTIC_KINDS,
        camera_distance_m=(0.7, 1.5),
        camera_elevation_deg=(30.0, 60.0),
        random_sizes=True,
        layout_half_m=0.3,
        look_at_height_m=None,
        upright=0.5,
        min_pixels=250,
        profile="realistic",
    ),
}
PROFILES["multiview"] = replace(PROFILES["realistic"], views_per_scene=(2, 4), profile="multiview")
# ``anyview``: the camera 0.7-1.3 m away at 35-70 deg, any azimuth, and the families the realistic profile
# lacks (capsules, tall cans, bottles, organic blobs) besides its own; ``anyview_multi``: 4 views of each
# scene, each camera drawn on its own (any azimuth), strokes on the first.
ANYVIEW_KINDS = REALISTIC_KINDS + ("capsule", "can", "bottle", "blob", "blob", "cylinder")
PROFILES["anyview"] = replace(
    PROFILES["realistic"],
    kinds=ANYVIEW_KINDS,
    camera_distance_m=(0.7, 1.3),
    camera_elevation_deg=(35.0, 70.0),
    profile="anyview",
)
PROFILES["anyview_multi"] = replace(
    PROFILES["anyview"], views_per_scene=(4, 4), view_azimuths="random", profile="anyview_multi"
)
# ``careless``: closer to other people's annotations. A careless annotator (``annotator.SLOPPY``: outlines
# 5-15 px off, broken in two, overshooting), most objects lying in any stable pose (cylinders and prisms on
# their side, mugs, cups and bowls tipped), more of the families that are hard to complete (lying
# cylinders, prisms, mugs, cups, bowls, blobs, the bunny, the shape sorter); ``careless_multi``: 4 views of
# each scene from independent cameras, strokes on the first.
CARELESS_KINDS = ANYVIEW_KINDS + (
    "hex_prism", "tri_prism", "mug", "cup", "cup", "bowl", "bowl", "bunny", "blob", "shape_sorter", "cylinder",
)  # fmt: skip
PROFILES["careless"] = replace(
    PROFILES["anyview"],
    kinds=CARELESS_KINDS,
    camera_distance_m=(0.7, 1.5),
    camera_elevation_deg=(30.0, 65.0),
    upright=0.35,
    annotator=annotator.SLOPPY,
    profile="careless",
)
PROFILES["careless_multi"] = replace(
    PROFILES["careless"], views_per_scene=(4, 4), view_azimuths="random", profile="careless_multi"
)


def camera_matrix(width: int, height: int) -> np.ndarray:
    """(3, 3) K of a Kinect-like camera (572.4 px focal length at 640 px wide), centred."""
    f = 572.4 * width / 640.0
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f * 573.6 / 572.4, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------- models
def _decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric decimation (open3d); the input is returned when the result is not closed."""
    if len(faces) <= target:
        return vertices, faces
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    d = m.simplify_quadric_decimation(target_number_of_triangles=int(target))
    d.remove_degenerate_triangles()
    d.remove_unreferenced_vertices()
    v, f = np.asarray(d.vertices), np.asarray(d.triangles, np.int64)
    return (v, f) if is_watertight(f) else (vertices, faces)


def build_model(
    kind: str, cfg: StrokeGeneratorConfig, rng: np.random.Generator, size_rng: np.random.Generator | None = None
):
    """A model of ``kind``: (trimesh in metres centred on its bounding box, MirrorSymmetry).

    ``rng`` drives remeshing and symmetry detection; ``size_rng`` (default ``rng``) draws the size when
    ``cfg.random_sizes``.
    """
    import trimesh

    e = np.eye(3)
    size_rng = rng if size_rng is None else size_rng
    if cfg.random_sizes and kind not in MESH_KINDS:
        mesh, sym = synth_shapes.random_shape(kind, size_rng)
        if len(mesh.faces) > cfg.model_faces:  # the voxel-built shape sorter
            mesh = trimesh.Trimesh(*_decimate(mesh.vertices, mesh.faces, cfg.model_faces), process=False)
    elif kind in synth_shapes.SHAPE_KINDS:
        raise ValueError(f"kind {kind!r} needs random_sizes (the realistic profile)")
    elif kind == "box":
        mesh = trimesh.creation.box(PRIMITIVE_KINDS["box"])
        sym = mirror_symmetry.MirrorSymmetry(planes=tuple((e[i], 0.0) for i in range(3)))
    elif kind == "cylinder":
        r, h = PRIMITIVE_KINDS["cylinder"]
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=64)
        sym = mirror_symmetry.MirrorSymmetry(planes=((e[2], 0.0),), axes=((e[2], np.zeros(3)),))
    elif kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=4, radius=PRIMITIVE_KINDS["sphere"][0])
        sym = mirror_symmetry.MirrorSymmetry(
            planes=tuple((e[i], 0.0) for i in range(3)), axes=tuple((e[i], np.zeros(3)) for i in range(3))
        )
    elif kind in MESH_KINDS:
        import pybullet_data

        rel, diameter, _ = MESH_KINDS[kind]
        if cfg.random_sizes:
            diameter = float(size_rng.uniform(*synth_shapes.MESH_DIAMETER_M))
        raw = trimesh.load(Path(pybullet_data.getDataPath()) / rel, force="mesh")
        raw.apply_scale(diameter / np.linalg.norm(raw.extents))
        v, f = remesh_closed(raw.vertices, raw.faces, diameter * cfg.model_resolution, rng)
        v, f = _decimate(v, f, cfg.model_faces)
        mesh = trimesh.Trimesh(v, f, process=False)
        sym = None
    else:
        raise ValueError(f"unknown object kind {kind!r}; choose from {list(ALL_KINDS)}")
    mesh.apply_translation(-0.5 * (mesh.bounds[0] + mesh.bounds[1]))
    if sym is None:
        sym = mirror_symmetry.detect_mirror_symmetry(mesh.vertices, mesh.faces, rng)
    return mesh, sym


def _diameter(vertices: np.ndarray) -> float:
    from scipy.spatial import ConvexHull
    from scipy.spatial.distance import pdist

    hv = vertices[ConvexHull(vertices).vertices]
    return float(pdist(hv).max())


def write_models(root: Path, models: dict[int, tuple]) -> None:
    """``models/``: PLY (mm), models_info.json, models_physics.json (name = kind)."""
    info, phys = {}, {}
    for obj_id, (kind, mesh, _sym) in models.items():
        bop_io.save_mesh(bop_io.model_path(root, obj_id), mesh)
        lo, size = mesh.bounds[0] * 1000.0, (mesh.bounds[1] - mesh.bounds[0]) * 1000.0
        info[obj_id] = {
            "diameter": _diameter(np.asarray(mesh.vertices)) * 1000.0,
            "min_x": lo[0],
            "min_y": lo[1],
            "min_z": lo[2],
            "size_x": size[0],
            "size_y": size[1],
            "size_z": size[2],
        }
        if kind in synth_shapes.REVOLUTION_KINDS:
            info[obj_id]["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
        phys[obj_id] = {
            "name": kind,
            "mass_kg": float(abs(mesh.volume)) * DENSITY_KG_M3,
            "friction": FRICTION,
            "restitution": 0.0,
        }
    bop_io.save_models_info(root / "models" / "models_info.json", info)
    bop_io.save_models_physics(root / "models" / "models_physics.json", phys)


# --------------------------------------------------------------------------- scenes
def _up(kind: str) -> str:
    return MESH_KINDS[kind][2] if kind in MESH_KINDS else PRIMITIVE_UP[kind]


def _up_rpy(up: str) -> np.ndarray:
    """(3,) roll, pitch, yaw (rad) that turn model axis ``up`` (``"+x"``, ``"-z"``, ...) to world z:
    the opposite face down (:data:`plausible.pipeline.geometry.box_faces.FACE_DOWN_RP`)."""
    down = ("-" if up[0] == "+" else "+") + up[1]
    return np.array([*box_faces.FACE_DOWN_RP[down], 0.0], np.float64)


def _resting_rotation(mesh, up: str, upright: float, rng: np.random.Generator) -> np.ndarray:
    """A resting orientation with a random yaw: standing on its base (model axis ``up`` turned to
    world z) with probability ``upright``, else one of trimesh's stable poses (by probability)."""
    yaw = rpy_to_matrix(np.array([0.0, 0.0, rng.uniform(0, 2 * np.pi)]))
    if rng.random() < upright:
        return yaw @ rpy_to_matrix(_up_rpy(up))
    try:
        transforms, probs = mesh.compute_stable_poses(n_samples=1, threshold=0.02)
    except Exception:
        transforms, probs = [np.eye(4)], [1.0]
    if len(transforms) == 0:
        transforms, probs = [np.eye(4)], [1.0]
    probs = np.asarray(probs, np.float64)
    k = int(rng.choice(len(transforms), p=probs / probs.sum()))
    R = np.asarray(transforms[k])[:3, :3]
    return yaw @ R


def _layout(meshes: list, ups: list, rng: np.random.Generator, cfg: StrokeGeneratorConfig) -> np.ndarray | None:
    """Initial world poses (m, 4, 4): resting orientations, footprints apart by ``gap_m``."""
    Ts, xy, radii = [], [], []
    for mesh, up in zip(meshes, ups):
        R = _resting_rotation(mesh, up, cfg.upright, rng)
        v = np.asarray(mesh.vertices) @ R.T
        radius = float(np.linalg.norm(v[:, :2] - v[:, :2].mean(axis=0), axis=1).max())
        for _ in range(200):
            p = rng.uniform(-cfg.layout_half_m, cfg.layout_half_m, 2)
            if all(np.linalg.norm(p - q) > radius + r + rng.uniform(*cfg.gap_m) for q, r in zip(xy, radii)):
                break
        else:
            return None
        t = np.array([p[0] - v[:, 0].mean(), p[1] - v[:, 1].mean(), -v[:, 2].min() + 0.001])
        xy.append(p)
        radii.append(radius)
        Ts.append(make_transform(R, t))
    return np.stack(Ts)


def _settle(world, meshes: list, T0: np.ndarray):
    from plausible.workers.physics.collision_shapes import BodySpec

    specs = []
    for mesh in meshes:
        hull = mesh.convex_hull
        specs.append(
            BodySpec(
                None,
                np.asarray(hull.vertices, np.float64),
                np.asarray(mesh.center_mass, np.float64),
                float(abs(mesh.volume)) * DENSITY_KG_M3,
                FRICTION,
                0.0,
            )
        )
    world.set_bodies(specs)
    states, ok, _ = world.project(matrix_to_pose7(T0))
    T = pose7_to_matrix(states)
    # Snap each object onto the table (pybullet leaves millimetre gaps or penetrations).
    for i, mesh in enumerate(meshes):
        zmin = float((np.asarray(mesh.vertices) @ T[i, :3, :3].T + T[i, :3, 3])[:, 2].min())
        T[i, 2, 3] -= zmin
    moved = float(np.max(np.linalg.norm(T[:, :2, 3] - T0[:, :2, 3], axis=1)))
    return T, ok and moved < 0.05


def _draw_eye(rng: np.random.Generator, cfg: StrokeGeneratorConfig, centre: np.ndarray, azimuth: float | None):
    """A camera position (3,) m, world frame: at ``cfg.camera_distance_m`` from ``centre`` and
    ``cfg.camera_elevation_deg`` above the table, at a random azimuth (or ``azimuth`` +- 0.35 rad)."""
    if azimuth is None:
        az = rng.uniform(0, 2 * np.pi)
    else:
        az = azimuth + rng.uniform(-0.35, 0.35)
    el = np.deg2rad(rng.uniform(*cfg.camera_elevation_deg))
    dist = rng.uniform(*cfg.camera_distance_m)
    return centre + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


@dataclass
class _Run:
    """What a run of the generator writes into and counts, scene by scene."""

    root: Path  # the dataset folder being written
    models: dict  # obj_id -> (kind, trimesh, MirrorSymmetry)
    world: object  # plausible.workers.physics.world.PhysicsWorld
    renderer: object  # plausible.workers.rendering.Renderer
    K: np.ndarray  # (3, 3)
    intr: camera.Intrinsics
    cfg: StrokeGeneratorConfig
    annotator: annotator.AnnotatorConfig = field(default_factory=annotator.AnnotatorConfig)
    targets: list = field(default_factory=list)  # test_targets_bop19.json rows
    n_ann: int = 0  # objects annotated so far
    meta: dict = field(default_factory=dict)  # dataset_info.json's scenes


def generate(out: str | Path, cfg: StrokeGeneratorConfig = StrokeGeneratorConfig(), progress: bool = True) -> Path:
    """Write a stroke-annotated dataset to ``out`` (replaced if it exists) and return its path.

    Built in a temporary folder beside ``out`` and renamed into place: the models, then scenes
    (:func:`_scene`) until ``cfg.annotations`` objects are annotated, then the targets and
    ``dataset_info.json``.
    """
    from plausible.workers.physics.world import PhysicsWorld
    from plausible.workers.rendering import Renderer

    out = Path(out)
    t_start = time.perf_counter()
    with atomic.atomic_dir(out) as tmp:
        models = build_models(cfg, progress)
        write_models(tmp, models)
        bop_io.save_models_eval(tmp)
        world = PhysicsWorld(PhysicsConfig.plain(max_time_s=2.0, rest_linear_m_s=0.002, rest_angular_rad_s=0.01))
        renderer = Renderer(cfg.width, cfg.height)
        K = camera_matrix(cfg.width, cfg.height)
        bop_io.save_camera_json(tmp / "camera.json", bop_io.DatasetCamera(K, cfg.width, cfg.height, DEPTH_SCALE))
        intr = camera.Intrinsics.from_K(K, cfg.width, cfg.height)
        run = _Run(tmp, models, world, renderer, K, intr, cfg, cfg.annotator)
        scene_id = 0
        while run.n_ann < cfg.annotations:
            scene_id += 1
            if scene_id > 20 * cfg.annotations + 20:
                raise RuntimeError("could not place enough annotatable objects; check the generator options")
            _scene(run, scene_id, progress)
        world.close()
        renderer.close()
        bop_io.save_targets(tmp / "test_targets_bop19.json", run.targets)
        atomic.write_json(tmp / "dataset_info.json", _dataset_info(out.name, run, time.perf_counter() - t_start))
    return out


def build_models(cfg: StrokeGeneratorConfig, progress: bool = False) -> dict[int, tuple]:
    """One model per kind of ``cfg.kinds``, obj_id from 1 in that order: (kind, trimesh, MirrorSymmetry),
    each from its own seeds (:func:`build_model`)."""
    models = {}
    for obj_id, kind in enumerate(cfg.kinds, start=1):
        mesh, sym = build_model(
            kind,
            cfg,
            np.random.default_rng([cfg.seed, 1000 + obj_id]),
            np.random.default_rng([cfg.seed, 2000 + obj_id]),
        )
        models[obj_id] = (kind, mesh, sym)
        if progress:
            print(
                f"model {obj_id} {kind:12s} {len(mesh.faces):6d} faces, mirror planes {len(sym.planes)}, "
                f"axes {len(sym.axes)}",
                file=sys.stderr,
            )
    return models


def _scene(run: _Run, scene_id: int, progress: bool) -> None:
    """Scene ``scene_id``, from its own seed: objects drawn and settled (:func:`_settled_objects`),
    colours, then its views (:func:`_view`), each written with its annotations (:func:`_annotate`);
    nothing when the objects do not settle or no view shows them all inside the image."""
    cfg = run.cfg
    rng = np.random.default_rng([cfg.seed, scene_id])
    drawn = _settled_objects(run, rng)
    if drawn is None:
        return
    ids, T_world_obj = drawn
    colors = [tuple(rng.uniform(0.25, 0.95, 3)) for _ in ids]
    centre = T_world_obj[:, :3, 3].mean(axis=0)
    if cfg.look_at_height_m is not None:
        centre[2] = cfg.look_at_height_m
    multiview = cfg.views_per_scene is not None
    n_views, az0 = cfg.images_per_scene, 0.0
    if multiview:
        n_views = int(rng.integers(cfg.views_per_scene[0], cfg.views_per_scene[1] + 1))
        az0 = rng.uniform(0, 2 * np.pi)
    scene = bop_scene.BopScene(run.root / "test" / f"{scene_id:06d}", run.K, run.renderer, run.intr)
    stroke_files = []
    for im_id in range(n_views):
        if run.n_ann >= cfg.annotations and not (multiview and scene.cameras):
            break
        around = multiview and cfg.view_azimuths == "around"
        azimuth = az0 + 2 * np.pi * im_id / n_views if around else None
        view = _view(run, rng, ids, colors, T_world_obj, centre, azimuth)
        if view is None:
            continue
        image, clean_m = view
        scene.write_image(im_id, image)
        run.targets += [{"scene_id": scene_id, "im_id": im_id, "obj_id": i, "inst_count": 1} for i in ids]
        strokes_here = not (multiview and len(scene.cameras) > 1)  # strokes on the scene's first view only
        anns = _annotate(run, scene_id, im_id, image, clean_m) if strokes_here else []
        if anns:
            stroke_files.append(strokes_io.StrokeFile(scene_id, im_id, tuple(anns)))
    if not scene.cameras:
        return
    scene.write_json()
    for sf in stroke_files:
        strokes_io.save_strokes(strokes_io.strokes_path(run.root, sf.scene_id, sf.im_id), sf)
    kinds = [run.models[i][0] for i in ids]
    run.meta[str(scene_id)] = {"kinds": kinds, "obj_ids": ids}
    if progress:
        print(f"scene {scene_id:6d} objects {kinds} annotations so far {run.n_ann}", file=sys.stderr)


def _settled_objects(run: _Run, rng: np.random.Generator) -> tuple[list[int], np.ndarray] | None:
    """The scene's objects (``cfg.objects_per_scene`` distinct models) and their settled poses
    (m, 4, 4), from at most 20 layouts (:func:`_layout`, :func:`_settle`); None when none settles."""
    cfg = run.cfg
    obj_ids = sorted(run.models)
    n_obj = int(rng.integers(cfg.objects_per_scene[0], cfg.objects_per_scene[1] + 1))
    ids = [int(i) for i in rng.choice(obj_ids, size=min(n_obj, len(obj_ids)), replace=False)]
    meshes = [run.models[i][1] for i in ids]
    for _ in range(20):
        T0 = _layout(meshes, [_up(run.models[i][0]) for i in ids], rng, cfg)
        if T0 is None:
            continue
        T_world_obj, ok = _settle(run.world, meshes, T0)
        if ok:
            return ids, T_world_obj
    return None


def _view(
    run: _Run, rng, ids: list[int], colors: list, T_world_obj: np.ndarray, centre: np.ndarray, azimuth
) -> tuple[bop_scene.SceneImage, np.ndarray] | None:
    """One image of the scene (the true extrinsics written) and its clean depth (h, w) m: a camera
    aimed at ``centre`` (:func:`_draw_eye`) redrawn until no object touches the image border (at
    most 50 tries; None then), its colour and clean depth rendered, then the depth noise and the
    colour noise drawn."""
    meshes = [run.models[i][1] for i in ids]
    renderer, intr, cfg = run.renderer, run.intr, run.cfg
    for _ in range(50):
        T_world_cam = look_at(_draw_eye(rng, cfg, centre, azimuth), centre)
        rgb, clean = renderer.render_rgbd(renderer.make_scene(meshes, intr, T_world_cam, colors=colors), T_world_obj)
        masks = bop_scene.object_masks(renderer, meshes, intr, T_world_cam, T_world_obj, clean)
        if not any(touches_border(sil) for sil, _ in masks):
            break
    else:
        return None
    noisy = depth_noise.apply_depth_noise(clean, rng)
    rgb_noisy = np.clip(rgb.astype(np.float64) + rng.normal(0, cfg.rgb_noise, rgb.shape), 0, 255).astype(np.uint8)
    return bop_scene.SceneImage(rgb_noisy, noisy, T_world_cam, T_world_cam, ids, meshes, T_world_obj, masks), clean


def _annotate(run: _Run, scene_id: int, im_id: int, image: bop_scene.SceneImage, clean_m: np.ndarray) -> list:
    """The annotations of an image's objects seen whole enough (``cfg.min_pixels``,
    ``cfg.min_visible_fraction``) while fewer than ``cfg.annotations`` are drawn: at most 6
    strokes each (:func:`plausible.pipeline.synth.annotator.annotate_object`), from the object's
    own seed, symmetry strokes on its mirror planes in view, lifted on the clean depth ``clean_m``."""
    cfg = run.cfg
    T_cam_world = invert_transform(image.T_world_cam)
    points_cam = camera.organized_cloud(clean_m, run.intr)
    anns = []
    for k, (i, (sil, vis)) in enumerate(zip(image.obj_ids, image.masks)):
        n_all, n_vis = int(sil.sum()), int(vis.sum())
        if run.n_ann >= cfg.annotations or n_vis < cfg.min_pixels or n_vis < cfg.min_visible_fraction * n_all:
            continue
        T_co = T_cam_world @ image.T_world_obj[k]
        arng = np.random.default_rng([cfg.seed, scene_id, im_id, k])
        planes = mirror_symmetry.view_planes(run.models[i][2], T_co)
        drawn = annotator.annotate_object(vis, points_cam, planes, T_co[:3, 3], arng, run.annotator)
        strokes = tuple(strokes_io.Stroke(kind, uv) for kind, uv in drawn)
        anns.append(strokes_io.Annotation(f"{scene_id:06d}_{im_id:06d}_{len(anns):02d}", strokes, i))
        run.n_ann += 1
    return anns


def _dataset_info(name: str, run: _Run, seconds: float) -> dict:
    """``dataset_info.json``: the generator's options, the models' kinds and each scene's objects."""
    cfg = run.cfg
    return {
        "name": name,
        "description": "plausible synthetic stroke-annotated scenes: pybullet_data meshes and primitives on a "
        "table, Kinect-like depth noise, simulated annotator strokes",
        "generator": {
            "seed": cfg.seed,
            "annotations": run.n_ann,
            "kinds": list(cfg.kinds),
            "objects_per_scene": list(cfg.objects_per_scene),
            "images_per_scene": cfg.images_per_scene,
            "views_per_scene": list(cfg.views_per_scene) if cfg.views_per_scene else None,
            "profile": cfg.profile,
            "camera_distance_m": list(cfg.camera_distance_m),
            "camera_elevation_deg": list(cfg.camera_elevation_deg),
            "view_azimuths": cfg.view_azimuths,
            "width": cfg.width,
            "height": cfg.height,
            "seconds": round(seconds, 1),
        },
        "models": {str(i): run.models[i][0] for i in sorted(run.models)},
        "scenes": run.meta,
    }


def build_parser(prog: str = "plausible generate strokes") -> argparse.ArgumentParser:
    """The generator's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--out", required=True, help="dataset directory to write (replaced if present)")
    ap.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        default="realistic",
        help="realistic: camera 0.7-1.5 m, every shape family at 5-40 cm; close: 0.4-0.6 m, fixed sizes (the "
        "earlier default); multiview: realistic with 2-4 views around each scene, strokes on the first; anyview: "
        "camera 0.7-1.3 m at 35-70 deg, more families (capsules, cans, bottles, blobs); anyview_multi: anyview "
        "with 4 views per scene from cameras drawn independently; careless: a careless annotator (outlines 5-15 px "
        "off, broken, overshooting), most objects lying, more mugs, cups, bowls, prisms, lying cylinders and "
        "blobs; careless_multi: careless with 4 views per scene",
    )
    ap.add_argument("--annotations", type=int, default=50, help="annotated objects to generate")
    ap.add_argument("--kinds", default=None, help="comma-separated subset of " + ",".join(ALL_KINDS))
    ap.add_argument("--objects-per-scene", default=None, help="range 'lo-hi' (default: the profile's)")
    ap.add_argument("--images-per-scene", type=int, default=None, help="views rendered of each scene, all annotated")
    ap.add_argument(
        "--views-per-scene", default=None, help="range 'lo-hi': views around the table, strokes on the first"
    )
    ap.add_argument("--width", type=int, default=640, help="image width (px)")
    ap.add_argument("--height", type=int, default=480, help="image height (px)")
    cli.add_seed(ap, "the seed of random draws (per-scene streams derive from it)")
    return ap


def config_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> StrokeGeneratorConfig:
    """The profile's configuration with the arguments' changes (``ap.error`` on unknown kinds,
    kinds the profile cannot size, or a malformed range)."""
    d = PROFILES[args.profile]
    kinds = d.kinds if args.kinds is None else tuple(k.strip() for k in args.kinds.split(",") if k.strip())
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        ap.error(f"unknown kinds {bad}; choose from {list(ALL_KINDS)}")
    if not d.random_sizes and any(k in synth_shapes.SHAPE_KINDS for k in kinds):
        ap.error(f"kinds {list(synth_shapes.SHAPE_KINDS)} need a profile with random sizes (not close)")
    scale = args.width / 640.0
    cfg = replace(
        d,
        annotations=args.annotations,
        kinds=kinds,
        seed=args.seed,
        width=args.width,
        height=args.height,
        min_pixels=int(d.min_pixels * scale**2),
    )
    if args.objects_per_scene:
        cfg = replace(cfg, objects_per_scene=cli.int_range(ap, args.objects_per_scene, "--objects-per-scene"))
    if args.images_per_scene:
        cfg = replace(cfg, images_per_scene=args.images_per_scene, views_per_scene=None)
    if args.views_per_scene:
        cfg = replace(cfg, views_per_scene=cli.int_range(ap, args.views_per_scene, "--views-per-scene"))
    return cfg


def run_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace, progress: bool) -> int:
    """Generate the dataset the arguments describe and say where it is."""
    path = generate(args.out, config_from_args(ap, args), progress=progress)
    print(f"wrote {path}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible generate strokes") -> int:
    """Command line: ``plausible generate strokes --out DIR [--profile realistic] [--annotations N] ...``
    (``-q``: no progress lines)."""
    ap = build_parser(prog)
    return cli.run_main(ap, argv, lambda args, progress: run_from_args(ap, args, progress))


if __name__ == "__main__":
    sys.exit(main())
