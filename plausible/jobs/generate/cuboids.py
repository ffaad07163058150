"""Synthetic BOP datasets of cuboid scenes in the paper's Table I categories, physically settled.

Categories: ``touching`` (boxes side by side, in contact), ``stacked`` (a box on another),
``slant`` (a box leaning on another), ``occluded`` (a small box completely hidden beneath a
large box resting on it) and ``clutter`` (4 to 6 boxes dropped together); and, by name only
(``--categories clutter6,clutter8,mixed``, realistic profile), the harder ``clutter6`` and
``clutter8`` (6 or 8 boxes, some in columns up to three high, roles ``bottom``/``middle``/``top``
and ``clutter``) and ``mixed`` (4-6 boxes and cylinders, each cylinder upright or lying on the
table or standing on a box: :mod:`plausible.pipeline.synth.cuboid_scenes`). Ground truth is
what pybullet settles the scene to; depth and colour are rendered with pyrender at 640x480.
Besides what the pose job reads, the dataset holds what the BOP toolkit's evaluation reads:
``camera.json``, ``models_eval/``, the instance masks ``mask/`` and ``mask_visib/`` and
``scene_gt_info.json``.

Two profiles. ``realistic`` (the command's default): a finite table with the floor beyond it
and a wall in some scenes (:mod:`plausible.pipeline.synth.surroundings`), the camera 0.7-1.5 m
away at 35-70 deg, extrinsics written a few degrees and about a centimetre off (the truth in
``dataset_info.json``), unlisted distractors and listed cans beside the boxes
(:mod:`plausible.pipeline.synth.distractors`), near-square boxes, and a sensor's artefacts
(:func:`plausible.pipeline.synth.depth_noise.apply_sensor_noise`). ``tabletop``: the boxes on
an endless table seen from 0.75-1.0 m with exact extrinsics and Kinect-like noise (the
behaviour the reference outputs pin).

Run ``plausible generate cuboids --out DIR`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io
from plausible.datasets.bop_io import CameraRecord
from plausible.jobs.common import cli
from plausible.jobs.generate import bop_scene
from plausible.jobs.generate.bop_scene import DEPTH_SCALE, image_gt_info, whole_silhouette  # noqa: F401 (still importable from here)
from plausible.jobs.generate.realistic_scene import (
    model_body,
    model_ids,
    model_mesh,
    model_shape,
    realistic_rgb,
    shape_body,
    shape_mesh,
    write_models,
)
from plausible.pipeline import seeding
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import (
    invert_transform,
    make_transform,
    matrix_to_pose7,
    pose7_to_matrix,
    quat_to_matrix,
)
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth import depth_noise, distractors, surroundings
from plausible.pipeline.synth.cuboid_scenes import (
    ALL_CATEGORIES,
    BOXES_MM,
    CATEGORIES,
    CYLINDERS_MM,
    EXTRA_CATEGORIES,
    REALISTIC_POOLS,
    acceptable,
    box_size_m,
    initial_layout,
    tilt_deg,
)
from plausible.pipeline.synth.distractors import Shape
from plausible.pipeline.synth.realistic import HEIGHT, K_DEFAULT, WIDTH, RealisticConfig
from plausible.pipeline.synth.views import look_at
from plausible.workers.physics.world import PhysicsWorld
from plausible.workers.rendering import Renderer

PROFILES = ("realistic", "tabletop")
MEASUREMENT_SEEDS = range(1000, 2000)  # held out for measurements (bench/bench_clutter.py): never tune on them


@dataclass(frozen=True)
class GeneratorConfig:
    """Options of the generator."""

    scenes_per_category: int = 5
    categories: tuple = CATEGORIES
    seed: int = 0
    settle_time_s: float = 3.0  # settling simulation of the generated scenes
    camera_distance_m: tuple = (0.75, 1.0)  # tabletop: range of camera-to-scene distances
    camera_elevation_deg: tuple = (50.0, 65.0)  # tabletop: range of camera elevations above the table
    profile: str = "tabletop"  # "realistic" or "tabletop" (the command line's default is realistic)
    extrinsics: bool = True  # write cam_R_w2c / cam_t_w2c (realistic: perturbed; the truth in dataset_info)
    random_model_axes: bool = False  # models' frames turned arbitrarily against the boxes' axes
    realistic: RealisticConfig = field(default_factory=RealisticConfig)


def _visibility(renderer: Renderer, meshes, intr, T_world_cam, T_world_obj, full_depth) -> tuple[list, list]:
    """Per object: the visible fraction and (silhouette, visible mask) (:func:`bop_scene.object_masks`)."""
    masks = bop_scene.object_masks(renderer, meshes, intr, T_world_cam, T_world_obj, full_depth)
    n = [(int(sil.sum()), int(vis.sum())) for sil, vis in masks]
    return [n_vis / n_all if n_all else 0.0 for n_all, n_vis in n], masks


def random_model_axes(seed: int, obj_ids) -> dict[int, np.ndarray]:
    """Per model, the rotation ``R_model_box`` (3, 3) of its model frame against the box's own axes
    (uniform over rotations, drawn from ``seed``): the mesh is written turned by it."""
    rng = np.random.default_rng(seeding.stream(np.random.SeedSequence([int(seed), 0, 0]), 99))
    out = {}
    for obj_id in obj_ids:
        q = rng.normal(size=4)
        out[int(obj_id)] = quat_to_matrix(q / np.linalg.norm(q))
    return out


def _tabletop_scene(category, rng, world, renderer, intr, meshes_by_id, config) -> dict:
    """One tabletop scene, drawn and settled as the generator always has (the reference outputs)."""
    for attempt in range(200):  # noqa: B007 (reported after the loop)
        ids, poses, roles = initial_layout(category, rng)
        world.set_bodies([model_body(i) for i in ids])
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
        raise RuntimeError(f"could not generate a valid '{category}' scene")
    colors = [tuple(rng.uniform(0.2, 0.9, 3)) for _ in ids]
    rgb, _ = renderer.render_rgbd(renderer.make_scene(meshes, intr, T_world_cam, colors=colors), T_world_obj)
    noisy = depth_noise.apply_depth_noise(clean, rng)
    return {
        "ids": ids,
        "roles": roles,
        "meshes": meshes,
        "T_world_obj": T_world_obj,
        "T_world_cam": T_world_cam,
        "T_world_cam_given": T_world_cam,
        "masks": masks,
        "noisy": noisy,
        "rgb": rgb,
        "attempts": attempt + 1,
        "meta": {},
    }


def _companions(category: str, rng: np.random.Generator, cfg: RealisticConfig) -> list[tuple[Shape, bool, int]]:
    """What joins the settled boxes, listed ones first: (shape, touching, obj_id), obj_id 0 for an
    unlisted distractor."""
    out = []
    if category in cfg.can_categories and rng.random() < cfg.can_probability:
        can = int(rng.choice(list(CYLINDERS_MM)))
        out.append((model_shape(can), bool(rng.random() < cfg.can_touching_probability), can))
    dc = cfg.distractors
    if rng.random() < dc.probability:
        for _ in range(2 if rng.random() < dc.two_probability else 1):
            out.append((distractors.sample_distractor(rng, dc), bool(rng.random() < dc.touching_probability), 0))
    return out


def _visible_roles(roles: list[str]) -> list[float]:
    """Stand-in visible fractions for :func:`acceptable` before anything is rendered."""
    return [0.0 if r == "hidden support" else 1.0 for r in roles]


def _settle_boxes(category: str, rng, world: PhysicsWorld):
    """The category's boxes drawn and settled: (ids, roles, states (m, 7), moved m), or None when
    they fail the category's checks."""
    ids, poses, roles = initial_layout(category, rng, REALISTIC_POOLS)
    world.set_bodies([model_body(i) for i in ids])
    states, ok, _ = world.project(poses)
    moved = float(np.max(np.linalg.norm(states[:, :3] - poses[:, :3], axis=1)))
    if not ok or not acceptable(category, ids, states, moved, _visible_roles(roles), roles):
        return None
    return ids, roles, states, moved


def _companion_meta(k: int, obj_id: int, everything: list, n_listed: int, contact_m: float) -> dict:
    """``dataset_info.json``'s record of companion ``k`` of ``everything`` ((shape, T_world) pairs)."""
    shape, T = everything[k]
    listed = [everything[j] for j in range(n_listed) if j != k]
    return {
        "obj_id": int(obj_id),
        "kind": shape.kind,
        "dims_mm": [round(x * 1000.0, 2) for x in shape.dims_m],
        "T_world": T.reshape(-1).tolist(),
        "touching": bool(distractors.min_distance(shape, T, listed) < contact_m),
    }


def contacts_hold(category: str, shapes: list[Shape], T_world: np.ndarray, contact_m: float = 0.003) -> bool:
    """The contacts a category is about, after settling: in ``touching`` every box within
    ``contact_m`` of another, in ``slant`` the leaning slab (second) of its support (first)."""
    pairs = list(zip(shapes, T_world))
    if category == "touching":
        return all(
            distractors.min_distance(*pairs[k], [p for j, p in enumerate(pairs) if j != k]) < contact_m
            for k in range(len(pairs))
        )
    if category == "slant":
        return distractors.min_distance(*pairs[1], [pairs[0]]) < contact_m
    return True


def _settle_realistic(category, rng, world: PhysicsWorld, cfg: RealisticConfig):
    """Draw and settle the boxes, then the companions beside them, all together; None when a draw
    fails. Returns (listed ids, roles, every shape (listed first), their meshes, their settled
    poses (k, 4, 4), the companions' metadata)."""
    got = _settle_boxes(category, rng, world)
    if got is None:
        return None
    ids, roles, first, moved = got
    n = len(ids)
    comps = _companions(category, rng, cfg)
    placed = list(zip([model_shape(i) for i in ids], pose7_to_matrix(first)))
    for shape, touching, _ in comps:
        T = distractors.place_beside(rng, shape, placed, touching, cfg.distractors)
        if T is None:
            return None
        placed.append((shape, T))
    shapes = [s for s, _ in placed]
    comp_ids = [oid for _, _, oid in comps]
    meshes = [model_mesh(i) for i in ids] + [
        model_mesh(i) if i else shape_mesh(s) for s, (_, _, i) in zip(shapes[n:], comps)
    ]
    start = np.concatenate([first, np.array([matrix_to_pose7(T) for _, T in placed[n:]]).reshape(-1, 7)])
    world.set_bodies([model_body(i) for i in ids] + [shape_body(m, s) for m, s in zip(meshes[n:], shapes[n:])])
    final, ok, _ = world.project(start)
    drift = np.linalg.norm(final[:, :3] - start[:, :3], axis=1)
    if not ok or drift[:n].max() > 0.004 or drift.max() > 0.02:
        return None
    upright = all(tilt_deg(q) <= 3.0 for q in final[n:, 3:])
    if not upright or not acceptable(category, ids, final[:n], moved, _visible_roles(roles), roles):
        return None
    T_final = pose7_to_matrix(final)
    if not contacts_hold(category, shapes[:n], T_final[:n], cfg.contact_m):
        return None
    n_listed = n + sum(1 for i in comp_ids if i)
    everything = list(zip(shapes, T_final))
    meta = [_companion_meta(n + k, i, everything, n_listed, cfg.contact_m) for k, i in enumerate(comp_ids)]
    all_ids = ids + [i for i in comp_ids if i]
    return all_ids, roles + ["can"] * (n_listed - n), shapes, meshes, T_final, meta


def _realistic_view(rng, table, shapes, T_world_obj, intr, cfg: RealisticConfig):
    """A camera pose that keeps the listed objects in view and, when a few tries allow, shows the floor."""
    points = np.concatenate([distractors.surface_points(s, T, 0.02) for s, T in zip(shapes, T_world_obj)])
    centre = np.mean(T_world_obj[: len(shapes), :3, 3], axis=0)
    return surroundings.sample_view(
        rng, centre, points, intr, table, cfg.camera, cfg.border_margin_px, cfg.min_floor_fraction
    )


def _draw_realistic(category, rng, world, renderer, intr, cfg: RealisticConfig) -> dict | None:
    """One try: settled objects, table, camera, surroundings and the clean depth; None when the
    try fails (a category check, no view, a listed object hidden that should show or the reverse)."""
    import trimesh

    got = _settle_realistic(category, rng, world, cfg)
    if got is None:
        return None
    ids, roles, every_shape, meshes, T_all, companions = got
    footprint = np.concatenate([distractors.surface_points(s, T, 0.01)[:, :2] for s, T in zip(every_shape, T_all)])
    table = surroundings.sample_table(rng, footprint, cfg.surroundings)
    T_world_cam = _realistic_view(rng, table, every_shape[: len(ids)], T_all, intr, cfg)
    if T_world_cam is None:
        return None
    slabs = surroundings.surroundings_slabs(rng, table, T_world_cam, cfg.surroundings)
    all_meshes = meshes + [trimesh.creation.box(s.size_m) for s in slabs]
    T_scene = np.concatenate([T_all, np.stack([s.T_world for s in slabs])])
    clean = renderer.render_depth(renderer.make_scene(all_meshes, intr, T_world_cam, with_table=False), T_scene)
    visib, masks = _visibility(renderer, meshes[: len(ids)], intr, T_world_cam, T_all[: len(ids)], clean)
    if not all((v == 0.0) if r == "hidden support" else (v > 0.1) for v, r in zip(visib, roles)):
        return None
    return {
        "ids": ids,
        "roles": roles,
        "meshes": meshes,
        "all_meshes": all_meshes,
        "T_all": T_all,
        "T_scene": T_scene,
        "slabs": slabs,
        "table": table,
        "T_world_cam": T_world_cam,
        "clean": clean,
        "masks": masks,
        "companions": companions,
    }


def _realistic_meta(d: dict, T_world_cam: np.ndarray, extrinsics_error: dict, intr) -> dict:
    """``dataset_info.json``'s record of a realistic scene: camera (the true extrinsics and the
    written ones' error), surroundings, companions."""
    T_cw = invert_transform(T_world_cam)
    eye, centre = T_world_cam[:3, 3], np.mean(d["T_all"][: len(d["ids"]), :3, 3], axis=0)
    dist = float(np.linalg.norm(eye - centre))
    table, slabs = d["table"], d["slabs"]
    return {
        "camera": {
            "distance_m": dist,
            "elevation_deg": float(np.rad2deg(np.arcsin((eye[2] - centre[2]) / dist))),
            "cam_R_w2c_true": T_cw[:3, :3].reshape(-1).tolist(),
            "cam_t_w2c_true": (T_cw[:3, 3] * 1000.0).tolist(),
            "extrinsics_error": extrinsics_error,
            "floor_fraction": surroundings.floor_fraction(T_world_cam, intr, table),
        },
        "surroundings": {
            "table_size_m": table.size_m.tolist(),
            "table_centre_xy_m": table.centre_xy_m.tolist(),
            "table_yaw_rad": float(table.yaw_rad),
            "floor_z_m": float(next(s.T_world[2, 3] + s.size_m[2] / 2 for s in slabs if s.kind == "floor")),
            "legs": any(s.kind == "leg" for s in slabs),
            "wall": any(s.kind == "wall" for s in slabs),
        },
        "companions": d["companions"],
    }


def _realistic_scene(category, seq, world, renderer, intr, config: GeneratorConfig) -> dict:
    """One realistic scene: objects settled, surroundings, camera, rendering, sensor noise, and the
    imprecise extrinsics to write."""
    cfg = config.realistic
    rng = seeding.stream(seq, 0)
    for attempt in range(300):  # noqa: B007 (reported after the loop)
        d = _draw_realistic(category, rng, world, renderer, intr, cfg)
        if d is not None:
            break
    else:
        raise RuntimeError(f"could not generate a valid '{category}' scene")
    T_world_cam, n = d["T_world_cam"], len(d["ids"])
    colors = [tuple(rng.uniform(0.15, 0.9, 3)) for _ in d["meshes"]] + [s.color for s in d["slabs"]]
    rgb = realistic_rgb(renderer, intr, T_world_cam, d["all_meshes"], colors, d["T_scene"], rng, cfg.rgb_noise)
    noisy = depth_noise.apply_sensor_noise(d["clean"], K_DEFAULT, rng, cfg.sensor)
    T_given, err = surroundings.perturb_extrinsics(rng, T_world_cam, cfg.extrinsics_error)
    return {
        "ids": d["ids"],
        "roles": d["roles"],
        "meshes": d["meshes"][:n],
        "T_world_obj": d["T_all"][:n],
        "T_world_cam": T_world_cam,
        "T_world_cam_given": T_given,
        "masks": d["masks"],
        "noisy": noisy,
        "rgb": rgb,
        "attempts": attempt + 1,
        "meta": _realistic_meta(d, T_world_cam, err, intr),
    }


def generate(out: str | Path, config: GeneratorConfig = GeneratorConfig(), progress: bool = True) -> Path:
    """Write a dataset to ``out`` (replaced if it exists) and return its path.

    The dataset is built in a temporary folder beside ``out`` and renamed into place, so an
    interrupted run leaves no half-written dataset.
    """
    import trimesh

    check_categories(config.categories, config.profile)
    out = Path(out)
    ids_written = model_ids(config.profile)
    axes = random_model_axes(config.seed, ids_written) if config.random_model_axes else None
    with atomic.atomic_dir(out) as tmp:
        write_models(tmp, ids_written if (config.profile == "realistic" or axes) else None, axes)
        bop_io.save_models_eval(tmp)
        bop_io.save_camera_json(tmp / "camera.json", bop_io.DatasetCamera(K_DEFAULT, WIDTH, HEIGHT, DEPTH_SCALE))
        meshes_by_id = {i: trimesh.creation.box(box_size_m(i)) for i in BOXES_MM}
        phys_cfg = PhysicsConfig.plain(max_time_s=config.settle_time_s, rest_linear_m_s=0.002, rest_angular_rad_s=0.01)
        world = PhysicsWorld(phys_cfg)
        renderer = Renderer(WIDTH, HEIGHT)
        intr = camera.Intrinsics.from_K(K_DEFAULT, WIDTH, HEIGHT)
        targets, scene_meta = [], {}
        categories = [c for c in config.categories for _ in range(config.scenes_per_category)]
        for scene_id, category in enumerate(categories, start=1):
            s = _draw_scene(category, scene_id, world, renderer, intr, meshes_by_id, config)
            _write_scene(tmp / "test" / f"{scene_id:06d}", s, renderer, intr, config.extrinsics, axes)
            targets += [{"scene_id": scene_id, "im_id": 0, "obj_id": i, "inst_count": 1} for i in s["ids"]]
            scene_meta[str(scene_id)] = {"category": category, "roles": s["roles"], "obj_ids": s["ids"], **s["meta"]}
            if progress:
                print(
                    f"scene {scene_id:6d} {category:9s} objects {s['ids']} (attempts {s['attempts']})", file=sys.stderr
                )
        world.close()
        renderer.close()
        bop_io.save_targets(tmp / "test_targets_bop19.json", targets)
        atomic.write_json(tmp / "dataset_info.json", _dataset_info(out.name, config, scene_meta))
    return out


def check_categories(categories, profile: str) -> None:
    """ValueError on an unknown profile or category, or a harder category (:data:`EXTRA_CATEGORIES`,
    drawn from the realistic profile's models) asked of the tabletop profile."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; choose from {PROFILES}")
    bad = [c for c in categories if c not in ALL_CATEGORIES]
    if bad:
        raise ValueError(f"unknown categories {bad}; choose from {list(ALL_CATEGORIES)}")
    extra = [c for c in categories if c in EXTRA_CATEGORIES]
    if extra and profile != "realistic":
        raise ValueError(f"categories {extra} need the realistic profile (its models)")


def _draw_scene(category, scene_id, world, renderer, intr, meshes_by_id, config: GeneratorConfig) -> dict:
    """Scene ``scene_id`` of the profile, drawn from its own seed (:func:`_realistic_scene`,
    :func:`_tabletop_scene`); RuntimeError naming the scene when every try failed."""
    try:
        if config.profile == "realistic":
            seq = seeding.image_seed(config.seed, scene_id, 0)
            return _realistic_scene(category, seq, world, renderer, intr, config)
        rng = np.random.default_rng([config.seed, scene_id])
        return _tabletop_scene(category, rng, world, renderer, intr, meshes_by_id, config)
    except RuntimeError as e:
        raise RuntimeError(f"{e} (scene {scene_id})") from None


def _write_scene(sdir: Path, s: dict, renderer, intr, extrinsics: bool, axes: dict | None) -> None:
    """The scene's one image (:class:`bop_scene.BopScene`): extrinsics written when ``extrinsics``
    (the given ones: perturbed in the realistic profile), the models turned by ``axes`` against
    the boxes when given."""
    T_box_model = [np.eye(4) if axes is None else make_transform(axes[i].T, np.zeros(3)) for i in s["ids"]]
    image = bop_scene.SceneImage(
        rgb=s["rgb"],
        depth_m=s["noisy"],
        T_world_cam=s["T_world_cam"],
        T_world_cam_written=s["T_world_cam_given"] if extrinsics else None,
        obj_ids=s["ids"],
        meshes=s["meshes"],
        T_world_obj=s["T_world_obj"],
        masks=s["masks"],
        T_obj_model=T_box_model,
    )
    scene = bop_scene.BopScene(sdir, K_DEFAULT, renderer, intr)
    scene.write_image(0, image)
    scene.write_json()


def _dataset_info(name: str, config: GeneratorConfig, scene_meta: dict) -> dict:
    if config.profile == "tabletop":
        description = (
            "plausible synthetic cuboid scenes (Table I categories), physically settled, Kinect-like depth noise"
        )
    else:
        description = (
            "plausible synthetic cuboid scenes (Table I categories), physically settled, on a finite table "
            "with floor and walls, imprecise extrinsics, distractors and cans, sensor artefacts"
        )
    return {
        "name": name,
        "description": description,
        "generator": {
            "seed": config.seed,
            "scenes_per_category": config.scenes_per_category,
            "categories": list(config.categories),
            "profile": config.profile,
            "extrinsics": config.extrinsics,
            "random_model_axes": config.random_model_axes,
        },
        "scenes": scene_meta,
    }


def strip_extrinsics(src: str | Path, dst: str | Path) -> Path:
    """A copy of the dataset ``src`` at ``dst`` (replaced) whose ``scene_camera.json`` files have no
    ``cam_R_w2c``/``cam_t_w2c``: the same scenes, for the estimator to find the table itself."""
    src, dst = Path(src), Path(dst)
    with atomic.atomic_dir(dst) as tmp:
        shutil.copytree(src, tmp, dirs_exist_ok=True)
        for path in sorted(tmp.glob("*/*/scene_camera.json")):
            cams = bop_io.load_scene_camera(path)
            bop_io.save_scene_camera(path, {k: CameraRecord(c.K, c.depth_scale) for k, c in cams.items()})
        info_path = tmp / "dataset_info.json"
        if info_path.exists():
            info = json.loads(info_path.read_text())
            info["name"] = dst.name
            info.setdefault("generator", {})["extrinsics"] = False
            atomic.write_json(info_path, info)
    return dst


def build_parser(prog: str = "plausible generate cuboids") -> argparse.ArgumentParser:
    """The generator's options (``--help``)."""
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--out", required=True, help="dataset directory to write (replaced if present)")
    ap.add_argument(
        "--scenes-per-category", type=int, default=GeneratorConfig.scenes_per_category, help="scenes of each category"
    )
    ap.add_argument(
        "--categories",
        default=",".join(CATEGORIES),
        help=f"comma-separated subset of {','.join(ALL_CATEGORIES)} (default: the paper's; "
        f"the harder {','.join(EXTRA_CATEGORIES)}: realistic profile only)",
    )
    cli.add_seed(ap, "the seed of random draws (per-scene streams derive from it)")
    ap.add_argument(
        "--profile",
        choices=PROFILES,
        default="realistic",
        help="realistic: finite table, floor, walls, distractors, cans, imprecise extrinsics, sensor artefacts; "
        "tabletop: boxes on an endless table, exact extrinsics (the reference outputs)",
    )
    ap.add_argument(
        "--no-extrinsics", action="store_true", help="write no cam_R_w2c/cam_t_w2c: the estimator finds the table"
    )
    ap.add_argument(
        "--random-model-axes",
        action="store_true",
        help="turn each model's frame arbitrarily against its box's axes (meshes in models/ rotated)",
    )
    return ap


def config_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> GeneratorConfig:
    """The generator's configuration from parsed ``args`` (``ap.error`` on unknown categories)."""
    cats = tuple(c.strip() for c in args.categories.split(",") if c.strip())
    try:
        check_categories(cats, args.profile)
    except ValueError as e:
        ap.error(str(e))
    return GeneratorConfig(
        scenes_per_category=args.scenes_per_category,
        categories=cats,
        seed=args.seed,
        profile=args.profile,
        extrinsics=not args.no_extrinsics,
        random_model_axes=args.random_model_axes,
    )


def run_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace, progress: bool) -> int:
    """Generate the dataset the arguments describe and say where it is."""
    config = config_from_args(ap, args)
    if args.seed in MEASUREMENT_SEEDS:
        print(f"note: seed {args.seed} is a measurement seed (1000-1999): do not tune on it", file=sys.stderr)
    path = generate(args.out, config, progress=progress)
    print(f"wrote {path}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible generate cuboids") -> int:
    """Command line: ``plausible generate cuboids --out DIR [--profile realistic|tabletop] ...``."""
    ap = build_parser(prog)
    return cli.run_main(ap, argv, lambda args, progress: run_from_args(ap, args, progress))


if __name__ == "__main__":
    sys.exit(main())
