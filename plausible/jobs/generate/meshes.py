"""Synthetic BOP datasets of cluttered meshes: pybullet_data meshes and primitives stacked,
leaning and touching on a table, settled by pybullet, seen by a realistic camera.

Objects: duck, mug, teddy, bunny, lego (pybullet_data, remeshed into one closed surface by
:func:`plausible.jobs.generate.strokes.build_model`), cans, boxes and slabs. Every model is written
in its own model frame (principal axes, bounding-box centre:
:func:`plausible.jobs.common.model_geometry.canonical_frame`, the frame ``plausible catalogue-to-models``
gives catalogue meshes) with its symmetries (``symmetries_discrete``, ``symmetries_continuous``
for cans). Scenes hold 2-6 objects laid out by :mod:`plausible.pipeline.synth.mesh_scenes`
(``--profile crowded``: 4-6 objects pushed together, stacked, leaning and touching, none set
down apart, at least one settled stacked or leaning; ``--objects`` changes either profile's
count), settled by Bullet with their V-HACD shapes (boxes as boxes) and kept only when they stay at
rest for one more second. The table, floor, legs and wall, the hand-placed camera (0.7-1.5 m),
the perturbed extrinsics and the sensor noise are those of the cuboid generator's realistic
profile (:mod:`plausible.pipeline.synth.surroundings`, :func:`plausible.pipeline.synth.depth_noise.apply_sensor_noise`).
``dataset_info.json`` gives each instance's kind as its role (``make eval`` groups by it) and
its settled relation (``apart``, ``touching``, ``stacked``, ``leaning``).

Run ``plausible generate meshes --out DIR --scenes 20`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io, models_io
from plausible.jobs.common import cli, model_geometry
from plausible.jobs.generate import bop_scene
from plausible.jobs.generate.bop_scene import DEPTH_SCALE
from plausible.pipeline import seeding
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import (
    geodesic_angle,
    invert_transform,
    make_transform,
    matrix_to_pose7,
    pose7_to_matrix,
    rotation_between,
)
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth import depth_noise, mesh_scenes, surroundings

MESH_KINDS = ("duck", "mug", "teddy", "bunny", "lego")
PRIMITIVES = {"can": (0.035, 0.11), "box": (0.10, 0.07, 0.05), "slab": (0.16, 0.08, 0.025)}  # m
ALL_KINDS = MESH_KINDS + tuple(PRIMITIVES)
HOLDS_OTHERS = ("can", "box", "slab")  # flat tops, upright
DENSITY_KG_M3 = 400.0
FRICTION = 0.6
K_KINECT = np.array([[572.4, 0.0, 319.5], [0.0, 573.6, 239.5], [0.0, 0.0, 1.0]])  # at 640 x 480


@dataclass(frozen=True)
class MeshGeneratorConfig:
    """Options of the generator."""

    scenes: int = 20
    kinds: tuple = ALL_KINDS  # one model each, obj_id in this order from 1
    seed: int = 0
    width: int = 640
    height: int = 480
    layout: mesh_scenes.MeshSceneConfig = field(default_factory=mesh_scenes.MeshSceneConfig)
    camera: surroundings.CameraConfig = field(default_factory=surroundings.CameraConfig)
    surroundings: surroundings.SurroundingsConfig = field(default_factory=surroundings.SurroundingsConfig)
    extrinsics: bool = True  # write cam_R_w2c / cam_t_w2c, perturbed as a calibration is (truth in dataset_info)
    settle_time_s: float = 3.0  # Bullet settles a layout at most this long ...
    stable_mm: float = 2.0  # ... and it must then move less than this in one more second
    min_visible_fraction: float = 0.05  # a camera is drawn again while an object is less visible
    border_margin_px: int = 8  # every object's hull projects this far inside the image
    rgb_noise: float = 3.0  # std of the colour noise (8-bit levels)


@dataclass
class _Model:
    kind: str
    mesh: object  # trimesh.Trimesh in its model frame, m
    entry: models_io.ModelEntry
    shape: mesh_scenes.ObjectShape


# --------------------------------------------------------------------------- models
def _source_mesh(kind: str, rng: np.random.Generator):
    """(trimesh in m, up axis in its frame, mirror plane normals in its frame) of a kind."""
    import trimesh

    from plausible.jobs.generate import strokes as synth_strokes

    if kind == "can":
        r, h = PRIMITIVES["can"]
        return trimesh.creation.cylinder(radius=r, height=h, sections=64), np.eye(3)[2], np.eye(3)[[0, 2]]
    if kind in ("box", "slab"):
        return trimesh.creation.box(PRIMITIVES[kind]), np.eye(3)[2], np.eye(3)
    mesh, sym = synth_strokes.build_model(kind, synth_strokes.StrokeGeneratorConfig(), rng)
    up = {"+x": 0, "+y": 1, "+z": 2}[synth_strokes.MESH_KINDS[kind][2]]
    return mesh, np.eye(3)[up], np.array([n for n, _ in sym.planes]).reshape(-1, 3)


def build_model(obj_id: int, kind: str, seed: int) -> _Model:
    """A model of ``kind`` in its own frame, with its symmetries, physics and resting poses."""
    import trimesh

    src, up_src, normals_src = _source_mesh(kind, np.random.default_rng([seed, 1000 + obj_id]))
    T = model_geometry.canonical_frame(src.vertices, src.faces)
    R = T[:3, :3]
    v = (np.asarray(src.vertices) - T[:3, 3]) @ R
    f = np.asarray(src.faces, np.int64)
    mesh = trimesh.Trimesh(v, f, process=False)
    discrete, continuous = model_geometry.rotational_symmetries(v, f, normals_src @ R)
    entry = models_io.ModelEntry(
        obj_id=obj_id,
        vertices_m=v,
        faces=f,
        name=kind,
        mass_kg=float(abs(mesh.volume)) * DENSITY_KG_M3,
        friction=FRICTION,
        symmetries_discrete=tuple(make_transform(D, np.zeros(3)) for D in discrete),
        symmetries_continuous=tuple((a, np.zeros(3)) for a in continuous),
        source={"kind": kind},
    )
    rest_R, _, rest_p = model_geometry.stable_poses(v, f)
    shape = mesh_scenes.ObjectShape(
        hull_m=np.asarray(mesh.convex_hull.vertices, np.float64),
        R_upright=rotation_between(R.T @ up_src, np.array([0.0, 0.0, 1.0])),
        rest_R=rest_R,
        rest_p=rest_p,
        holds_others=kind in HOLDS_OTHERS,
    )
    return _Model(kind, mesh, entry, shape)


# --------------------------------------------------------------------------- scenes
def _settle(world, check, specs: list, T0: np.ndarray, cfg: MeshGeneratorConfig) -> np.ndarray | None:
    """Bullet's plain dynamics from the layout; the rest poses (m, 4, 4), or None when the scene
    did not come to rest, kept moving in one more second, or something left the table area."""
    world.set_bodies(specs)
    states, ok, _ = world.project(matrix_to_pose7(T0))
    if not ok:
        return None
    check.set_bodies(specs)
    after, _, _ = check.project(states)
    moved = np.linalg.norm(after[:, :3] - states[:, :3], axis=1).max()
    turned = np.degrees(max(geodesic_angle(*(pose7_to_matrix(s)[:3, :3] for s in pair)) for pair in zip(after, states)))
    if moved > cfg.stable_mm / 1000 or turned > 1.0 or np.abs(states[:, :2]).max() > 0.3 or states[:, 2].min() < 0:
        return None
    return pose7_to_matrix(states)


def _relations(world, T: np.ndarray, models: list[_Model]) -> list[str]:
    """Each object's settled relation: ``stacked`` (not on the table), ``leaning`` (touching
    another, not in one of its resting poses), ``touching`` (within 2 mm of another), ``apart``."""
    touching = world.near_pairs(matrix_to_pose7(T), 0.002)
    out = []
    for i, (m, Ti) in enumerate(zip(models, T)):
        low = float((m.shape.hull_m @ Ti[:3, :3].T + Ti[:3, 3])[:, 2].min())
        near = bool(touching[i].any())
        down = Ti[:3, :3].T @ np.array([0.0, 0.0, -1.0])  # world down in the model frame
        rests = [R.T @ np.array([0.0, 0.0, -1.0]) for R in m.shape.rest_R] + [m.shape.R_upright.T @ [0, 0, -1.0]]
        tilt = min(np.degrees(np.arccos(np.clip(down @ r, -1, 1))) for r in rests)
        out.append("stacked" if low > 0.004 else "leaning" if near and tilt > 8 else "touching" if near else "apart")
    return out


def _view(rng, T: np.ndarray, models: list[_Model], intr, cfg: MeshGeneratorConfig) -> np.ndarray | None:
    """A hand-placed camera that sees every object whole inside the image."""
    centre = T[:, :3, 3].mean(axis=0)
    centre[2] = 0.03
    for _ in range(20):
        T_world_cam = surroundings.sample_camera(rng, centre, cfg.camera)
        T_cw = invert_transform(T_world_cam)
        pts = np.concatenate([m.shape.hull_m @ Ti[:3, :3].T + Ti[:3, 3] for m, Ti in zip(models, T)])
        pc = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
        if np.any(pc[:, 2] < 0.1):
            continue
        uv = camera.project(pc, intr)
        m = cfg.border_margin_px
        if np.all(uv >= m) and np.all(uv[:, 0] <= intr.width - 1 - m) and np.all(uv[:, 1] <= intr.height - 1 - m):
            return T_world_cam
    return None


def _render(renderer, intr, T_world_cam, models, T, slabs, rng, cfg):
    """(rgb, clean depth, per object (silhouette, visible mask)) of a scene with its surroundings."""
    import trimesh

    meshes = [m.mesh for m in models] + [trimesh.creation.box(s.size_m) for s in slabs]
    T_all = np.concatenate([T, np.stack([s.T_world for s in slabs])])
    colors = [tuple(rng.uniform(0.15, 0.9, 3)) for _ in models] + [s.color for s in slabs]
    rgb, depth = renderer.render_rgbd(
        renderer.make_scene(meshes, intr, T_world_cam, with_table=False, colors=colors), T_all
    )
    masks = bop_scene.object_masks(renderer, [m.mesh for m in models], intr, T_world_cam, T, depth)
    noisy_rgb = np.clip(np.round(rgb + rng.normal(0.0, cfg.rgb_noise, rgb.shape)), 0, 255).astype(np.uint8)
    return noisy_rgb, depth, masks


def _scene(scene_id: int, library: dict[int, _Model], specs: dict, world, check, renderer, intr, K, cfg) -> dict | None:
    """One scene drawn, settled and rendered; None when 50 layouts all failed."""
    rng = seeding.image_rng(cfg.seed, scene_id, 0)
    for _ in range(50):
        ids = mesh_scenes.draw_objects(sorted(library), rng, cfg.layout)
        models = [library[i] for i in ids]
        got = mesh_scenes.sample_layout([m.shape for m in models], rng, cfg.layout)
        if got is None:
            continue
        T = _settle(world, check, [specs[i] for i in ids], got[0], cfg)
        if T is None:
            continue
        relations = _relations(world, T, models)
        if sum(r in ("stacked", "leaning") for r in relations) < cfg.layout.min_piled:
            continue
        T_world_cam = _view(rng, T, models, intr, cfg)
        if T_world_cam is None:
            continue
        footprint = np.concatenate([(m.shape.hull_m @ Ti[:3, :3].T + Ti[:3, 3])[:, :2] for m, Ti in zip(models, T)])
        table = surroundings.sample_table(rng, footprint, cfg.surroundings)
        slabs = surroundings.surroundings_slabs(rng, table, T_world_cam, cfg.surroundings)
        rgb, clean, masks = _render(renderer, intr, T_world_cam, models, T, slabs, rng, cfg)
        visib = [vis.sum() / max(sil.sum(), 1) for sil, vis in masks]
        if min(visib) < cfg.min_visible_fraction:
            continue
        noisy = depth_noise.apply_sensor_noise(clean, K, rng)
        T_given, err = surroundings.perturb_extrinsics(rng, T_world_cam)
        return {
            "ids": ids,
            "T_world_obj": T,
            "T_world_cam": T_world_cam,
            "T_world_cam_given": T_given if cfg.extrinsics else None,
            "rgb": rgb,
            "depth": noisy,
            "masks": masks,
            "meta": {
                "category": "meshes",
                "roles": [m.kind for m in models],
                "relations": relations,
                "intended_relations": got[1],
                "visib_fract": [round(float(v), 3) for v in visib],
                "camera": {
                    "distance_m": float(np.linalg.norm(T_world_cam[:3, 3] - T[:, :3, 3].mean(axis=0))),
                    "cam_R_w2c_true": invert_transform(T_world_cam)[:3, :3].reshape(-1).tolist(),
                    "cam_t_w2c_true": (invert_transform(T_world_cam)[:3, 3] * 1000).tolist(),
                    "extrinsics_error": err if cfg.extrinsics else None,
                },
            },
        }
    return None


def _write_scene(root: Path, scene_id: int, s: dict, library, renderer, intr, K) -> None:
    """The scene's one image (:class:`bop_scene.BopScene`)."""
    image = bop_scene.SceneImage(
        rgb=s["rgb"],
        depth_m=s["depth"],
        T_world_cam=s["T_world_cam"],
        T_world_cam_written=s["T_world_cam_given"],
        obj_ids=s["ids"],
        meshes=[library[i].mesh for i in s["ids"]],
        T_world_obj=s["T_world_obj"],
        masks=s["masks"],
    )
    scene = bop_scene.BopScene(root / "test" / f"{scene_id:06d}", K, renderer, intr)
    scene.write_image(0, image)
    scene.write_json()


def generate(out: str | Path, cfg: MeshGeneratorConfig = MeshGeneratorConfig(), progress: bool = True) -> Path:
    """Write a mesh-clutter dataset to ``out`` (replaced if it exists) and return its path.

    Built in a temporary folder beside ``out`` and renamed into place.
    """
    from plausible.workers.physics.world import PhysicsWorld
    from plausible.workers.rendering import Renderer

    out, t0 = Path(out), time.perf_counter()
    with atomic.atomic_dir(out) as tmp:
        library = {i: build_model(i, kind, cfg.seed) for i, kind in enumerate(cfg.kinds, start=1)}
        models_io.save_models(tmp / "models", [m.entry for m in library.values()])
        bop_io.save_models_eval(tmp)
        loaded = models_io.load_models(tmp / "models")
        world = PhysicsWorld(
            PhysicsConfig.plain(max_time_s=cfg.settle_time_s, rest_linear_m_s=0.002, rest_angular_rad_s=0.01)
        )
        specs = {i: world.shapes.body_spec(loaded[i]) for i in library}  # V-HACD parts in the world's temporary folder
        check = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
        renderer = Renderer(cfg.width, cfg.height)
        K = K_KINECT * np.array([[cfg.width / 640], [cfg.height / 480], [1.0]])
        intr = camera.Intrinsics.from_K(K, cfg.width, cfg.height)
        bop_io.save_camera_json(tmp / "camera.json", bop_io.DatasetCamera(K, cfg.width, cfg.height, DEPTH_SCALE))
        targets, meta = [], {}
        for scene_id in range(1, cfg.scenes + 1):
            s = _scene(scene_id, library, specs, world, check, renderer, intr, K, cfg)
            if s is None:
                raise RuntimeError(f"scene {scene_id}: no layout came to rest in 50 tries; check the options")
            _write_scene(tmp, scene_id, s, library, renderer, intr, K)
            for obj_id in sorted(set(s["ids"])):
                targets.append(
                    {"scene_id": scene_id, "im_id": 0, "obj_id": obj_id, "inst_count": s["ids"].count(obj_id)}
                )
            meta[str(scene_id)] = s["meta"]
            if progress:
                print(f"scene {scene_id:4d}: {list(zip(s['meta']['roles'], s['meta']['relations']))}", file=sys.stderr)
        for w in (world, check):
            w.close()
        renderer.close()
        bop_io.save_targets(tmp / "test_targets_bop19.json", targets)
        atomic.write_json(
            tmp / "dataset_info.json",
            {
                "name": out.name,
                "description": "plausible synthetic mesh clutter: pybullet_data meshes, cans and boxes stacked, "
                "leaning and touching on a table, realistic camera and sensor noise",
                "generator": {
                    "seed": cfg.seed,
                    "scenes": cfg.scenes,
                    "kinds": list(cfg.kinds),
                    "width": cfg.width,
                    "height": cfg.height,
                    "objects": list(cfg.layout.objects),
                    "relation_odds": dict(zip(mesh_scenes.RELATIONS, cfg.layout.relation_odds)),
                    "seconds": round(time.perf_counter() - t0, 1),
                },
                "models": {str(i): m.kind for i, m in library.items()},
                "scenes": meta,
            },
        )
    return out


def build_parser(prog: str = "plausible generate meshes") -> argparse.ArgumentParser:
    """The generator's options (``--help``)."""
    d = MeshGeneratorConfig()
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--out", required=True, help="dataset directory to write (replaced if present)")
    ap.add_argument("--scenes", type=int, default=d.scenes, help="scenes (one image each)")
    ap.add_argument("--kinds", default=",".join(d.kinds), help="comma-separated subset of " + ",".join(ALL_KINDS))
    ap.add_argument(
        "--profile",
        choices=tuple(mesh_scenes.LAYOUT_PROFILES),
        default="default",
        help="layouts: default (2-6 objects, some apart); crowded (4-6 objects pushed together, stacked, "
        "leaning and touching, at least one settled stacked or leaning)",
    )
    ap.add_argument(
        "--objects", default=None, help="objects per scene 'lo-hi' or 'lo,hi' (default: the profile's, 2-6 or 4-6)"
    )
    ap.add_argument("--width", type=int, default=d.width, help="image width (px)")
    ap.add_argument("--height", type=int, default=d.height, help="image height (px)")
    cli.add_seed(ap, "the seed of random draws (per-scene streams derive from it)")
    ap.add_argument("--no-extrinsics", action="store_true", help="write no cam_R_w2c/cam_t_w2c")
    return ap


def config_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> MeshGeneratorConfig:
    """The generator's configuration from parsed ``args`` (``ap.error`` on unknown kinds or a
    malformed ``--objects``)."""
    kinds = tuple(k.strip() for k in args.kinds.split(",") if k.strip())
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        ap.error(f"unknown kinds {bad}; choose from {list(ALL_KINDS)}")
    layout = mesh_scenes.LAYOUT_PROFILES[args.profile]
    if args.objects is not None:  # 'lo-hi' or 'lo,hi'
        layout = replace(layout, objects=cli.int_range(ap, args.objects.replace(",", "-"), "--objects", "2-6"))
    return MeshGeneratorConfig(
        scenes=args.scenes,
        kinds=kinds,
        seed=args.seed,
        width=args.width,
        height=args.height,
        layout=layout,
        extrinsics=not args.no_extrinsics,
    )


def run_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace, progress: bool) -> int:
    """Generate the dataset the arguments describe and say where it is."""
    print(f"wrote {generate(args.out, config_from_args(ap, args), progress=progress)}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible generate meshes") -> int:
    """Command line: ``plausible generate meshes --out DIR [--scenes N] [--kinds a,b] [--profile crowded] [--seed S]``
    (``-q``: no progress lines)."""
    ap = build_parser(prog)
    return cli.run_main(ap, argv, lambda args, progress: run_from_args(ap, args, progress))


if __name__ == "__main__":
    sys.exit(main())
