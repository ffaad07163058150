"""The physics world of a worker: one pybullet DIRECT client holding a table and a set of bodies.

:class:`PhysicsWorld` is the one owner of the client: it connects in ``__init__``, builds the
bodies of :mod:`~plausible.workers.physics.collision_shapes`, poses them and passes its client id
to the projection (:mod:`~plausible.workers.physics.projection`) and the contact queries
(:mod:`~plausible.workers.physics.contacts`).
"""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry.transforms import quat_to_matrix
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.workers.physics import contacts, projection
from plausible.workers.physics.bullet import pb, to_wxyz, to_xyzw
from plausible.workers.physics.collision_shapes import BodySpec, CollisionShapes, create_shape, extreme_points, spec_key


class PhysicsWorld:
    """One pybullet DIRECT client holding a table (the plane z = 0) and a set of bodies.

    The world is built once per set of bodies (:meth:`set_bodies`) and its initial state saved;
    every projection restores that state before it starts, so it depends on its particle alone,
    never on what this client simulated before (Bullet's contact caches and pair order).
    ``collision_cache``: the folder where :attr:`shapes` keeps convex decompositions across runs
    (:class:`~plausible.workers.physics.collision_shapes.CollisionShapes`).
    """

    def __init__(self, config: PhysicsConfig = PhysicsConfig(), collision_cache=None):
        self.client = pb.connect(pb.DIRECT)
        self.shapes = CollisionShapes(collision_cache)  # the bodies' shapes: world.shapes.body_spec(model)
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
        key = (self._config, tuple(spec_key(s) for s in self.specs))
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
            shape = create_shape(s, c)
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
            pb.resetBasePositionAndOrientation(body, com_world.tolist(), to_xyzw(s[3:7]), physicsClientId=self.client)

    def get_states(self) -> np.ndarray:
        """Current poses (m, 7) of the bodies: position (m) and quaternion (w, x, y, z)."""
        out = np.empty((len(self.bodies), 7))
        for i, (body, spec) in enumerate(zip(self.bodies, self.specs)):
            com_world, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
            out[i, 3:] = to_wxyz(q)
            out[i, :3] = np.asarray(com_world) - quat_to_matrix(out[i, 3:]) @ spec.com  # the model frame's origin
        return out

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
        half = [s.half_extents for s in self.specs]
        states, held, start = projection.start_states(states, base, self._points, half, cfg)
        self._set_states(states)
        if held.any():
            with projection.held_static(self.client, self.bodies, held, self._inertia):
                settled, step = projection.simulate(self.client, self.bodies, cfg)
            deepest_m = contacts.contact_depths(self.client, self.bodies).max(initial=0.0) if settled else np.inf
            if deepest_m <= projection.HELD_PENETRATION_M:  # settled, and the held ones left room
                out = self.get_states()
                out[held] = start[held]  # static: exactly where they were, not pybullet's round trip of them
                return out, settled, step * cfg.time_step_s
            self._set_states(states)  # the held ones could not make room: everything simulated after all
        settled, step = projection.simulate(self.client, self.bodies, cfg)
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
        return contacts.contact_depths(self.client, self.bodies)

    def near_pairs(self, states: np.ndarray, within_m: float = 0.002) -> np.ndarray:
        """(m, m) bool, symmetric: which bodies come within ``within_m`` of each other at ``states``."""
        self._pose_static(states)
        return contacts.near_pairs(self.client, self.bodies, within_m)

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
        return contacts.support_gaps(self.client, self.bodies, search_m)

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
        out, side = contacts.resting_contacts(self.client, self.bodies, self.table, within_m, min_normal_z)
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
        """Disconnect the client and remove the collision shapes' temporary folder."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
        self.shapes.close()
