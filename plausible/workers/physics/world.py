"""Physical projection in pybullet: drop a scene hypothesis under gravity until it is at rest."""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plausible.pipeline.geometry.raycast import CORNER_SIGNS
from plausible.pipeline.geometry.transforms import quat_to_matrix
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.pose.settling import drop_to_support, held_objects, topple_isolated_boxes


@contextlib.contextmanager
def _quiet(fds: tuple[int, ...] = (2,)):
    """Send what C code writes to these file descriptors to /dev/null meanwhile (pybullet's
    banner, V-HACD's progress); nothing is hidden with PLAUSIBLE_VERBOSE=1 (``--verbose``)."""
    if os.environ.get("PLAUSIBLE_VERBOSE") == "1":
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved, devnull = [os.dup(fd) for fd in fds], os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
        ctypes.CDLL(None).fflush(None)  # what C buffered goes to /dev/null, not after the restore
    finally:
        for fd, s in zip(fds, saved):
            os.dup2(s, fd)
            os.close(s)
        os.close(devnull)


def _import_pybullet():
    """pybullet, imported without the build banner it prints on standard error."""
    with _quiet():
        return importlib.import_module("pybullet")


pb = _import_pybullet()


@dataclass(frozen=True)
class BodySpec:
    """Collision geometry and dynamics of one object instance (metres, kilograms)."""

    half_extents: np.ndarray | None  # (3,) for a box, else None
    hull_vertices: np.ndarray | None  # (k, 3) convex hull in the model frame, for non-boxes
    com: np.ndarray  # (3,) centre of mass in the model frame
    mass_kg: float
    friction: float
    restitution: float
    collision_obj: str | None = None  # an OBJ of convex parts (V-HACD), m: the shape instead of the hull


@dataclass(frozen=True)
class VhacdConfig:
    """Settings of pybullet's V-HACD convex decomposition (V-HACD's own defaults)."""

    resolution: int = 100_000  # voxels of the decomposition (V-HACD's default): keeps a mug's 3-4 mm wall
    concavity: float = 0.0025  # largest concavity left in a part (share of the object's size)
    max_vertices_per_hull: int = 64  # vertices per convex part
    min_volume_per_hull: float = 0.0001  # adaptive sampling of the parts' hulls


@dataclass(frozen=True)
class ConvexDecomposition:
    """An object's collision shape as convex parts (model frame, m)."""

    path: Path  # OBJ file of the parts (one ``o`` group each), m, as pybullet loads it
    parts: tuple  # of (k_i, 3) float64 vertices of each part


CONVEX_VOLUME_SLACK = 0.02  # a closed mesh whose hull is at most this much larger is taken as convex
_DECOMPOSED: dict[str, ConvexDecomposition] = {}  # digest -> decomposition, for this process
_TEMP_DIR: list[Path] = []  # the process's folder of decompositions made without a cache


def mesh_digest(vertices_m: np.ndarray, faces: np.ndarray, config: VhacdConfig = VhacdConfig()) -> str:
    """16 hex digits naming a mesh and the decomposition settings (cache key)."""
    h = hashlib.sha1(np.ascontiguousarray(vertices_m, np.float64).round(7).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(repr(config).encode())
    return h.hexdigest()[:16]


def read_convex_parts(path: str | os.PathLike) -> tuple:
    """The parts of a V-HACD OBJ: a tuple of (k_i, 3) float64 vertex arrays (file units)."""
    parts: list[list] = []
    for line in Path(path).read_text().splitlines():
        if line.startswith("o ") or (line.startswith("v ") and not parts):
            parts.append([])
        if line.startswith("v "):
            parts[-1].append([float(x) for x in line.split()[1:4]])
    return tuple(np.asarray(p, np.float64) for p in parts if len(p) >= 4)


def _temp_dir() -> Path:
    if not _TEMP_DIR:
        _TEMP_DIR.append(Path(tempfile.mkdtemp(prefix="plausible-collision-")))
        atexit.register(shutil.rmtree, _TEMP_DIR[0], True)
    return _TEMP_DIR[0]


def convex_decomposition(
    vertices_m: np.ndarray,
    faces: np.ndarray,
    cache_dir: str | os.PathLike | None = None,
    name: str = "mesh",
    config: VhacdConfig = VhacdConfig(),
) -> ConvexDecomposition:
    """V-HACD convex parts of a (possibly concave) mesh, made once per mesh and settings.

    Parameters
    ----------
    vertices_m : (k, 3) float64
        Model-frame vertices, m.
    faces : (f, 3) int64
    cache_dir : path, optional
        Where decompositions are kept across runs as ``<name>_<digest>.obj`` (a job's
        ``OUT/cache/collision``, never the dataset); read when present, else written
        atomically. Without it, a temporary folder of this process holds it.
    name : str
        Prefix of the file name (``obj_000003``).
    config : VhacdConfig

    Returns
    -------
    ConvexDecomposition
    """
    digest = mesh_digest(vertices_m, faces, config)
    folder = Path(cache_dir) if cache_dir is not None else _temp_dir()
    path = folder / f"{name}_{digest}.obj"
    known = _DECOMPOSED.get(digest)
    if known is not None and known.path == path and path.is_file():
        return known
    if not path.is_file():
        if known is not None and known.path.is_file():  # made for another cache: copied, not redone
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            shutil.copyfile(known.path, tmp)
            os.replace(tmp, path)
        else:
            _run_vhacd(vertices_m, faces, path, config)
    parts = read_convex_parts(path)
    if not parts:
        raise ValueError(f"{path}: V-HACD gave no convex part")
    _DECOMPOSED[digest] = ConvexDecomposition(path, parts)
    return _DECOMPOSED[digest]


def _run_vhacd(vertices_m: np.ndarray, faces: np.ndarray, path: Path, config: VhacdConfig) -> None:
    """Decompose into ``path`` (atomically: a reader never sees a half-written file)."""
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".vhacd-") as tmp:
        src, dst = Path(tmp) / "in.obj", Path(tmp) / "out.obj"
        trimesh.Trimesh(vertices_m, faces, process=False).export(src)
        client = pb.connect(pb.DIRECT)
        try:
            with _quiet((1, 2)):
                pb.vhacd(
                    str(src),
                    str(dst),
                    str(Path(tmp) / "log.txt"),
                    resolution=config.resolution,
                    concavity=config.concavity,
                    maxNumVerticesPerCH=config.max_vertices_per_hull,
                    minVolumePerCH=config.min_volume_per_hull,
                    physicsClientId=client,
                )
        finally:
            pb.disconnect(client)
        if not dst.is_file():
            raise ValueError(f"V-HACD wrote no decomposition for {path.name}")
        os.replace(dst, path)


def body_spec_from_model(model, cache_dir: str | os.PathLike | None = None) -> BodySpec:
    """A :class:`BodySpec` from a ``plausible.pipeline.types.ObjectModel``.

    Boxes become exact box shapes, convex meshes (hull volume within ``CONVEX_VOLUME_SLACK`` of
    the mesh's) their hull; any other mesh its V-HACD convex parts
    (:func:`convex_decomposition`, cached in ``cache_dir`` when given), so a mug's cavity
    stays hollow. ``hull_vertices`` is the parts' vertices (their hull is the object's).
    """
    if model.is_box:
        return BodySpec(model.half_extents.copy(), None, np.zeros(3), model.mass_kg, model.friction, model.restitution)
    import trimesh

    mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
    hull = mesh.convex_hull
    com = np.asarray(mesh.center_mass if mesh.is_watertight else hull.center_mass, dtype=np.float64)
    dynamics = (model.mass_kg, model.friction, model.restitution)
    if mesh.is_watertight and hull.volume <= (1.0 + CONVEX_VOLUME_SLACK) * abs(mesh.volume):  # a can, a ball
        return BodySpec(None, np.asarray(hull.vertices, np.float64), com, *dynamics)
    dec = convex_decomposition(model.vertices, model.faces, cache_dir, f"obj_{model.obj_id:06d}")
    points = np.concatenate(dec.parts)
    return BodySpec(None, points, com, *dynamics, str(dec.path))


def _to_xyzw(q_wxyz: np.ndarray) -> list:
    # project quaternions are (w, x, y, z); pybullet's are (x, y, z, w)
    return [float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])]


def _to_wxyz(q_xyzw) -> np.ndarray:
    return np.array([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]], dtype=np.float64)


def _spec_key(s: BodySpec) -> tuple:
    arrays = (s.half_extents, s.hull_vertices, s.com)
    return tuple(None if a is None else np.asarray(a, np.float64).tobytes() for a in arrays) + (
        float(s.mass_kg),
        float(s.friction),
        float(s.restitution),
        s.collision_obj,
    )


def extreme_points(spec: BodySpec) -> np.ndarray:
    """(k, 3) float64 model-frame points whose hull is the body's collision shape: a box's 8
    corners, or the hull's vertices."""
    if spec.half_extents is not None:
        return CORNER_SIGNS * np.asarray(spec.half_extents, np.float64)
    return np.asarray(spec.hull_vertices, np.float64)


HELD_PENETRATION_M = 0.002  # a projection with objects held that ends deeper than this in contact is redone whole


class PhysicsWorld:
    """One pybullet DIRECT client holding a table (the plane z = 0) and a set of bodies.

    The world is built once per set of bodies (:meth:`set_bodies`) and its initial state saved;
    every projection restores that state before it starts, so it depends on its particle alone,
    never on what this client simulated before (Bullet's contact caches and pair order).
    """

    def __init__(self, config: PhysicsConfig = PhysicsConfig()):
        self.client = pb.connect(pb.DIRECT)
        self._config = config
        self.specs: list[BodySpec] = []
        self.bodies: list[int] = []
        self._key: tuple | None = None  # the bodies and configuration the built world holds
        self._saved: int | None = None  # pybullet state id of the built world at rest
        self._points: list[np.ndarray] = []

    @property
    def config(self) -> PhysicsConfig:
        """The simulation settings; changing them rebuilds the world at the next projection."""
        return self._config

    @config.setter
    def config(self, config: PhysicsConfig) -> None:
        self._config = config

    def set_bodies(self, specs: list[BodySpec]) -> None:
        """Use these bodies, one per object instance, from the next projection on."""
        self.specs = list(specs)

    def _ensure_built(self) -> None:
        key = (self._config, tuple(_spec_key(s) for s in self.specs))
        if key != self._key:
            self._build()
            self._key = key

    def _build(self) -> None:
        """Create the world from scratch and save its initial state."""
        c, cfg = self.client, self._config
        pb.resetSimulation(physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=cfg.time_step_s,
            numSolverIterations=cfg.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        pb.setGravity(0, 0, -cfg.gravity_m_s2, physicsClientId=c)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        table = pb.createMultiBody(0.0, plane, physicsClientId=c)
        self.table = table
        pb.changeDynamics(table, -1, lateralFriction=cfg.table_friction, restitution=0.0, physicsClientId=c)
        self.bodies = []
        for i, s in enumerate(self.specs):
            if s.half_extents is not None:
                shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=s.half_extents.tolist(), physicsClientId=c)
            elif s.collision_obj is not None:  # one convex hull per part of the OBJ: a compound shape
                shape = pb.createCollisionShape(pb.GEOM_MESH, fileName=s.collision_obj, physicsClientId=c)
            else:
                shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=s.hull_vertices.tolist(), physicsClientId=c)
            # apart from each other and from the table, so the saved state has no contacts
            body = pb.createMultiBody(
                s.mass_kg,
                shape,
                baseInertialFramePosition=s.com.tolist(),
                basePosition=[0.0, 0.0, 10.0 + 5.0 * i],
                physicsClientId=c,
            )
            pb.changeDynamics(
                body,
                -1,
                lateralFriction=s.friction,
                restitution=s.restitution,
                linearDamping=cfg.linear_damping,
                angularDamping=cfg.angular_damping,
                activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
                physicsClientId=c,
            )
            self.bodies.append(body)
        self._points = [extreme_points(s) for s in self.specs]
        self._inertia = [
            (info[0], info[2]) for info in (pb.getDynamicsInfo(b, -1, physicsClientId=c) for b in self.bodies)
        ]
        if self._saved is not None:
            pb.removeState(self._saved, physicsClientId=c)
        self._saved = pb.saveState(physicsClientId=c)

    def _set_states(self, states: np.ndarray) -> None:
        """The saved world, then the bodies at ``states`` (at rest)."""
        self._ensure_built()
        pb.restoreState(self._saved, physicsClientId=self.client)
        # The saved bodies are far apart: a collision pass there drops every contact pair and its
        # cached manifold, so nothing of the previous projection warm-starts this one.
        pb.performCollisionDetection(physicsClientId=self.client)
        for body, spec, s in zip(self.bodies, self.specs, states):
            # pybullet places a body by its centre of mass; a state is the model frame's pose
            com_world = s[:3] + quat_to_matrix(s[3:7]) @ spec.com
            pb.resetBasePositionAndOrientation(body, com_world.tolist(), _to_xyzw(s[3:7]), physicsClientId=self.client)

    def get_states(self) -> np.ndarray:
        """Current poses (m, 7) of the bodies: position (m) and quaternion (w, x, y, z)."""
        out = np.empty((len(self.bodies), 7))
        for i, (body, spec) in enumerate(zip(self.bodies, self.specs)):
            com_world, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
            out[i, 3:] = _to_wxyz(q)
            out[i, :3] = np.asarray(com_world) - quat_to_matrix(out[i, 3:]) @ spec.com  # the model frame's origin
        return out

    def _at_rest(self) -> bool:
        cfg = self._config
        for body in self.bodies:
            (vx, vy, vz), (wx, wy, wz) = pb.getBaseVelocity(body, physicsClientId=self.client)
            if (
                vx * vx + vy * vy + vz * vz > cfg.rest_linear_m_s**2
                or wx * wx + wy * wy + wz * wz > cfg.rest_angular_rad_s**2
            ):
                return False
        return True

    def project(self, states: np.ndarray, base: np.ndarray | None = None) -> tuple[np.ndarray, bool, float]:
        """Simulate a hypothesis from rest until it is at rest again, or ``max_time_s``.

        With ``base``, the projected scene the hypothesis was drawn from, the objects it left
        where they were and that rest neither on nor against a moved one
        (:func:`plausible.pipeline.pose.settling.held_objects`) are held static: only the moved
        objects and those on or against them are simulated, so a move of one object in a
        crowded scene costs about what it costs alone.

        With ``config.analytic_drop``, objects first fall straight down to just above what
        will hold them up (:func:`plausible.pipeline.pose.settling.drop_to_support`), and with
        ``config.analytic_topple`` a box standing alone on the table on a corner or an edge
        rolls onto a face (:func:`plausible.pipeline.pose.settling.topple_isolated_boxes`);
        the simulation does the rest, and decides when the scene is at rest.

        Parameters
        ----------
        states : (m, 7) float64
            World poses (x, y, z, qw, qx, qy, qz) of the bodies, in :meth:`set_bodies` order.
        base : (m, 7) float64, optional
            The scene ``states`` was drawn from (at rest).

        Returns
        -------
        projected : (m, 7) float64
            The poses at rest (or at the time limit).
        settled : bool
            True if the scene came to rest within ``max_time_s``.
        sim_time_s : float
            Simulated time.
        """
        cfg = self._config
        self._ensure_built()
        states = np.asarray(states, dtype=np.float64)
        held = np.zeros(len(states), bool) if base is None else held_objects(states, base, self._points)
        start = states
        if cfg.analytic_drop:
            states = drop_to_support(states, self._points)
        if cfg.analytic_topple:
            states = topple_isolated_boxes(states, self._points, [s.half_extents for s in self.specs])
        states[held] = start[held]
        self._set_states(states)
        if held.any():
            with self._static(held):
                settled, step = self._simulate()
            if settled and self._contact_depths().max(initial=0.0) <= HELD_PENETRATION_M:
                out = self.get_states()
                out[held] = start[held]  # static: exactly where they were, not pybullet's round trip of them
                return out, settled, step * cfg.time_step_s
            self._set_states(states)  # the held ones could not make room: everything simulated after all
        settled, step = self._simulate()
        return self.get_states(), settled, step * cfg.time_step_s

    @contextlib.contextmanager
    def _static(self, held: np.ndarray):
        """The bodies ``held`` (m,) bool made static (mass 0) for the duration, then restored."""
        c = self.client
        for i in np.flatnonzero(held):
            pb.changeDynamics(self.bodies[i], -1, mass=0.0, physicsClientId=c)
        try:
            yield
        finally:
            for i in np.flatnonzero(held):
                mass, inertia = self._inertia[i]
                pb.changeDynamics(self.bodies[i], -1, mass=mass, localInertiaDiagonal=inertia, physicsClientId=c)

    def _simulate(self) -> tuple[bool, int]:
        """Step from the bodies' current poses until at rest or ``max_time_s``: (settled, steps)."""
        cfg = self._config
        max_steps = int(round(cfg.max_time_s / cfg.time_step_s))
        min_steps = int(round(cfg.min_time_s / cfg.time_step_s))
        step, settled = 0, False
        while step < max_steps:
            n = min(cfg.check_every_steps if step >= min_steps else max(min_steps - step, 1), max_steps - step)
            for _ in range(n):
                pb.stepSimulation(physicsClientId=self.client)
            step += n
            if step >= min_steps and self._at_rest():
                settled = True
                break
        return settled, step

    def _pose_static(self, states: np.ndarray) -> None:
        """The world with the bodies at ``states`` and its contacts computed, not stepped."""
        self._set_states(np.asarray(states, dtype=np.float64))
        pb.performCollisionDetection(physicsClientId=self.client)

    def penetration_depths(self, states: np.ndarray) -> np.ndarray:
        """Deepest penetration (m, >= 0) of each body with the table or another body, at ``states``.

        Returns
        -------
        (m,) float64
        """
        self._pose_static(states)
        return self._contact_depths()

    def _contact_depths(self) -> np.ndarray:
        """(m,) the deepest penetration (m, >= 0) of each body among the contacts pybullet holds now
        (after a collision pass or a simulation step)."""
        depth = np.zeros(len(self.bodies))
        index = {b: i for i, b in enumerate(self.bodies)}
        for cp in pb.getContactPoints(physicsClientId=self.client):
            d = -cp[8]  # contactDistance, negative when penetrating
            for b in (cp[1], cp[2]):
                if b in index:
                    depth[index[b]] = max(depth[index[b]], d)
        return depth

    def near_pairs(self, states: np.ndarray, within_m: float = 0.002) -> np.ndarray:
        """(m, m) bool, symmetric: which bodies come within ``within_m`` of each other at ``states``."""
        self._pose_static(states)
        m = len(self.bodies)
        near = np.zeros((m, m), bool)
        for i in range(m):
            for j in range(i + 1, m):
                c = self.client
                near[i, j] = near[j, i] = bool(
                    pb.getClosestPoints(self.bodies[i], self.bodies[j], within_m, physicsClientId=c)
                )
        return near

    def support_gaps(self, states: np.ndarray, search_m: float = 0.05) -> np.ndarray:
        """Distance (m) from each body down to whatever could hold it up at ``states``: the
        table or a body beneath it (a closest-point pair whose normal is mostly vertical);
        ``search_m`` when nothing is that close. An object resting on something has ~0, one
        merely touching a neighbour's side does not.

        Returns
        -------
        (m,) float64
        """
        self._pose_static(states)
        gaps = np.full(len(self.bodies), search_m)
        for i, body in enumerate(self.bodies):
            for other in range(pb.getNumBodies(physicsClientId=self.client)):
                if other == body:
                    continue
                for cp in pb.getClosestPoints(body, other, search_m, physicsClientId=self.client):
                    if cp[7][2] > 0.5:  # contactNormalOnB points from the other body up to this one
                        gaps[i] = min(gaps[i], max(cp[8], 0.0))
        return gaps

    def supports(
        self,
        states: np.ndarray,
        within_m: float = 0.003,
        min_normal_z: float = 0.2,
        lean_test_s: float = 0.25,
        lean_moved_m: float = 0.005,
    ) -> list[list[int]]:
        """What holds each body up at ``states`` (m, 7): the contact graph of the scene.

        Body ``i`` rests on the table, or on body ``j``, when they come within ``within_m`` and the
        contact normal from the other to ``i`` points up by at least ``min_normal_z`` (its z
        component): the other pushes ``i`` up (a box lying on another is held by it, the lower one
        not by the upper). Body ``i`` leans on a body ``j`` it touches side-on when, with ``j``
        taken away, ``i`` moves more than ``lean_moved_m`` in ``lean_test_s`` of simulation; two
        boxes standing side by side hold neither up.

        Returns
        -------
        list of m sorted lists of int
            Per body, the indices of the bodies it rests or leans on, with -1 for the table first.
        """
        states = np.asarray(states, dtype=np.float64)
        self._pose_static(states)
        out, side = [], []
        for i, body in enumerate(self.bodies):
            on = set()
            for j, other in [(-1, self.table)] + list(enumerate(self.bodies)):
                if other == body:
                    continue
                normals = [cp[7][2] for cp in pb.getClosestPoints(body, other, within_m, physicsClientId=self.client)]
                if normals and max(normals) >= min_normal_z:  # contactNormalOnB: from the other towards i
                    on.add(j)
                elif normals and j >= 0 and max(normals) > -min_normal_z:
                    side.append((i, j))
            out.append(on)
        for i, j in side:
            if self._moves_without(states, i, j, lean_test_s, lean_moved_m):
                out[i].add(j)
        return [sorted(on) for on in out]

    def _moves_without(self, states: np.ndarray, i: int, j: int, duration_s: float, moved_m: float) -> bool:
        """Whether body ``i`` moves more than ``moved_m`` in ``duration_s`` with body ``j`` taken away."""
        away = np.array(states, copy=True)
        away[j, :3] = [0.0, 0.0, 100.0 + 5.0 * j]  # far above everything, out of every contact
        moved = self.displacement(away, duration_s)
        return bool(moved[i] > moved_m)

    def displacement(self, states: np.ndarray, duration_s: float = 1.0) -> np.ndarray:
        """How far (m) each body's model origin moves in ``duration_s`` of plain simulation from
        rest at ``states`` (m, 7): ~0 for a scene at rest.

        Returns
        -------
        (m,) float64
        """
        self._set_states(np.asarray(states, dtype=np.float64))
        for _ in range(int(round(duration_s / self._config.time_step_s))):
            pb.stepSimulation(physicsClientId=self.client)
        return np.linalg.norm(self.get_states()[:, :3] - np.asarray(states)[:, :3], axis=1)

    def close(self) -> None:
        """Disconnect the client."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
