"""Particle evaluation: physical projection (pybullet), depth rendering (pyrender) and scoring."""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from pipeline import camera, likelihood
from pipeline.config import LikelihoodConfig, PhysicsConfig
from pipeline.poses import pose7_to_matrix
from workers.physics import PhysicsWorld, body_spec_from_model
from workers.rendering import Renderer


@dataclass(frozen=True)
class SceneContext:
    """What a worker needs to score hypotheses of one image. Pure data, sent once per image.

    ``models`` holds one ``datasets.dataset.ObjectModel`` per object instance, in particle order.
    """

    key: str  # unique per image and run, e.g. "000001_000000"
    models: tuple
    observed_depth_m: np.ndarray  # (h', w') float32: the compared window, block-median downsampled
    intrinsics: camera.Intrinsics  # of that window
    T_world_cam: np.ndarray  # (4, 4)
    likelihood: LikelihoodConfig
    physics: PhysicsConfig


@dataclass
class _Prepared:
    specs: list
    scene: object  # workers.rendering.RenderScene


class ParticleEvaluator:
    """Owns one pybullet client and one renderer; projects, renders and scores particles.

    Used in-process by the serial path and wrapped as a Ray actor by the distributed one.
    """

    CACHE_IMAGES = 8  # prepared images kept (several images are in flight at once)

    def __init__(self, physics: PhysicsConfig = PhysicsConfig()):
        self.physics = PhysicsWorld(physics)
        self.renderer: Renderer | None = None
        self._cache: OrderedDict[str, _Prepared] = OrderedDict()

    def _prepare(self, ctx: SceneContext) -> _Prepared:
        if ctx.key in self._cache:
            self._cache.move_to_end(ctx.key)
            return self._cache[ctx.key]
        import trimesh

        intr = ctx.intrinsics
        if self.renderer is None:
            self.renderer = Renderer(intr.width, intr.height)
        meshes = [trimesh.Trimesh(m.vertices, m.faces, process=False) for m in ctx.models]
        prep = _Prepared([body_spec_from_model(m) for m in ctx.models],
                         self.renderer.make_scene(meshes, intr, ctx.T_world_cam))
        self._cache[ctx.key] = prep
        while len(self._cache) > self.CACHE_IMAGES:
            self._cache.popitem(last=False)
        return prep

    def render(self, ctx: SceneContext, state: np.ndarray) -> np.ndarray:
        """Depth (h', w') float32 m of one scene state (m, 7) as the context's camera sees it."""
        prep = self._prepare(ctx)
        return self.renderer.render_depth(prep.scene, pose7_to_matrix(state))

    def evaluate(self, ctx: SceneContext, particles: np.ndarray, project: bool = True) -> dict:
        """Project, render and score a shard of particles.

        Parameters
        ----------
        ctx : SceneContext
        particles : (k, m, 7) float64
        project : bool
            Physical projection on (PI-PF) or off (plain PF).

        Returns
        -------
        dict
            ``states`` (k, m, 7) projected poses, ``loglik`` (k,), ``settled`` (k,) bool, and
            seconds spent in ``physics_s``, ``render_s``, ``likelihood_s``.
        """
        prep = self._prepare(ctx)
        if self.physics.config != ctx.physics:
            self.physics.config = ctx.physics
        particles = np.asarray(particles, dtype=np.float64)
        k = len(particles)
        states = np.empty_like(particles)
        settled = np.ones(k, bool)
        loglik = np.empty(k)
        t_phys = t_render = t_lik = 0.0
        lk = ctx.likelihood
        self.physics.set_bodies(prep.specs)
        for i in range(k):
            t0 = time.perf_counter()
            if project:
                states[i], settled[i], _ = self.physics.project(particles[i])
            else:
                states[i] = particles[i]
            t1 = time.perf_counter()
            depth = self.renderer.render_depth(prep.scene, pose7_to_matrix(states[i]))
            t2 = time.perf_counter()
            loglik[i] = likelihood.log_likelihood(depth, ctx.observed_depth_m, lk.sigma_m, lk.clip_m, lk.pixel_weight)
            t3 = time.perf_counter()
            t_phys, t_render, t_lik = t_phys + t1 - t0, t_render + t2 - t1, t_lik + t3 - t2
        return {"states": states, "loglik": loglik, "settled": settled,
                "physics_s": t_phys, "render_s": t_render, "likelihood_s": t_lik}

    def settle_check(self, ctx: SceneContext, state: np.ndarray) -> dict:
        """Plausibility of one state (m, 7): penetration (m) per object and displacement (m)
        per object after simulating ``physics.max_time_s``."""
        prep = self._prepare(ctx)
        self.physics.set_bodies(prep.specs)
        pen = self.physics.penetration_depths(state)
        after, settled, _ = self.physics.project(state)
        disp = np.linalg.norm(after[:, :3] - np.asarray(state)[:, :3], axis=1)
        return {"penetration_m": pen, "displacement_m": disp, "settled": settled}

    def close(self) -> None:
        """Release the physics client and the renderer."""
        self.physics.close()
        if self.renderer is not None:
            self.renderer.close()
