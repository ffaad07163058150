"""Synthetic BOP datasets of manipulation sequences: boxes on a table while a robot picks, places,
pushes and stacks them, one frame after each step, every step settled by pybullet.

Each scene starts from ``--objects`` boxes (default 4; distinct models of the cuboid generator's
realistic set, so an obj_id names one instance) put down in a small area, some on another, and
settled; the table, floor, legs and wall, the camera (0.7-1.5 m at 35-70 deg), the imprecise
extrinsics (the truth in ``dataset_info.json``), the colour image and the sensor's artefacts are
the cuboid generator's realistic profile's. Between two consecutive frames nothing changes, or
one box is picked (absent from the following frames until placed back), placed at a free spot of
the table (upright or on a side), pushed (3-15 cm and/or turned) or stacked onto another box
(:mod:`plausible.pipeline.synth.sequences`), and the scene settled again. An action is kept only
when every box not acted on stays within 2 mm and 1 deg while settling (it is then written
exactly where it was), the scene is at rest (moves < 2 mm in one more second), the acted box
ended where the action meant it to (moved > 1 cm or > 5 deg up to its symmetries when it was there
before: :func:`plausible.pipeline.events.is_moved`, the tracker's rule) and every
present box is at least 10 % visible; else another action is drawn. ``--camera moving`` orbits
the camera a few degrees (a centimetre or two) per frame, each frame's extrinsics written with
the scene's one calibration error.

The dataset has ``"sequence": true`` in ``dataset_info.json``; a scene's images are its frames in
time order (im_id 0..N-1); ``scene_gt.json`` lists the boxes present in each frame,
``test_targets_bop19.json`` every box of the scene in every frame (the estimator finds which are
absent), and ``scene_events.json`` (an extension) each frame's events against the previous one:
``{"<im_id>": [{"obj_id", "event": "moved"|"added"|"removed", "action": "pick"|"place"|"push"|"stack"}]}``
(``[]`` for frame 0 and the frames where nothing changed). Masks and ``scene_gt_info.json`` as
the other generators write them.

Run ``plausible generate sequences --out DIR --scenes 5`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from plausible.datasets import atomic, bop_io
from plausible.jobs.common import cli
from plausible.jobs.generate import bop_scene, realistic_scene
from plausible.jobs.generate.bop_scene import DEPTH_SCALE
from plausible.pipeline import seeding
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import invert_transform, matrix_to_pose7, pose7_to_matrix
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.synth import depth_noise, distractors, realistic, surroundings
from plausible.pipeline.synth import sequences as sq
from plausible.pipeline.synth.cuboid_scenes import REALISTIC_POOLS, box_size_m
from plausible.pipeline.synth.distractors import Shape

CAMERAS = ("fixed", "moving")
BOX_POOL = tuple(REALISTIC_POOLS.clutter)  # the boxes a scene draws from (distinct models)
TABLE_ROOM_M = 0.15  # the table holds a disc of this radius about the first frame's boxes


@dataclass(frozen=True)
class SequenceGeneratorConfig:
    """Options of the generator."""

    scenes: int = 5
    objects: tuple = (4, 4)  # inclusive range of boxes per scene
    seed: int = 0
    camera: str = "fixed"  # "fixed" or "moving" (orbiting slowly)
    width: int = 640
    height: int = 480
    distractors: bool = False  # unlisted distractors beside the boxes (the realistic profile's draws), never acted on
    extrinsics: bool = True  # write cam_R_w2c / cam_t_w2c (perturbed; the truth in dataset_info)
    settle_time_s: float = 3.0  # pybullet settles a step at most this long ...
    rest_check_s: float = 1.0  # ... and the scene then moves at most rest_check_m in this long
    rest_check_m: float = 0.002
    start_drift_m: float = 0.02  # the first frame's boxes move at most this while settling
    min_visible_fraction: float = 0.1  # every present box at least this visible in every frame
    action_tries: int = 15  # actions drawn for a step before the scene is drawn again
    scene_tries: int = 20
    sequence: sq.SequenceConfig = field(default_factory=sq.SequenceConfig)
    orbit: sq.OrbitConfig = field(default_factory=sq.OrbitConfig)
    realistic: realistic.RealisticConfig = field(default_factory=realistic.RealisticConfig)

    def K(self) -> np.ndarray:
        """(3, 3) the intrinsics: the cuboid generator's, scaled to the image size."""
        return realistic.K_DEFAULT * np.array([[self.width / 640], [self.height / 480], [1.0]])


@dataclass
class _Stage:
    """What a scene keeps over its frames; objects are the listed boxes, then the distractors."""

    ids: list  # obj_id per object, 0 for a distractor
    n_listed: int
    shapes: list  # distractors.Shape per object
    meshes: list  # trimesh per object (m, own frame)
    specs: list  # BodySpec per object
    colors: list  # RGB in [0, 1] per object
    slabs: list  # surroundings.Slab
    cameras: np.ndarray  # (n, 4, 4) T_world_cam per frame (the truth)
    written: np.ndarray  # (n, 4, 4) the extrinsics written per frame
    ws: sq.Workspace  # where boxes may be put (cameras: none; a step adds those still to come)
    light: tuple  # (T_world_light, intensity)
    meta: dict


@dataclass
class _Frame:
    """One frame: which objects are present, every object's pose, what changed, what the camera sees."""

    present: np.ndarray  # (k,) bool
    T_world_obj: np.ndarray  # (k, 4, 4); an absent object's row is its last pose
    action: str | None
    events: list
    clean_depth_m: np.ndarray  # (h, w)
    masks: list  # (silhouette, visible mask) per present listed box, in obj order
    visib: list


# --------------------------------------------------------------------------- physics
def _settle(world, specs: list, T_start: np.ndarray) -> np.ndarray | None:
    """The objects (``specs``, poses ``T_start`` (m, 4, 4)) settled; None when not at rest in time."""
    world.set_bodies(specs)
    states, ok, _ = world.project(matrix_to_pose7(T_start))
    return pose7_to_matrix(states) if ok else None


def _at_rest(world, specs: list, T: np.ndarray, cfg: SequenceGeneratorConfig) -> bool:
    """Whether the objects at ``T`` (m, 4, 4) move at most ``rest_check_m`` in ``rest_check_s``."""
    world.set_bodies(specs)
    return bool(world.displacement(matrix_to_pose7(T), cfg.rest_check_s).max() <= cfg.rest_check_m)


def _settle_step(world, stage: _Stage, prev: _Frame, present: np.ndarray, T_start: np.ndarray, acted: int, cfg):
    """Every object's poses (k, 4, 4) once the present ones settled from ``T_start``, the ones not
    acted on put back exactly where ``prev`` had them; None when they moved farther than the
    tolerance, or the result is not at rest."""
    idx = np.flatnonzero(present)
    specs = [stage.specs[i] for i in idx]
    settled = _settle(world, specs, T_start[idx])
    if settled is None:
        return None
    T = T_start.copy()
    T[idx] = settled
    untouched = prev.present & present
    untouched[acted] = False
    if not sq.untouched_still(prev.T_world_obj, T, untouched, cfg.sequence):
        return None
    T[untouched] = prev.T_world_obj[untouched]
    return T if _at_rest(world, specs, T[idx], cfg) else None


# --------------------------------------------------------------------------- rendering
def _scene_meshes(stage: _Stage, present: np.ndarray, T: np.ndarray, with_colors: bool = False):
    """(meshes, poses (m, 4, 4), colors) of the present objects and the surroundings."""
    import trimesh

    idx = np.flatnonzero(present)
    meshes = [stage.meshes[i] for i in idx] + [trimesh.creation.box(s.size_m) for s in stage.slabs]
    T_all = np.concatenate([T[idx], np.stack([s.T_world for s in stage.slabs])])
    colors = [stage.colors[i] for i in idx] + [s.color for s in stage.slabs] if with_colors else None
    return meshes, T_all, colors


def _listed_present(stage: _Stage, present: np.ndarray) -> np.ndarray:
    """Indices of the present listed boxes (scene_gt order)."""
    idx = np.flatnonzero(present)
    return idx[idx < stage.n_listed]


def _observe(renderer, intr, stage: _Stage, t: int, present: np.ndarray, T: np.ndarray, cfg):
    """(clean depth, masks, visible fractions) of frame ``t`` with the objects ``present`` at ``T``;
    None when a present box is less visible than ``min_visible_fraction``."""
    T_cam = stage.cameras[t]
    meshes, T_all, _ = _scene_meshes(stage, present, T)
    clean = renderer.render_depth(renderer.make_scene(meshes, intr, T_cam, with_table=False), T_all)
    listed = _listed_present(stage, present)
    masks = bop_scene.object_masks(renderer, [stage.meshes[i] for i in listed], intr, T_cam, T[listed], clean)
    visib = [float(vis.sum() / sil.sum()) if sil.any() else 0.0 for sil, vis in masks]
    if min(visib, default=1.0) < cfg.min_visible_fraction:
        return None
    return clean, masks, visib


def _images(rng, renderer, intr, stage: _Stage, t: int, f: _Frame, cfg) -> tuple[np.ndarray, np.ndarray]:
    """(rgb (h, w, 3) uint8, sensor depth (h, w) m) of frame ``t``."""
    meshes, T_all, colors = _scene_meshes(stage, f.present, f.T_world_obj, with_colors=True)
    rc = cfg.realistic
    rgb = realistic_scene.realistic_rgb(
        renderer, intr, stage.cameras[t], meshes, colors, T_all, rng, rc.rgb_noise, stage.light
    )
    return rgb, depth_noise.apply_sensor_noise(f.clean_depth_m, cfg.K(), rng, rc.sensor)


# --------------------------------------------------------------------------- steps
def _still(renderer, intr, stage: _Stage, prev: _Frame, t: int, cfg) -> _Frame | None:
    """Frame ``t`` with nothing changed (None when the camera moved and a box is hidden now)."""
    if np.array_equal(stage.cameras[t], stage.cameras[t - 1]):
        seen = (prev.clean_depth_m, prev.masks, prev.visib)
    else:
        seen = _observe(renderer, intr, stage, t, prev.present, prev.T_world_obj, cfg)
    return None if seen is None else _Frame(prev.present, prev.T_world_obj, None, [], *seen)


def _act(rng, world, renderer, intr, stage: _Stage, prev: _Frame, t: int, cfg) -> _Frame | None:
    """Frame ``t`` after one drawn action, settled and checked; None when the action fails."""
    n, sc = stage.n_listed, cfg.sequence
    resting = sq.on_table(stage.shapes[:n], prev.T_world_obj[:n], sc.on_table_m)
    action = sq.choose_action(rng, prev.present[:n], resting, sc)
    if action is None:
        return None
    ws = stage.ws.seen_by(stage.cameras[t:])
    T_new = sq.propose(rng, action, stage.shapes, prev.present, prev.T_world_obj, ws, sc)
    if T_new is None:
        return None
    i = action.index
    present, T = prev.present.copy(), prev.T_world_obj.copy()
    present[i], T[i] = action.kind != "pick", T_new
    T = _settle_step(world, stage, prev, present, T, i, cfg)
    if T is None or not sq.result_ok(action, stage.shapes, bool(prev.present[i]), prev.T_world_obj, T, ws, sc):
        return None
    seen = _observe(renderer, intr, stage, t, present, T, cfg)
    if seen is None:
        return None
    events = sq.frame_events(
        stage.ids[:n], stage.shapes[:n], prev.present[:n], prev.T_world_obj[:n], present[:n], T[:n], action.kind, sc
    )
    return _Frame(present, T, action.kind, events, *seen)


def _step(rng, world, renderer, intr, stage: _Stage, prev: _Frame, t: int, cfg) -> _Frame | None:
    """Frame ``t``: unchanged with ``still_probability``, else after the first of
    ``action_tries`` actions that passes; None when every try failed."""
    if rng.random() < cfg.sequence.still_probability:
        f = _still(renderer, intr, stage, prev, t, cfg)
        if f is not None:
            return f
    for _ in range(cfg.action_tries):
        f = _act(rng, world, renderer, intr, stage, prev, t, cfg)
        if f is not None:
            return f
    return None


# --------------------------------------------------------------------------- the first frame
def _objects(rng, k: int, cfg: SequenceGeneratorConfig):
    """``k`` boxes: (obj_ids, shapes, meshes, poses (k, 4, 4) before settling), or None when the
    layout found no room."""
    ids = [int(i) for i in rng.choice(BOX_POOL, size=k, replace=False)]
    shapes = [Shape("box", tuple(float(x) for x in box_size_m(i))) for i in ids]
    T = sq.initial_layout(rng, shapes, cfg.sequence)
    return None if T is None else (ids, shapes, [realistic_scene.model_mesh(i) for i in ids], T)


def _with_distractors(rng, shapes: list, meshes: list, T: np.ndarray, cfg):
    """The boxes and, with ``cfg.distractors``, the realistic profile's distractors placed beside
    them: (shapes, meshes, poses), or None when one finds no room."""
    dc = cfg.realistic.distractors
    if not cfg.distractors or rng.random() >= dc.probability:
        return shapes, meshes, T
    placed = list(zip(shapes, T))
    for _ in range(2 if rng.random() < dc.two_probability else 1):
        shape = distractors.sample_distractor(rng, dc)
        T_d = distractors.place_beside(rng, shape, placed, bool(rng.random() < dc.touching_probability), dc)
        if T_d is None:
            return None
        placed.append((shape, T_d))
    extra = [realistic_scene.shape_mesh(s) for s, _ in placed[len(shapes) :]]
    return [s for s, _ in placed], meshes + extra, np.stack([T for _, T in placed])


def _settled_start(rng, world, k: int, cfg: SequenceGeneratorConfig):
    """The first frame's ``k`` boxes (and distractors) settled: (ids, shapes, meshes, specs, poses), or None."""
    got = _objects(rng, k, cfg)
    if got is None:
        return None
    ids, *rest = got
    rest = _with_distractors(rng, *rest, cfg)
    if rest is None:
        return None
    shapes, meshes, T0 = rest
    specs = [realistic_scene.shape_body(m, s) for m, s in zip(meshes, shapes)]
    T = _settle(world, specs, T0)
    if T is None or np.linalg.norm(T[:, :2, 3] - T0[:, :2, 3], axis=1).max() > cfg.start_drift_m:
        return None
    if min(sq.lowest_z(s, Ti) for s, Ti in zip(shapes, T)) < -0.002 or not _at_rest(world, specs, T, cfg):
        return None
    return ids + [0] * (len(shapes) - len(ids)), shapes, meshes, specs, T


def _cameras(rng, T_cam0: np.ndarray, centre: np.ndarray, points: np.ndarray, intr, n_frames: int, cfg):
    """(n, 4, 4) the frames' cameras: ``T_cam0`` throughout, or an orbit from it that keeps
    ``points`` (k, 3) in view (None when five orbits do not)."""
    if cfg.camera == "fixed":
        return np.repeat(T_cam0[None], n_frames, axis=0)
    for _ in range(5):
        cams = sq.orbit(rng, T_cam0, centre, n_frames, cfg.orbit, cfg.realistic.camera)
        if sq.cameras_in_view(cams, intr, points, cfg.realistic.border_margin_px):
            return cams
    return None


def _table_and_cameras(rng, shapes: list, T: np.ndarray, n: int, intr, n_frames: int, cfg):
    """A table under the objects (``shapes`` at ``T`` (m, 4, 4), the first ``n`` the boxes) with
    room about them, and the frames' cameras (n_frames, 4, 4); None when no camera sees the boxes."""
    rc = cfg.realistic
    centre = np.array([*T[:n, :2, 3].mean(axis=0), 0.0])
    a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    room = centre[:2] + TABLE_ROOM_M * sq.area_scale(n) * np.stack([np.cos(a), np.sin(a)], axis=1)
    footprint = [distractors.surface_points(s, Ti, 0.01)[:, :2] for s, Ti in zip(shapes, T)]
    table = surroundings.sample_table(rng, np.concatenate(footprint + [room]), rc.surroundings)
    points = np.concatenate([distractors.surface_points(s, Ti, 0.02) for s, Ti in zip(shapes[:n], T[:n])])
    view = (rc.camera, rc.border_margin_px, rc.min_floor_fraction)
    T_cam0 = surroundings.sample_view(rng, centre, points, intr, table, *view)
    cams = None if T_cam0 is None else _cameras(rng, T_cam0, centre, points, intr, n_frames, cfg)
    return None if cams is None else (table, cams)


def _stage(rng, world, intr, k: int, n_frames: int, cfg) -> tuple[_Stage, np.ndarray] | None:
    """A scene's table, surroundings, cameras, colours and light, and its first frame's poses
    (m, 4, 4) of ``k`` boxes (and distractors) settled; None when a draw fails (no room, no view)."""
    got = _settled_start(rng, world, k, cfg)
    if got is None:
        return None
    ids, shapes, meshes, specs, T = got
    n, rc, sc = k, cfg.realistic, cfg.sequence
    got = _table_and_cameras(rng, shapes, T, n, intr, n_frames, cfg)
    if got is None:
        return None
    table, cams = got
    slabs = surroundings.surroundings_slabs(rng, table, cams[0], rc.surroundings)
    T_given0, err = surroundings.perturb_extrinsics(rng, cams[0], rc.extrinsics_error)
    centre = T[:n, :2, 3].mean(axis=0)
    radius = sc.workspace_radius_m * sq.area_scale(n)
    ws = sq.Workspace(centre, radius, table, sc.table_margin_m, intr=intr, margin_px=rc.border_margin_px)
    light = realistic.room_light(rng)
    colors = [tuple(rng.uniform(0.15, 0.9, 3)) for _ in meshes]
    written = sq.written_cameras(cams, T_given0)
    stage = _Stage(ids, n, shapes, meshes, specs, colors, slabs, cams, written, ws, light, {})
    stage.meta = _scene_meta(stage, table, T, intr, err if cfg.extrinsics else None, cfg)
    return stage, T


def _first_frame(rng, world, renderer, intr, k: int, n_frames: int, cfg) -> tuple[_Stage, _Frame] | None:
    """The stage and frame 0 of ``k`` boxes (None when a draw fails or a box is hidden from the start)."""
    got = _stage(rng, world, intr, k, n_frames, cfg)
    if got is None:
        return None
    stage, T = got
    present = np.ones(len(stage.ids), bool)
    seen = _observe(renderer, intr, stage, 0, present, T, cfg)
    return None if seen is None else (stage, _Frame(present, T, None, [], *seen))


def _sequence(rng, world, renderer, intr, cfg) -> tuple[_Stage, list[_Frame], int]:
    """A scene's stage and frames, and the attempts it took; RuntimeError when every attempt failed."""
    k = int(rng.integers(cfg.objects[0], cfg.objects[1] + 1))
    n_frames = int(rng.integers(cfg.sequence.frames[0], cfg.sequence.frames[1] + 1))
    for attempt in range(1, cfg.scene_tries + 1):
        first = _first_frame(rng, world, renderer, intr, k, n_frames, cfg)
        if first is None:
            continue
        stage, frames = first[0], [first[1]]
        while len(frames) < n_frames:
            f = _step(rng, world, renderer, intr, stage, frames[-1], len(frames), cfg)
            if f is None:
                break
            frames.append(f)
        if len(frames) == n_frames:
            return stage, frames, attempt
    raise RuntimeError(f"no sequence of {k} boxes and {n_frames} frames in {cfg.scene_tries} attempts")


# --------------------------------------------------------------------------- files
def _w2c(T_world_cam: np.ndarray) -> dict:
    T_cw = invert_transform(T_world_cam)
    return {"cam_R_w2c_true": T_cw[:3, :3].reshape(-1).tolist(), "cam_t_w2c_true": (T_cw[:3, 3] * 1000.0).tolist()}


def _scene_meta(stage: _Stage, table, T_start: np.ndarray, intr, err: dict | None, cfg) -> dict:
    """``dataset_info.json``'s record of a scene: boxes, the true cameras (frame 0's as the cuboid
    generator writes it, then every frame's), surroundings, distractors (at ``T_start`` (k, 4, 4),
    where they stay)."""
    n, cams = stage.n_listed, stage.cameras
    eye, centre = cams[0][:3, 3], np.array([*stage.ws.centre_xy_m, 0.0])
    dist = float(np.linalg.norm(eye - centre))
    floor = next(s for s in stage.slabs if s.kind == "floor")
    return {
        "category": "sequence",
        "obj_ids": stage.ids[:n],
        "roles": ["box"] * n,
        "camera": {
            "mode": cfg.camera,
            "distance_m": dist,
            "elevation_deg": float(np.rad2deg(np.arcsin((eye[2] - centre[2]) / dist))),
            **_w2c(cams[0]),
            "extrinsics_error": err,
            "floor_fraction": surroundings.floor_fraction(cams[0], intr, table),
            "frames_true": {str(t): _w2c(T) for t, T in enumerate(cams)},
        },
        "surroundings": {
            "table_size_m": table.size_m.tolist(),
            "table_centre_xy_m": table.centre_xy_m.tolist(),
            "table_yaw_rad": float(table.yaw_rad),
            "floor_z_m": float(floor.T_world[2, 3] + floor.size_m[2] / 2),
            "legs": any(s.kind == "leg" for s in stage.slabs),
            "wall": any(s.kind == "wall" for s in stage.slabs),
        },
        "companions": [
            {"obj_id": 0, "kind": s.kind, "dims_mm": [round(x * 1000.0, 2) for x in s.dims_m], "T_world": Ti.tolist()}
            for s, Ti in zip(stage.shapes[n:], T_start[n:])
        ],
    }


def _write_scene(sdir: Path, stage: _Stage, frames: list[_Frame], rng, renderer, intr, cfg) -> None:
    """The scene's frames (:class:`bop_scene.BopScene`) and ``scene_events.json``."""
    scene = bop_scene.BopScene(sdir, cfg.K(), renderer, intr)
    for t, f in enumerate(frames):
        rgb, depth = _images(rng, renderer, intr, stage, t, f, cfg)
        listed = _listed_present(stage, f.present)
        image = bop_scene.SceneImage(
            rgb=rgb,
            depth_m=depth,
            T_world_cam=stage.cameras[t],
            T_world_cam_written=stage.written[t] if cfg.extrinsics else None,
            obj_ids=[stage.ids[i] for i in listed],
            meshes=[stage.meshes[i] for i in listed],
            T_world_obj=f.T_world_obj[listed],
            masks=f.masks,
        )
        scene.write_image(t, image)
    scene.write_json()
    atomic.write_json(sdir / "scene_events.json", {str(t): f.events for t, f in enumerate(frames)})


def _progress(scene_id: int, stage: _Stage, frames: list[_Frame], attempts: int, seconds: float) -> str:
    actions = Counter(f.action for f in frames[1:] if f.action)
    summary = ", ".join(f"{k} {actions[k]}" for k in sq.ACTIONS if actions[k]) or "none"
    return (
        f"scene {scene_id:4d}: boxes {stage.ids[: stage.n_listed]}, {len(frames)} frames, actions: {summary} "
        f"(attempts {attempts}, {seconds:.1f} s)"
    )


def sequence_targets(scene_id: int, obj_ids: list[int], n_frames: int) -> list[dict]:
    """``test_targets_bop19.json`` rows of a sequence: every box of the scene in every frame (the
    estimator finds which are absent; ``scene_gt.json`` says which are present)."""
    return [
        {"scene_id": scene_id, "im_id": t, "obj_id": int(i), "inst_count": 1} for t in range(n_frames) for i in obj_ids
    ]


def _dataset_info(name: str, cfg: SequenceGeneratorConfig, meta: dict, seconds: float) -> dict:
    return {
        "name": name,
        "description": "plausible synthetic manipulation sequences: boxes on a table picked, placed, pushed and "
        "stacked between consecutive frames, settled by pybullet, realistic camera and sensor noise",
        "sequence": True,
        "generator": {
            "seed": cfg.seed,
            "scenes": cfg.scenes,
            "objects": list(cfg.objects),
            "frames": list(cfg.sequence.frames),
            "camera": cfg.camera,
            "width": cfg.width,
            "height": cfg.height,
            "distractors": cfg.distractors,
            "extrinsics": cfg.extrinsics,
            "seconds": round(seconds, 1),
        },
        "scenes": meta,
    }


def generate(out: str | Path, cfg: SequenceGeneratorConfig = SequenceGeneratorConfig(), progress: bool = True) -> Path:
    """Write a sequence dataset to ``out`` (replaced if it exists) and return its path.

    Built in a temporary folder beside ``out`` and renamed into place. Scene ``s`` is drawn from
    its own seed (:func:`plausible.pipeline.seeding.image_seed` of ``(seed, s, 0)``), so it does
    not depend on how many scenes are generated.
    """
    from plausible.workers.physics.world import PhysicsWorld
    from plausible.workers.rendering import Renderer

    check_config(cfg)
    out, t0 = Path(out), time.perf_counter()
    with atomic.atomic_dir(out) as tmp:
        realistic_scene.write_models(tmp, realistic_scene.model_ids("realistic"))
        bop_io.save_models_eval(tmp)
        K = cfg.K()
        bop_io.save_camera_json(tmp / "camera.json", bop_io.DatasetCamera(K, cfg.width, cfg.height, DEPTH_SCALE))
        world = PhysicsWorld(
            PhysicsConfig.plain(max_time_s=cfg.settle_time_s, rest_linear_m_s=0.002, rest_angular_rad_s=0.01)
        )
        renderer = Renderer(cfg.width, cfg.height)
        intr = camera.Intrinsics.from_K(K, cfg.width, cfg.height)
        targets, meta = [], {}
        for scene_id in range(1, cfg.scenes + 1):
            t_scene = time.perf_counter()
            seq = seeding.image_seed(cfg.seed, scene_id, 0)
            try:
                stage, frames, attempts = _sequence(seeding.stream(seq, 0), world, renderer, intr, cfg)
            except RuntimeError as e:
                raise RuntimeError(f"scene {scene_id}: {e}; check the options") from None
            _write_scene(tmp / "test" / f"{scene_id:06d}", stage, frames, seeding.stream(seq, 1), renderer, intr, cfg)
            targets += sequence_targets(scene_id, stage.meta["obj_ids"], len(frames))
            meta[str(scene_id)] = {**stage.meta, "frames": len(frames), "actions": [f.action for f in frames]}
            if progress:
                print(_progress(scene_id, stage, frames, attempts, time.perf_counter() - t_scene), file=sys.stderr)
        world.close()
        renderer.close()
        bop_io.save_targets(tmp / "test_targets_bop19.json", targets)
        atomic.write_json(tmp / "dataset_info.json", _dataset_info(out.name, cfg, meta, time.perf_counter() - t0))
    return out


def check_config(cfg: SequenceGeneratorConfig) -> None:
    """ValueError on a camera mode, box count or frame count the generator cannot do."""
    if cfg.camera not in CAMERAS:
        raise ValueError(f"unknown camera {cfg.camera!r}; choose from {CAMERAS}")
    lo, hi = cfg.objects
    if not 1 <= lo <= hi <= len(BOX_POOL):
        raise ValueError(f"objects {lo}-{hi}: a scene holds 1 to {len(BOX_POOL)} boxes (distinct models)")
    lo, hi = cfg.sequence.frames
    if not 1 <= lo <= hi:
        raise ValueError(f"frames {lo}-{hi}: need 1 <= lo <= hi")


def build_parser(prog: str = "plausible generate sequences") -> argparse.ArgumentParser:
    """The generator's options (``--help``)."""
    d = SequenceGeneratorConfig()
    ap = cli.job_parser(prog, __doc__)
    ap.add_argument("--out", required=True, help="dataset directory to write (replaced if present)")
    ap.add_argument("--scenes", type=int, default=d.scenes, help="scenes (one sequence each)")
    ap.add_argument("--objects", default="4", help=f"boxes per scene: N or 'lo-hi' (at most {len(BOX_POOL)})")
    ap.add_argument("--frames", default="10-30", help="frames per scene: N or 'lo-hi' (drawn per scene)")
    ap.add_argument("--camera", choices=CAMERAS, default=d.camera, help="fixed, or moving: orbiting slowly")
    ap.add_argument("--distractors", action="store_true", help="unlisted distractors beside the boxes in some scenes")
    ap.add_argument("--width", type=int, default=d.width, help="image width (px)")
    ap.add_argument("--height", type=int, default=d.height, help="image height (px)")
    cli.add_seed(ap, "the seed of random draws (per-scene streams derive from it)")
    ap.add_argument("--no-extrinsics", action="store_true", help="write no cam_R_w2c/cam_t_w2c")
    return ap


def _count_range(ap: argparse.ArgumentParser, text: str, name: str) -> tuple[int, int]:
    """``N`` or ``lo-hi`` as (lo, hi) (:func:`plausible.jobs.common.cli.int_range`)."""
    text = text.replace(",", "-")
    return cli.int_range(ap, text if "-" in text else f"{text}-{text}", name, "4 or 3-6")


def config_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> SequenceGeneratorConfig:
    """The generator's configuration from parsed ``args`` (``ap.error`` on bad counts)."""
    d = SequenceGeneratorConfig()
    cfg = SequenceGeneratorConfig(
        scenes=args.scenes,
        objects=_count_range(ap, args.objects, "--objects"),
        seed=args.seed,
        camera=args.camera,
        width=args.width,
        height=args.height,
        distractors=args.distractors,
        extrinsics=not args.no_extrinsics,
        sequence=replace(d.sequence, frames=_count_range(ap, args.frames, "--frames")),
    )
    try:
        check_config(cfg)
    except ValueError as e:
        ap.error(str(e))
    return cfg


def run_from_args(ap: argparse.ArgumentParser, args: argparse.Namespace, progress: bool) -> int:
    """Generate the dataset the arguments describe and say where it is."""
    print(f"wrote {generate(args.out, config_from_args(ap, args), progress=progress)}")
    return cli.EXIT_OK


def main(argv: list[str] | None = None, prog: str = "plausible generate sequences") -> int:
    """Command line: ``plausible generate sequences --out DIR [--scenes N] [--objects 4] [--frames 10-30]
    [--camera fixed|moving] [--distractors] [--seed S]`` (``-q``: no progress lines)."""
    ap = build_parser(prog)
    return cli.run_main(ap, argv, lambda args, progress: run_from_args(ap, args, progress))


if __name__ == "__main__":
    sys.exit(main())
