"""The physical projection's parts: where a hypothesis starts, which objects are held, and the
simulation until the scene is at rest (:meth:`plausible.workers.physics.world.PhysicsWorld.project`
puts them together).

States are world poses (m, 7): position (m) and quaternion (w, x, y, z). The simulation runs in
the client ``client`` it is given, on its ``bodies``, with the settings of a
:class:`~plausible.pipeline.pose.config.PhysicsConfig`.
"""

from __future__ import annotations

import contextlib

import numpy as np

from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.pose.settling import drop_to_support, held_objects, topple_isolated_boxes
from plausible.workers.physics.bullet import pb

HELD_PENETRATION_M = 0.002  # a projection with objects held that ends deeper than this in contact is redone whole


def start_states(
    states: np.ndarray, base: np.ndarray | None, points: list, half_extents: list, cfg: PhysicsConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the simulation of ``states`` (m, 7) starts, and what it holds static.

    With ``base``, the projected scene the hypothesis was drawn from, the objects it left where
    they were and that rest neither on nor against a moved one are held
    (:func:`plausible.pipeline.pose.settling.held_objects`). With ``cfg.analytic_drop`` the others
    first fall straight down to just above what will hold them up
    (:func:`~plausible.pipeline.pose.settling.drop_to_support`), with ``cfg.analytic_topple`` a box
    alone on the table on a corner or an edge rolls onto a face
    (:func:`~plausible.pipeline.pose.settling.topple_isolated_boxes`).

    Parameters
    ----------
    states : (m, 7) float64
    base : (m, 7) float64 or None
    points : list of (k_i, 3) float64
        Each body's extreme points (model frame, m).
    half_extents : list of (3,) float64 or None
        Each body's box half sizes (m), None for a non-box.
    cfg : PhysicsConfig

    Returns
    -------
    started : (m, 7) float64
    held : (m,) bool
    given : (m, 7) float64
        ``states`` as given (the held objects' poses are returned exactly as these).
    """
    states = np.asarray(states, dtype=np.float64)
    held = np.zeros(len(states), bool) if base is None else held_objects(states, base, points)
    given = states
    if cfg.analytic_drop:
        states = drop_to_support(states, points)
    if cfg.analytic_topple:
        states = topple_isolated_boxes(states, points, half_extents)
    states[held] = given[held]
    return states, held, given


def at_rest(client: int, bodies: list[int], cfg: PhysicsConfig) -> bool:
    """Whether every body moves slower than ``cfg.rest_linear_m_s`` and turns slower than
    ``cfg.rest_angular_rad_s``."""
    for body in bodies:
        (vx, vy, vz), (wx, wy, wz) = pb.getBaseVelocity(body, physicsClientId=client)
        if (
            vx * vx + vy * vy + vz * vz > cfg.rest_linear_m_s**2
            or wx * wx + wy * wy + wz * wz > cfg.rest_angular_rad_s**2
        ):
            return False
    return True


def simulate(client: int, bodies: list[int], cfg: PhysicsConfig) -> tuple[bool, int]:
    """Step from the bodies' current poses until at rest (tested every ``cfg.check_every_steps``
    after ``cfg.min_time_s``) or ``cfg.max_time_s``: (settled, steps)."""
    max_steps = int(round(cfg.max_time_s / cfg.time_step_s))
    min_steps = int(round(cfg.min_time_s / cfg.time_step_s))
    step, settled = 0, False
    while step < max_steps:
        n = min(cfg.check_every_steps if step >= min_steps else max(min_steps - step, 1), max_steps - step)
        for _ in range(n):
            pb.stepSimulation(physicsClientId=client)
        step += n
        if step >= min_steps and at_rest(client, bodies, cfg):
            settled = True
            break
    return settled, step


@contextlib.contextmanager
def held_static(client: int, bodies: list[int], held: np.ndarray, inertia: list):
    """The bodies ``held`` (m,) bool made static (mass 0) for the duration, then given back their
    ``inertia`` (per body: (mass kg, local inertia diagonal))."""
    for i in np.flatnonzero(held):
        pb.changeDynamics(bodies[i], -1, mass=0.0, physicsClientId=client)
    try:
        yield
    finally:
        for i in np.flatnonzero(held):
            mass, diagonal = inertia[i]
            pb.changeDynamics(bodies[i], -1, mass=mass, localInertiaDiagonal=diagonal, physicsClientId=client)
