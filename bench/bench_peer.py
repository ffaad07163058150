"""Benchmark: the project's particle evaluator against the Blender peer, per core.

The scene, camera and particle distribution are those of the Blender peer
(``shared/peers/blender_pipf/pipf_blender.py``): 4 boxes dropped onto a 2x2 m table, seen
from 1 m at 50 deg elevation and azimuth -90 deg with a 57 deg horizontal field of view. The
particle sampler is the peer's, ported to a seeded numpy Generator, so with the same seed
both engines evaluate the same initial poses. The observed depth is the project's render of
the projected reference particle (the first sample), compared over every pixel of the image.

Both run pinned to one CPU with single-threaded llvmpipe/OpenMP/OpenBLAS; the peer runs only
when ``blender`` (with its ``python3-numpy``) is installed.

    python -m bench.bench_peer [--resolutions 160x120,640x480] [--particles N] [--seed 1000]
                               [--cpu C] [--no-peer] [--peer-dir DIR] [--json FILE]

The last line of stdout is one JSON object with every figure.
"""

from __future__ import annotations

import os

# Per core: single-threaded llvmpipe, OpenMP and OpenBLAS, set before numpy/pyrender load.
for _var in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import asdict, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bench import seeds  # noqa: E402

TABLE_TOP_M = 0.0
BOXES = (  # name, full extents (x, y, z) in m, mass in kg: the peer's
    ("box_a", (0.20, 0.10, 0.30), 1.50),
    ("box_b", (0.10, 0.10, 0.10), 0.40),
    ("box_c", (0.15, 0.08, 0.05), 0.25),
    ("box_d", (0.12, 0.12, 0.20), 0.90),
)
FRICTION = 0.6
CAM_DIST_M, CAM_ELEV_DEG, CAM_AZIM_DEG = 1.0, 50.0, -90.0
CAM_HFOV_DEG = 57.0
DISK_RADIUS_M = 0.3  # particles: box centres uniform in this disk about the table centre ...
DROP_HEIGHT_M = (0.05, 0.4)  # ... lowest corner this high above the table
PEER_H_S = 0.5  # the peer's simulated seconds per particle
DEFAULT_PARTICLES = {"160x120": 40, "640x480": 20}
DEFAULT_PEER_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "peers" / "blender_pipf"
REST_CHECK_S = 0.1  # honesty check: simulate the projected states this much further
WARN_MEAN_DROP_M = 0.1
WARN_REST_DISPLACEMENT_M = 0.005
WARN_BELOW_TABLE_M = -0.003
BOX_PIXEL_TOL_M = 0.005  # a pixel shows a box when nearer than the table-only render by this


# --------------------------------------------------------------------------------------------
# scene, camera and particles (the peer's)
# --------------------------------------------------------------------------------------------
def pin_to_cpu(cpu: int) -> None:
    """Pin every thread of this process (and the threads and children it starts) to one CPU.

    Parameters
    ----------
    cpu : int
        CPU index, one of ``os.sched_getaffinity(0)``.
    """
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), {cpu})
        except OSError:  # a thread that ended meanwhile
            pass
    os.sched_setaffinity(0, {cpu})


def box_models() -> tuple:
    """The peer's 4 boxes as ``ObjectModel`` objects (model frame = box centre).

    Returns
    -------
    tuple of plausible.pipeline.types.ObjectModel
    """
    import trimesh

    from plausible.pipeline.types import ObjectModel

    models = []
    for i, (name, extents_m, mass_kg) in enumerate(BOXES):
        size_m = np.array(extents_m, dtype=np.float64)
        mesh = trimesh.creation.box(size_m)
        models.append(
            ObjectModel(
                obj_id=i + 1,
                vertices=np.asarray(mesh.vertices, dtype=np.float64),
                faces=np.asarray(mesh.faces, dtype=np.int64),
                size=size_m,
                diameter=float(np.linalg.norm(size_m)),
                is_box=True,
                mass_kg=mass_kg,
                friction=FRICTION,
                restitution=0.0,
                name=name,
            )
        )
    return tuple(models)


def peer_camera(width: int, height: int):
    """The peer's camera: intrinsics of the full image and its pose.

    Blender's camera fits the 57 deg field of view horizontally with square pixels and the
    principal point at the image centre; in this project's convention (integer pixel centres)
    that is ``cx = (width - 1) / 2``.

    Returns
    -------
    intr : plausible.pipeline.geometry.camera.Intrinsics
    T_world_cam : (4, 4) float64
        OpenCV camera looking at the table centre, image up toward +z.
    """
    from plausible.pipeline.geometry.camera import Intrinsics
    from plausible.pipeline.synth.views import look_at

    f_px = 0.5 * width / math.tan(math.radians(CAM_HFOV_DEG) / 2.0)
    intr = Intrinsics(f_px, f_px, (width - 1) / 2.0, (height - 1) / 2.0, int(width), int(height))
    el, az = math.radians(CAM_ELEV_DEG), math.radians(CAM_AZIM_DEG)
    target_world = np.array([0.0, 0.0, TABLE_TOP_M])
    eye_world = target_world + CAM_DIST_M * np.array(
        [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
    )
    return intr, look_at(eye_world, target_world)


def random_quat(rng: np.random.Generator) -> np.ndarray:
    """Uniform random unit quaternion (w, x, y, z), the peer's ``random_quat``.

    Parameters
    ----------
    rng : numpy.random.Generator

    Returns
    -------
    (4,) float64
    """
    u1, u2, u3 = rng.random(3)
    a, b = math.sqrt(1 - u1), math.sqrt(u1)
    return np.array(
        [
            a * math.sin(2 * math.pi * u2),
            a * math.cos(2 * math.pi * u2),
            b * math.sin(2 * math.pi * u3),
            b * math.cos(2 * math.pi * u3),
        ]
    )


def sample_poses(rng: np.random.Generator, models: tuple) -> np.ndarray:
    """One particle, the peer's ``sample_poses``: xy uniform in a 0.3 m disk, random
    orientation, lowest corner 0.05-0.4 m above the table; redrawn while bounding spheres overlap.

    The draws come in the peer's order, so a Generator seeded like the peer's gives its poses.

    Parameters
    ----------
    rng : numpy.random.Generator
    models : tuple of ObjectModel

    Returns
    -------
    (m, 7) float64
        World poses (x, y, z, qw, qx, qy, qz).
    """
    from plausible.pipeline.geometry.transforms import quat_to_matrix

    while True:
        poses, centres_world, radii_m = [], [], []
        for model in models:
            q_wxyz = random_quat(rng)
            R_world_obj = quat_to_matrix(q_wxyz)
            half_z_m = float(np.abs(R_world_obj[2, :]) @ model.half_extents)  # z half-extent, rotated
            rad_m = math.sqrt(rng.random()) * DISK_RADIUS_M
            th = rng.random() * 2 * math.pi
            p_world = np.array(
                [rad_m * math.cos(th), rad_m * math.sin(th), TABLE_TOP_M + rng.uniform(*DROP_HEIGHT_M) + half_z_m]
            )
            poses.append(np.concatenate([p_world, q_wxyz]))
            centres_world.append(p_world)
            radii_m.append(float(np.linalg.norm(model.half_extents)))
        m = len(models)
        if all(
            np.linalg.norm(centres_world[i] - centres_world[j]) > radii_m[i] + radii_m[j]
            for i in range(m)
            for j in range(i + 1, m)
        ):
            return np.array(poses)


def box_corners_world(states: np.ndarray, models: tuple) -> np.ndarray:
    """Corners of the boxes at ``states``.

    Parameters
    ----------
    states : (..., m, 7) float64
    models : tuple of ObjectModel

    Returns
    -------
    (..., m, 8, 3) float64
    """
    from plausible.pipeline.geometry.transforms import quat_to_matrix

    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners_obj = signs[None] * np.stack([m.half_extents for m in models])[:, None, :]  # (m, 8, 3)
    R = quat_to_matrix(states[..., 3:7])  # (..., m, 3, 3)
    return np.einsum("...ij,...kj->...ki", R, corners_obj) + states[..., None, :3]


def quat_angle_rad(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions (..., 4) (w, x, y, z)."""
    dot = np.abs(np.sum(q_a * q_b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def table_depth_analytic_m(intr, T_world_cam: np.ndarray) -> np.ndarray:
    """Planar depth (h, w) of the table plane z = 0 (0 where a ray misses it)."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(np.float64)
    rays_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    rays_world = rays_cam @ T_world_cam[:3, :3].T
    with np.errstate(divide="ignore"):
        z_m = (TABLE_TOP_M - T_world_cam[2, 3]) / rays_world[..., 2]
    return np.where(z_m > 0, z_m, 0.0)


def table_row_offset_px(table_depth_m: np.ndarray, intr, T_world_cam: np.ndarray) -> float:
    """Median row offset (pixels) at which a table-only render samples the table plane.

    Inverts the planar depth of the plane z = 0 for the image row each pixel's depth belongs
    to; 0 means depth sampled at the pixel centres. Valid for a camera whose x axis is
    horizontal (as the peer's is). A constant offset with no trend means the camera matches
    and only the renderer's sample position differs.
    """
    R_world_cam, t_z_m = T_world_cam[:3, :3], T_world_cam[2, 3]
    depth_m = table_depth_m.astype(np.float64)
    y_cam_m = -(t_z_m - TABLE_TOP_M + R_world_cam[2, 2] * depth_m) / R_world_cam[2, 1]
    v_eff = intr.fy * y_cam_m / depth_m + intr.cy
    return float(np.median(v_eff - np.arange(intr.height)[:, None]))


# --------------------------------------------------------------------------------------------
# honesty checks
# --------------------------------------------------------------------------------------------
def rest_check(specs: list, states: np.ndarray, duration_s: float) -> dict:
    """Simulate projected states further in a fresh world, starting from rest, with Bullet's
    plain dynamics (:meth:`PhysicsConfig.plain`: no analytic drop or topple, default damping).

    A state the projection really settled stays put; one that was cut short (or floats)
    moves on.

    Parameters
    ----------
    specs : list of BodySpec
    states : (k, m, 7) float64
        Projected world poses.
    duration_s : float

    Returns
    -------
    dict
        ``linear_m`` and ``angular_rad`` (k,) largest displacement of a box of each particle,
        ``speed_m_s`` and ``speed_rad_s`` (k,) largest final speed of a box of each particle.
    """
    import pybullet as pb

    from plausible.pipeline.pose.config import PhysicsConfig
    from plausible.workers.physics.world import PhysicsWorld

    # Bullet's own dynamics, nothing analytic: the projection's shortcuts do not judge themselves
    cfg = PhysicsConfig.plain(max_time_s=duration_s, min_time_s=duration_s)
    world = PhysicsWorld(cfg)
    world.set_bodies(specs)
    out = {key: np.empty(len(states)) for key in ("linear_m", "angular_rad", "speed_m_s", "speed_rad_s")}
    try:
        for i, state in enumerate(states):
            after, _, _ = world.project(state)
            vel = [pb.getBaseVelocity(b, physicsClientId=world.client) for b in world.bodies]
            out["linear_m"][i] = np.max(np.linalg.norm(after[:, :3] - state[:, :3], axis=1))
            out["angular_rad"][i] = np.max(quat_angle_rad(after[:, 3:], state[:, 3:]))
            out["speed_m_s"][i] = max(float(np.linalg.norm(lin)) for lin, _ in vel)
            out["speed_rad_s"][i] = max(float(np.linalg.norm(ang)) for _, ang in vel)
    finally:
        world.close()
    return out


def reprojection_check(physics_config, specs: list, particles: np.ndarray, states: np.ndarray) -> dict:
    """Project the initial particles again in a separate world: the evaluator's states must be
    reproduced (pybullet is deterministic from a fresh world), which also gives the simulated time.

    Returns
    -------
    dict
        ``max_state_diff_m`` largest position difference, ``sim_time_s`` (k,) simulated
        seconds per particle, ``settled`` (k,) bool.
    """
    from plausible.workers.physics.world import PhysicsWorld

    world = PhysicsWorld(physics_config)
    world.set_bodies(specs)
    sim_s, settled, diff_m = np.empty(len(particles)), np.empty(len(particles), bool), 0.0
    try:
        for i, particle in enumerate(particles):
            again, settled[i], sim_s[i] = world.project(particle)
            diff_m = max(diff_m, float(np.max(np.linalg.norm(again[:, :3] - states[i, :, :3], axis=1))))
    finally:
        world.close()
    return {"max_state_diff_m": diff_m, "sim_time_s": sim_s, "settled": settled}


def support_gaps_m(specs: list, states: np.ndarray) -> np.ndarray:
    """Largest gap (m) between a box and whatever holds it up (table or box beneath), per particle."""
    from plausible.pipeline.pose.config import PhysicsConfig
    from plausible.workers.physics.world import PhysicsWorld

    world = PhysicsWorld(PhysicsConfig.plain())
    world.set_bodies(specs)
    try:
        return np.array([float(np.max(world.support_gaps(s))) for s in states])
    finally:
        world.close()


# --------------------------------------------------------------------------------------------
# the project's evaluator
# --------------------------------------------------------------------------------------------
def bench_ours(width: int, height: int, n_particles: int, seed: int) -> dict:
    """Time the project's ``ParticleEvaluator`` on the peer's scene at one resolution.

    The reference particle (the first sample, as in the peer) is projected and rendered into
    the observed depth; that and one warm-up evaluation are not timed. Then ``n_particles``
    further samples are evaluated in one ``evaluate`` call.

    Parameters
    ----------
    width, height : int
        Image size (pixels); the likelihood covers every pixel.
    n_particles : int
    seed : int
        Seed of the particle sampler (the peer's ``--seed``).

    Returns
    -------
    dict
        ``stage_ms`` (mean ms per particle), ``evals_per_s`` and ``checks``.
    """
    from plausible.pipeline.pose.config import LikelihoodConfig, PhysicsConfig
    from plausible.workers.evaluator import ParticleEvaluator, SceneContext
    from plausible.workers.physics.collision_shapes import CollisionShapes

    models = box_models()
    specs = [CollisionShapes().body_spec(m) for m in models]  # boxes: no decomposition to keep
    intr, T_world_cam = peer_camera(width, height)
    physics_config, likelihood_config = PhysicsConfig(), LikelihoodConfig()
    rng = np.random.default_rng(seed)
    reference_init = sample_poses(rng, models)
    particles = np.stack([sample_poses(rng, models) for _ in range(n_particles)])

    evaluator = ParticleEvaluator(physics_config)
    try:
        t0 = time.perf_counter()
        ctx = SceneContext(
            key=f"peer_{width}x{height}_seed{seed}",
            models=models,
            observed_depth_m=np.zeros((height, width), np.float32),
            intrinsics=intr,
            T_world_cam=T_world_cam,
            likelihood=likelihood_config,
            physics=physics_config,
        )
        evaluator.physics.set_bodies(specs)
        reference_state, reference_settled, _ = evaluator.physics.project(reference_init)
        observed_depth_m = evaluator.render(ctx, reference_state)  # GL init + first render
        ctx = replace(ctx, observed_depth_m=observed_depth_m)
        warm = evaluator.evaluate(ctx, reference_init[None])
        warmup_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        result = evaluator.evaluate(ctx, particles)
        wall_s = time.perf_counter() - t0
        assert result.evaluations == n_particles, result.evaluations

        # ---- checks (not timed)
        # the table as the evaluator sees it (its own renderer's depth of the table alone)
        table_depth_m = evaluator.render(replace(ctx, key=ctx.key + "_table", models=()), np.zeros((0, 7)))
        depths_m = np.stack([evaluator.render(ctx, s) for s in result.states])
        reference_again = evaluator.evaluate(ctx, reference_init[None])
    finally:
        evaluator.close()

    box_px = np.sum(depths_m < table_depth_m - BOX_PIXEL_TOL_M, axis=(1, 2))
    drops_m = np.mean(particles[:, :, 2] - result.states[:, :, 2], axis=1)  # (k,) mean over boxes
    lowest_m = np.min(box_corners_world(result.states, models)[..., 2], axis=-1) - TABLE_TOP_M  # (k, m)
    rest = rest_check(specs, result.states, REST_CHECK_S)
    reproj = reprojection_check(physics_config, specs, particles, result.states)
    gaps_m = support_gaps_m(specs, result.states)
    table_err_m = float(np.max(np.abs(table_depth_m - table_depth_analytic_m(intr, T_world_cam))))
    table_offset_px = table_row_offset_px(table_depth_m, intr, T_world_cam)
    checks = {
        "mean_drop_m": float(np.mean(drops_m)),
        "min_particle_mean_drop_m": float(np.min(drops_m)),
        "lowest_point_min_m": float(np.min(lowest_m)),
        "lowest_point_mean_m": float(np.mean(lowest_m)),
        "boxes_below_table_minus_3mm": int(np.sum(lowest_m < WARN_BELOW_TABLE_M)),
        "support_gap_max_m": float(np.max(gaps_m)),
        "support_gap_mean_m": float(np.mean(gaps_m)),
        "settled_fraction": float(np.mean(result.settled)),
        "sim_time_s_mean": float(np.mean(reproj["sim_time_s"])),
        "sim_time_s_max": float(np.max(reproj["sim_time_s"])),
        "reprojection_max_diff_m": reproj["max_state_diff_m"],
        "rest_check_s": REST_CHECK_S,
        "rest_displacement_m_mean": float(np.mean(rest["linear_m"])),
        "rest_displacement_m_max": float(np.max(rest["linear_m"])),
        "rest_rotation_rad_mean": float(np.mean(rest["angular_rad"])),
        "rest_rotation_rad_max": float(np.max(rest["angular_rad"])),
        "rest_final_speed_m_s_max": float(np.max(rest["speed_m_s"])),
        "rest_final_speed_rad_s_max": float(np.max(rest["speed_rad_s"])),
        "mean_box_pixels": float(np.mean(box_px)),
        "min_box_pixels": int(np.min(box_px)),
        "observed_box_pixels": int(np.sum(observed_depth_m < table_depth_m - BOX_PIXEL_TOL_M)),
        "observed_valid_pixels": int(np.count_nonzero(observed_depth_m > 0)),
        "likelihood_pixels": int(observed_depth_m.size),
        "depth_min_m": float(depths_m.min()),
        "depth_max_m": float(depths_m.max()),
        "table_depth_max_err_vs_analytic_m": table_err_m,
        "table_depth_row_offset_px": table_offset_px,
        "loglik_mean": float(np.mean(result.loglik)),
        "loglik_max": float(np.max(result.loglik)),
        "reference_loglik": float(warm.loglik[0]),
        "reference_settled": bool(reference_settled),
        "reference_rerun_max_diff_m": float(np.max(np.abs(reference_again.states[0] - warm.states[0]))),
    }
    stage_ms = {
        "physics": 1e3 * result.physics_s / n_particles,
        "render": 1e3 * result.render_s / n_particles,
        "likelihood": 1e3 * result.likelihood_s / n_particles,
    }
    stage_ms["total"] = 1e3 * wall_s / n_particles  # the evaluate call's wall time, overheads included
    return {
        "particles": n_particles,
        "stage_ms": stage_ms,
        "evals_per_s": n_particles / wall_s,
        "warmup_s": warmup_s,
        "checks": checks,
    }


# --------------------------------------------------------------------------------------------
# the Blender peer
# --------------------------------------------------------------------------------------------
class PeerUnavailable(Exception):
    """The peer cannot run here (no blender, or its Python lacks numpy)."""


def run_peer(peer_dir: Path, width: int, height: int, n_particles: int, seed: int, cpu: int) -> dict:
    """Run ``pipf_blender.py`` in Blender (Workbench, one thread, pinned to ``cpu``).

    Returns
    -------
    dict
        The peer's JSON (``ms_per_particle``, ``particles_per_s``, ``checks``, ...).

    Raises
    ------
    PeerUnavailable
        When ``blender`` or its numpy is missing.
    RuntimeError
        When the peer fails otherwise.
    """
    blender = shutil.which("blender")
    if blender is None:
        raise PeerUnavailable("blender not installed (apt-get install -y blender python3-numpy enables the peer)")
    print(f"[bench-peer] blender {width}x{height}: {n_particles} particles ...", file=sys.stderr, flush=True)
    script = peer_dir / "pipf_blender.py"
    if not script.is_file():
        raise RuntimeError(f"peer script not found: {script} (see --peer-dir)")
    with tempfile.TemporaryDirectory(prefix="bench-peer-") as tmp:
        out_json = Path(tmp) / f"peer_{width}x{height}.json"
        cmd = [
            blender,
            "-b",
            "--factory-startup",
            "-t",
            "1",
            "--python",
            str(script),
            "--",
            "--particles",
            str(n_particles),
            "--h",
            str(PEER_H_S),
            "--width",
            str(width),
            "--height",
            str(height),
            "--seed",
            str(seed),
            "--out",
            str(out_json),
        ]
        if shutil.which("taskset"):
            cmd = ["taskset", "-c", str(cpu)] + cmd
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, cwd=tmp)
        log = proc.stdout + proc.stderr
        if "No module named 'numpy'" in log:
            raise PeerUnavailable("blender's Python has no numpy (apt-get install -y python3-numpy enables the peer)")
        if proc.returncode != 0 or not out_json.is_file():
            tail = "\n".join(log.strip().splitlines()[-15:])
            raise RuntimeError(f"peer failed (exit {proc.returncode}) at {width}x{height}:\n{tail}")
        return json.loads(out_json.read_text())


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------
CHECK_ROWS = (  # (label, cell of a checks dict)
    ("mean drop of the boxes (m)", lambda c: f"{c['mean_drop_m']:.3f}"),
    ("smallest mean drop of a particle (m)", lambda c: f"{c['min_particle_mean_drop_m']:.3f}"),
    ("lowest box point above the table (mm, min)", lambda c: f"{c['lowest_point_min_m'] * 1e3:+.2f}"),
    ("gap under a box to its support (mm, max)", lambda c: f"{c['support_gap_max_m'] * 1e3:.2f}"),
    ("came to rest within max_time_s (share)", lambda c: f"{c['settled_fraction']:.0%}"),
    ("simulated time (s, mean/max)", lambda c: f"{c['sim_time_s_mean']:.2f}/{c['sim_time_s_max']:.2f}"),
    (
        f"moved in a further {REST_CHECK_S} s (mm, mean/max)",
        lambda c: f"{c['rest_displacement_m_mean'] * 1e3:.2f}/{c['rest_displacement_m_max'] * 1e3:.2f}",
    ),
    (
        f"turned in a further {REST_CHECK_S} s (deg, mean/max)",
        lambda c: f"{math.degrees(c['rest_rotation_rad_mean']):.2f}/{math.degrees(c['rest_rotation_rad_max']):.2f}",
    ),
    ("speed after it (m/s, max)", lambda c: f"{c['rest_final_speed_m_s_max']:.3f}"),
    ("re-projected states differ by (m, max)", lambda c: f"{c['reprojection_max_diff_m']:.1e}"),
    ("box pixels of a particle (mean/min)", lambda c: f"{c['mean_box_pixels']:.0f}/{c['min_box_pixels']}"),
    ("box pixels observed / pixels compared", lambda c: f"{c['observed_box_pixels']}/{c['likelihood_pixels']}"),
    ("table depth vs analytic (mm, max)", lambda c: f"{c['table_depth_max_err_vs_analytic_m'] * 1e3:.2f}"),
    ("renderer's depth sample row offset (px)", lambda c: f"{c['table_depth_row_offset_px']:+.3f}"),
)
PEER_CHECK_ROWS = (  # (label, cell of the peer's checks dict)
    ("peer: mean drop of the boxes (m)", lambda c: f"{c['mean_drop_m']:.3f}"),
    ("peer: box pixels of a particle (mean/min)", lambda c: f"{c['mean_box_pixels']:.0f}/{c['min_box_pixels']}"),
    ("peer: box pixels observed", lambda c: f"{c['observed_box_pixels']}"),
    (
        "peer: speed at the last frame (m/s, mean/max)",
        lambda c: f"{c['max_speed_at_end_m_s_mean']:.2f}/{c['max_speed_at_end_m_s_max']:.2f}",
    ),
)


def print_report(report: dict) -> None:
    """Human-readable table of ``report`` (the JSON object) on stdout."""
    print(f"per-core benchmark, CPU {report['cpu']} ({report['cpu_model']}), {report['seed_note']}")
    print(f"project: default PhysicsConfig {report['config']['physics']}")
    print(f"         default LikelihoodConfig {report['config']['likelihood']}")
    print(f"         likelihood over the full image ({report['config']['note']})")
    if report["peer"]["available"]:
        print(
            f"peer:    Blender {report['peer']['blender_version']}, {report['peer']['engine']}, "
            f"{report['peer']['gpu_backend']}, h={PEER_H_S} s"
        )
    else:
        print(f"peer:    not run: {report['peer']['reason'].splitlines()[0]}; ratio null")
    head = f"{'resolution':>10} {'engine':>8} {'N':>4}" + "".join(
        f" {h:>9}" for h in ("physics", "render", "likelih.", "total", "evals/s")
    )
    print()
    print(head + "   (mean ms per particle, one core)")
    for res, ours in report["stage_ms"].items():
        print(
            f"{res:>10} {'ours':>8} {report['particles'][res]:>4} {ours['physics']:>9.2f} {ours['render']:>9.2f} "
            f"{ours['likelihood']:>9.2f} {ours['total']:>9.2f} {report['evals_per_s'][res]:>9.1f}"
        )
        peer = report["peer_stage_ms"].get(res)
        if peer is not None:
            print(
                f"{'':>10} {'blender':>8} {report['particles'][res]:>4} {peer['physics']:>9.2f} "
                f"{peer['render']:>9.2f} {peer['likelihood']:>9.2f} {peer['total']:>9.2f} "
                f"{report['peer_evals_per_s'][res]:>9.1f}"
            )
        ratio = report["ratio"][res]
        print(f"{'':>10} {'ratio':>8} ours/peer evals/s = {'null' if ratio is None else f'{ratio:.2f}x'}")
    print()
    resolutions = list(report["checks"])
    print(f"{'honesty checks':<48}" + "".join(f" {r:>15}" for r in resolutions))
    for label, cell in CHECK_ROWS:
        print(f"{label:<48}" + "".join(f" {cell(report['checks'][r]):>15}" for r in resolutions))
    for label, cell in PEER_CHECK_ROWS:
        if report["peer_checks"]:
            cells = [cell(report["peer_checks"][r]) if r in report["peer_checks"] else "-" for r in resolutions]
            print(f"{label:<48}" + "".join(f" {c:>15}" for c in cells))
    for line in report["warnings"]:
        print(f"WARNING: {line}")


def warnings_for(res: str, checks: dict) -> list[str]:
    """WARNING lines for checks that suggest physics was skipped or cut short."""
    out = []
    if checks["mean_drop_m"] < WARN_MEAN_DROP_M:
        out.append(f"{res}: mean drop {checks['mean_drop_m']:.3f} m < {WARN_MEAN_DROP_M} m: did the boxes fall?")
    if checks["rest_displacement_m_max"] > WARN_REST_DISPLACEMENT_M:
        out.append(
            f"{res}: boxes not at rest: moved up to {checks['rest_displacement_m_max'] * 1e3:.1f} mm "
            f"in a further {REST_CHECK_S} s (> {WARN_REST_DISPLACEMENT_M * 1e3:.0f} mm)"
        )
    if checks["boxes_below_table_minus_3mm"]:
        out.append(
            f"{res}: {checks['boxes_below_table_minus_3mm']} boxes reach "
            f"{checks['lowest_point_min_m'] * 1e3:.1f} mm below the table"
        )
    return out


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def parse_resolution(text: str) -> tuple[int, int]:
    """``"160x120"`` -> ``(160, 120)``."""
    w, h = text.lower().split("x")
    return int(w), int(h)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table, then the JSON object as the last line."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolutions", default="160x120,640x480", help="comma-separated WxH")
    ap.add_argument(
        "--particles", type=int, default=None, help="particles per resolution (default 40 at 160x120, 20 otherwise)"
    )
    ap.add_argument(
        "--seed", type=int, default=seeds.DEFAULT, help="particle sampler seed, the peer's too (held out: 1000-1999)"
    )
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last allowed one)")
    ap.add_argument("--no-peer", action="store_true", help="do not run the Blender peer")
    ap.add_argument("--peer-dir", type=Path, default=DEFAULT_PEER_DIR, help="directory of pipf_blender.py")
    ap.add_argument("--json", type=Path, default=None, help="also write the JSON object here")
    args = ap.parse_args(argv)

    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1] if args.cpu is None else args.cpu
    if cpu not in allowed:
        ap.error(f"--cpu {cpu} not in this process's CPUs {allowed}")
    pin_to_cpu(cpu)
    resolutions = [r.strip() for r in args.resolutions.split(",") if r.strip()]

    from plausible.pipeline.pose.config import LikelihoodConfig, PhysicsConfig

    report = {
        "cpu": cpu,
        "cpu_model": cpu_model(),
        "seed": args.seed,
        "seed_note": seeds.seed_note(args.seed, "particle sampler seed"),
        "threads_env": {v: os.environ[v] for v in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "config": {
            "physics": asdict(PhysicsConfig()),
            "likelihood": asdict(LikelihoodConfig()),
            "note": "observed depth = every pixel of the image; max_pixels/roi_margin_px are not applied",
            "peer_h_s": PEER_H_S,
        },
        "particles": {},
        "evals_per_s": {},
        "peer_evals_per_s": {},
        "ratio": {},
        "stage_ms": {},
        "peer_stage_ms": {},
        "checks": {},
        "peer_checks": {},
        "peer": {"available": not args.no_peer, "reason": "--no-peer" if args.no_peer else None},
        "warnings": [],
    }
    peer_error = None
    for res in resolutions:
        width, height = parse_resolution(res)
        n = args.particles or DEFAULT_PARTICLES.get(res, 20)
        report["particles"][res] = n
        print(f"[bench-peer] ours {res}: {n} particles ...", file=sys.stderr, flush=True)
        ours = bench_ours(width, height, n, args.seed)
        report["evals_per_s"][res] = ours["evals_per_s"]
        report["stage_ms"][res] = ours["stage_ms"]
        report["checks"][res] = ours["checks"]
        report["warnings"] += warnings_for(res, ours["checks"])
        report["peer_evals_per_s"][res] = None
        report["ratio"][res] = None
        if not report["peer"]["available"]:
            continue
        try:
            peer = run_peer(args.peer_dir, width, height, n, args.seed, cpu)
        except PeerUnavailable as e:
            report["peer"] = {"available": False, "reason": str(e)}
            continue
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            peer_error = str(e)
            report["peer"] = {"available": False, "reason": str(e)}
            continue
        ms = peer["ms_per_particle"]
        report["peer_stage_ms"][res] = {
            "physics": ms["physics"],
            "render": ms["render"],
            "likelihood": ms["readback_likelihood"],
            "total": ms["total"],
        }
        report["peer_evals_per_s"][res] = peer["particles_per_s"]
        report["ratio"][res] = ours["evals_per_s"] / peer["particles_per_s"]
        report["peer_checks"][res] = peer["checks"]
        report["peer"].update(
            blender_version=peer["blender_version"], engine=peer["engine"], gpu_backend=peer["gpu_backend"]
        )
    print_report(report)
    line = json.dumps(report)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(line + "\n")
    print(line)
    if peer_error is not None:
        print(f"ERROR: {peer_error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
