"""Physical projection in pybullet: drop a scene hypothesis under gravity until it is at rest."""

from __future__ import annotations

import ctypes
import importlib
import os
import sys
from dataclasses import dataclass

import numpy as np

from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.pose.settling import drop_to_support, topple_isolated_boxes
from plausible.pipeline.poses import quat_to_matrix
from plausible.pipeline.raycast import CORNER_SIGNS


def _import_pybullet():
    """pybullet, imported without the build banner it prints on standard error (shown with
    PLAUSIBLE_VERBOSE=1, which ``--verbose`` sets)."""
    if os.environ.get("PLAUSIBLE_VERBOSE") == "1":
        return importlib.import_module("pybullet")
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        module = importlib.import_module("pybullet")
        ctypes.CDLL(None).fflush(None)  # what C buffered goes to /dev/null, not after the restore
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return module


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


def body_spec_from_model(model) -> BodySpec:
    """A :class:`BodySpec` from a ``plausible.pipeline.types.ObjectModel`` (boxes become exact box shapes)."""
    if model.is_box:
        return BodySpec(model.half_extents.copy(), None, np.zeros(3), model.mass_kg, model.friction, model.restitution)
    import trimesh

    mesh = trimesh.Trimesh(model.vertices, model.faces, process=False)
    hull = mesh.convex_hull
    com = np.asarray(mesh.center_mass if mesh.is_watertight else hull.center_mass, dtype=np.float64)
    return BodySpec(None, np.asarray(hull.vertices, np.float64), com, model.mass_kg, model.friction, model.restitution)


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
    )


def extreme_points(spec: BodySpec) -> np.ndarray:
    """(k, 3) float64 model-frame points whose hull is the body's collision shape: a box's 8
    corners, or the hull's vertices."""
    if spec.half_extents is not None:
        return CORNER_SIGNS * np.asarray(spec.half_extents, np.float64)
    return np.asarray(spec.hull_vertices, np.float64)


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
        pb.changeDynamics(table, -1, lateralFriction=cfg.table_friction, restitution=0.0, physicsClientId=c)
        self.bodies = []
        for i, s in enumerate(self.specs):
            if s.half_extents is not None:
                shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=s.half_extents.tolist(), physicsClientId=c)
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

    def project(self, states: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """Simulate a hypothesis from rest until it is at rest again, or ``max_time_s``.

        With ``config.analytic_drop``, objects first fall straight down to just above what
        will hold them up (:func:`plausible.pipeline.pose.settling.drop_to_support`), and with
        ``config.analytic_topple`` a box standing alone on the table on a corner or an edge
        rolls onto a face (:func:`plausible.pipeline.pose.settling.topple_isolated_boxes`);
        the simulation does the rest, and decides when the scene is at rest.

        Parameters
        ----------
        states : (m, 7) float64
            World poses (x, y, z, qw, qx, qy, qz) of the bodies, in :meth:`set_bodies` order.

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
        if cfg.analytic_drop:
            states = drop_to_support(states, self._points)
        if cfg.analytic_topple:
            states = topple_isolated_boxes(states, self._points, [s.half_extents for s in self.specs])
        self._set_states(states)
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
        return self.get_states(), settled, step * cfg.time_step_s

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
        depth = np.zeros(len(self.bodies))
        index = {b: i for i, b in enumerate(self.bodies)}
        for cp in pb.getContactPoints(physicsClientId=self.client):
            d = -cp[8]  # contactDistance, negative when penetrating
            for b in (cp[1], cp[2]):
                if b in index:
                    depth[index[b]] = max(depth[index[b]], d)
        return depth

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

    def close(self) -> None:
        """Disconnect the client."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
