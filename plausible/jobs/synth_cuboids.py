"""Synthetic BOP datasets of cuboid scenes in the paper's Table I categories, physically settled.

Categories: ``touching`` (boxes side by side, in contact), ``stacked`` (a box on another),
``slant`` (a box leaning on another), ``occluded`` (a small box completely hidden beneath a
large box resting on it) and ``clutter`` (4 to 6 boxes dropped together). Ground truth is
what pybullet settles the scene to; the depth is rendered with pyrender at 640x480 and
degraded with :mod:`plausible.pipeline.synth.depth_noise`. Besides what the pose job reads, the
dataset holds what the BOP toolkit's evaluation reads: ``camera.json``, ``models_eval/``, the
instance masks ``mask/`` and ``mask_visib/`` and ``scene_gt_info.json``.

Run ``plausible generate cuboids --out DIR`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io
from plausible.datasets.bop_io import CameraRecord, GtInstance
from plausible.pipeline import camera, symmetry
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.poses import (
    invert_transform,
    pose7_to_matrix,
)
from plausible.pipeline.synth import depth_noise
from plausible.pipeline.synth.cuboid_scenes import BOXES_MM, CATEGORIES, acceptable, box_size_m, initial_layout
from plausible.pipeline.synth.views import look_at
from plausible.workers.physics import BodySpec, PhysicsWorld
from plausible.workers.rendering import Renderer

DENSITY_KG_M3 = 400.0
FRICTION = 0.6
WIDTH, HEIGHT = 640, 480
K_DEFAULT = np.array([[572.4, 0.0, 319.5], [0.0, 573.6, 239.5], [0.0, 0.0, 1.0]])
DEPTH_SCALE = 0.1  # stored value = depth_mm / 0.1


@dataclass(frozen=True)
class GeneratorConfig:
    """Options of the generator."""

    scenes_per_category: int = 5
    categories: tuple = CATEGORIES
    seed: int = 0
    settle_time_s: float = 3.0  # settling simulation of the generated scenes
    camera_distance_m: tuple = (0.75, 1.0)  # range of camera-to-scene distances
    camera_elevation_deg: tuple = (50.0, 65.0)  # range of camera elevations above the table


def _spec(obj_id: int) -> BodySpec:
    size = box_size_m(obj_id)
    return BodySpec(size / 2, None, np.zeros(3), float(np.prod(size) * DENSITY_KG_M3), FRICTION, 0.0)


def _visibility(renderer: Renderer, meshes, intr, T_world_cam, T_world_obj, full_depth) -> tuple[list, list]:
    """Per object: the visible fraction and (silhouette, visible mask), the object rendered alone
    against the full scene's clean depth."""
    fracs, masks = [], []
    for mesh, T in zip(meshes, T_world_obj):
        scene = renderer.make_scene([mesh], intr, T_world_cam, with_table=False)
        alone = renderer.render_depth(scene, T[None])
        mask = alone > 0
        vis = mask & (np.abs(full_depth - alone) < 1e-3)
        n_all, n_vis = int(mask.sum()), int(vis.sum())
        fracs.append(n_vis / n_all if n_all else 0.0)
        masks.append((mask, vis))
    return fracs, masks


def _cut_by_border(mask: np.ndarray) -> bool:
    """Whether a silhouette may go on beyond the image border: it reaches the border, or it is
    not in the image at all."""
    return bool(not mask.any() or mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def whole_silhouette(renderer: Renderer, mesh, intr, T_world_cam, T_world_obj) -> tuple[np.ndarray, tuple[int, int]]:
    """The whole silhouette of an object that the image border cuts, on a canvas three times the
    image's size with the image in its middle (as the BOP toolkit's ``scripts/calc_gt_info.py``),
    and the canvas position of the image's top-left pixel."""
    big = camera.Intrinsics(
        intr.fx, intr.fy, intr.cx + intr.width, intr.cy + intr.height, 3 * intr.width, 3 * intr.height
    )
    alone = renderer.render_depth(renderer.make_scene([mesh], big, T_world_cam, with_table=False), T_world_obj[None])
    return alone > 0, (int(intr.width), int(intr.height))


def image_gt_info(renderer: Renderer, meshes, intr, T_world_cam, T_world_obj, masks, depth_valid) -> list[dict]:
    """``scene_gt_info.json`` entries of one image (see :func:`plausible.datasets.bop_io.gt_info_entry`):
    ``masks`` holds each object's (silhouette, visible mask) in the image; an object the image
    border may cut is rendered again on a larger canvas (:func:`whole_silhouette`)."""
    out = []
    for mesh, T, (sil, vis) in zip(meshes, T_world_obj, masks):
        full, offset = None, (0, 0)
        if _cut_by_border(sil):
            full, offset = whole_silhouette(renderer, mesh, intr, T_world_cam, T)
        out.append(bop_io.gt_info_entry(sil, vis, depth_valid, full, offset))
    return out


def write_models(root: Path) -> None:
    """``models/``: box PLYs (mm, centred), models_info.json with symmetries, models_physics.json."""
    import trimesh

    info, phys = {}, {}
    for obj_id, (name, *size_mm) in BOXES_MM.items():
        size = np.array(size_mm)
        bop_io.save_mesh(bop_io.model_path(root, obj_id), trimesh.creation.box(size / 1000.0))
        syms = []
        for R in symmetry.box_symmetries(size / 1000.0)[1:]:
            T = np.eye(4)
            T[:3, :3] = R
            syms.append(T.reshape(-1).tolist())
        info[obj_id] = {
            "diameter": float(np.linalg.norm(size)),
            "min_x": -size[0] / 2,
            "min_y": -size[1] / 2,
            "min_z": -size[2] / 2,
            "size_x": size[0],
            "size_y": size[1],
            "size_z": size[2],
            "symmetries_discrete": syms,
        }
        phys[obj_id] = {
            "name": name,
            "mass_kg": float(np.prod(size / 1000.0) * DENSITY_KG_M3),
            "friction": FRICTION,
            "restitution": 0.0,
        }
    bop_io.save_models_info(root / "models" / "models_info.json", info)
    bop_io.save_models_physics(root / "models" / "models_physics.json", phys)


def generate(out: str | Path, config: GeneratorConfig = GeneratorConfig(), progress: bool = True) -> Path:
    """Write a dataset to ``out`` (replaced if it exists) and return its path.

    The dataset is built in a temporary folder beside ``out`` and renamed into place, so an
    interrupted run leaves no half-written dataset.
    """
    import trimesh

    out = Path(out)
    with atomic.atomic_dir(out) as tmp:
        write_models(tmp)
        bop_io.save_models_eval(tmp)
        bop_io.save_camera_json(tmp / "camera.json", bop_io.DatasetCamera(K_DEFAULT, WIDTH, HEIGHT, DEPTH_SCALE))
        meshes_by_id = {i: trimesh.creation.box(box_size_m(i)) for i in BOXES_MM}
        phys_cfg = PhysicsConfig.plain(max_time_s=config.settle_time_s, rest_linear_m_s=0.002, rest_angular_rad_s=0.01)
        world = PhysicsWorld(phys_cfg)
        renderer = Renderer(WIDTH, HEIGHT)
        intr = camera.Intrinsics.from_K(K_DEFAULT, WIDTH, HEIGHT)
        targets, scene_meta = [], {}
        scene_id = 0
        for category in config.categories:
            for _ in range(config.scenes_per_category):
                scene_id += 1
                rng = np.random.default_rng([config.seed, scene_id])
                for attempt in range(200):  # noqa: B007 (reported after the loop)
                    ids, poses, roles = initial_layout(category, rng)
                    world.set_bodies([_spec(i) for i in ids])
                    settled_states, ok, _ = world.project(poses)
                    moved = float(np.max(np.linalg.norm(settled_states[:, :3] - poses[:, :3], axis=1)))
                    centre = np.mean(settled_states[:, :3], axis=0)
                    centre[2] = 0.03
                    az = rng.uniform(0, 2 * np.pi)
                    el = np.deg2rad(rng.uniform(*config.camera_elevation_deg))
                    dist = rng.uniform(*config.camera_distance_m)
                    eye = centre + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
                    T_world_cam = look_at(eye, centre)
                    T_world_obj = pose7_to_matrix(settled_states)
                    meshes = [meshes_by_id[i] for i in ids]
                    scene = renderer.make_scene(meshes, intr, T_world_cam)
                    clean = renderer.render_depth(scene, T_world_obj)
                    visib, masks = _visibility(renderer, meshes, intr, T_world_cam, T_world_obj, clean)
                    if ok and acceptable(category, ids, settled_states, moved, visib):
                        break
                else:
                    raise RuntimeError(f"could not generate a valid '{category}' scene (scene {scene_id})")
                colors = [tuple(rng.uniform(0.2, 0.9, 3)) for _ in ids]
                rgb, _ = renderer.render_rgbd(
                    renderer.make_scene(meshes, intr, T_world_cam, colors=colors), T_world_obj
                )
                noisy = depth_noise.apply_depth_noise(clean, rng)
                sdir = tmp / "test" / f"{scene_id:06d}"
                depth_path = sdir / "depth" / "000000.png"
                bop_io.save_depth(depth_path, noisy, DEPTH_SCALE)
                bop_io.save_rgb(sdir / "rgb" / "000000.png", rgb)
                T_cam_world = invert_transform(T_world_cam)
                bop_io.save_scene_camera(
                    sdir / "scene_camera.json",
                    {0: CameraRecord(K_DEFAULT, DEPTH_SCALE, T_cam_world[:3, :3], T_cam_world[:3, 3])},
                )
                gts = []
                for i, T in zip(ids, T_world_obj):
                    T_co = T_cam_world @ T
                    gts.append(GtInstance(i, T_co[:3, :3], T_co[:3, 3]))
                bop_io.save_scene_gt(sdir / "scene_gt.json", {0: gts})
                for k, (sil, vis) in enumerate(masks):
                    bop_io.save_mask(bop_io.mask_path(sdir, 0, k), sil)
                    bop_io.save_mask(bop_io.mask_path(sdir, 0, k, visib=True), vis)
                depth_valid = bop_io.load_depth(depth_path, DEPTH_SCALE) > 0  # the stored image's readings
                bop_io.save_scene_gt_info(
                    sdir / "scene_gt_info.json",
                    {0: image_gt_info(renderer, meshes, intr, T_world_cam, T_world_obj, masks, depth_valid)},
                )
                for i in ids:
                    targets.append({"scene_id": scene_id, "im_id": 0, "obj_id": i, "inst_count": 1})
                scene_meta[str(scene_id)] = {"category": category, "roles": roles, "obj_ids": ids}
                if progress:
                    print(f"scene {scene_id:6d} {category:9s} objects {ids} (attempts {attempt + 1})", file=sys.stderr)
        world.close()
        renderer.close()
        bop_io.save_targets(tmp / "test_targets_bop19.json", targets)
        atomic.write_json(
            tmp / "dataset_info.json",
            {
                "name": out.name,
                "description": "plausible synthetic cuboid scenes (Table I categories), physically settled, "
                "Kinect-like depth noise",
                "generator": {
                    "seed": config.seed,
                    "scenes_per_category": config.scenes_per_category,
                    "categories": list(config.categories),
                },
                "scenes": scene_meta,
            },
        )
    return out


def main(argv: list[str] | None = None, prog: str = "plausible generate cuboids") -> int:
    """Command line: ``plausible generate cuboids --out DIR [--scenes-per-category N] ...``."""
    ap = argparse.ArgumentParser(
        prog=prog, description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--out", required=True, help="dataset directory to write (replaced if present)")
    ap.add_argument(
        "--scenes-per-category", type=int, default=GeneratorConfig.scenes_per_category, help="scenes of each category"
    )
    ap.add_argument(
        "--categories", default=",".join(CATEGORIES), help="comma-separated subset of " + ",".join(CATEGORIES)
    )
    ap.add_argument("--seed", type=int, default=0, help="the seed of random draws (per-scene streams derive from it)")
    args = ap.parse_args(argv)
    cats = tuple(c.strip() for c in args.categories.split(",") if c.strip())
    bad = [c for c in cats if c not in CATEGORIES]
    if bad:
        ap.error(f"unknown categories {bad}; choose from {list(CATEGORIES)}")
    path = generate(
        args.out, GeneratorConfig(scenes_per_category=args.scenes_per_category, categories=cats, seed=args.seed)
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
