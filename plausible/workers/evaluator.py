"""Particle evaluation: physical projection (pybullet), depth rendering and scoring.

Depth is ray cast (boxes and cylinders exactly, other meshes by open3d), or rasterised by pyrender on
request (``LikelihoodConfig.renderer``).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import pose7_to_matrix
from plausible.pipeline.pose import likelihood, mcmc, parking
from plausible.pipeline.pose.config import FinalCheckConfig, LikelihoodConfig, PhysicsConfig
from plausible.pipeline.pose.scores import ShardResult
from plausible.workers.physics.world import PhysicsWorld
from plausible.workers.rendering import ObjectDepth, ObjectsView


@dataclass(frozen=True)
class SceneContext:
    """What a worker needs to score hypotheses of one image. Pure data, sent once per image.

    ``models`` holds one ``plausible.pipeline.types.ObjectModel`` per object instance, in particle order.
    """

    key: str  # unique per image and run, e.g. "000001_000000"
    models: tuple
    observed_depth_m: np.ndarray  # (h', w') float32: the compared window, block-median downsampled
    intrinsics: camera.Intrinsics  # of that window
    T_world_cam: np.ndarray  # (4, 4)
    likelihood: LikelihoodConfig
    physics: PhysicsConfig
    final: FinalCheckConfig = FinalCheckConfig()  # the final estimate's rest test and re-settling
    segments: np.ndarray | None = None  # (h', w') int32: the window's smooth surface segments (-1: none), for
    #                                     the likelihood's segment accounting; None: none


@dataclass(frozen=True)
class FinalCheck:
    """What physics says of a final estimate (:meth:`ParticleEvaluator.final_check`).

    ``state`` (m, 7) is the scene to report: the estimate itself, or, when it moved, where plain
    simulation left it after ``rounds`` > 0 re-settlings (with its log-likelihood ``loglik``); the rest
    is of that state: ``supports``, per object the indices of the objects it rests or leans on
    (-1: the table); ``displacement_m`` (m,), how far each moves in ``rest_s``; ``at_rest`` (m,)
    bool, that displacement within ``FinalCheckConfig.rest_tol_m``. ``estimate_displacement_m``
    (m,) is the estimate's own displacement (the same as ``displacement_m`` when not re-settled);
    ``seconds`` the worker's time on the check (the image's work: its ``time_s``).
    """

    state: np.ndarray
    supports: list
    displacement_m: np.ndarray
    at_rest: np.ndarray
    rounds: int = 0
    loglik: float | None = None
    estimate_displacement_m: np.ndarray | None = None
    seconds: float = 0.0

    @property
    def resettled(self) -> bool:
        """Whether the reported state is not the estimate but where simulation left it."""
        return self.rounds > 0


@dataclass
class _Prepared:
    """What scoring one image's particles needs, built once per image."""

    specs: list  # BodySpec per object
    observed: likelihood.ObservedDepth
    T_cam_world: np.ndarray  # (4, 4)
    radii: np.ndarray  # (m,) object half diagonals, m
    view: ObjectsView  # how its objects are drawn (ray cast, or pyrender with LikelihoodConfig.renderer)
    partial: likelihood.PartialCover | None = None  # the segment accounting's constants, None when it is off


class ParticleEvaluator:
    """Owns one pybullet client and one renderer; projects, renders and scores particles.

    Used in-process by the serial path and wrapped as a Ray actor by the distributed one.
    """

    CACHE_IMAGES = 8  # prepared images kept (several images are in flight at once)

    def __init__(self, physics: PhysicsConfig = PhysicsConfig()):
        self.physics = PhysicsWorld(physics)
        self.depth = ObjectDepth()
        self._cache: OrderedDict[str, _Prepared] = OrderedDict()

    def _prepare(self, ctx: SceneContext) -> _Prepared:
        if ctx.key in self._cache:
            self._cache.move_to_end(ctx.key)
            return self._cache[ctx.key]
        specs = [self.physics.shapes.body_spec(m) for m in ctx.models]
        view = self.depth.view(ctx.models, ctx.intrinsics, ctx.T_world_cam, ctx.likelihood.renderer == "auto")
        lk = ctx.likelihood
        observed = likelihood.ObservedDepth.of(ctx.observed_depth_m, ctx.segments)
        partial = None
        if observed.segments is not None and lk.partial_clip_m > 0:
            observed = observed.with_background(self.depth.draw(view, self._out_of_sight(len(ctx.models))))
            partial = likelihood.PartialCover(lk.partial_clip_m, lk.partial_share, lk.covered_tol_m)
        radii = np.array([0.5 * np.linalg.norm(m.size) for m in ctx.models])
        prep = _Prepared(specs, observed, view.T_cam_world, radii, view, partial)
        self._cache[ctx.key] = prep
        while len(self._cache) > self.CACHE_IMAGES:
            self._cache.popitem(last=False)
        return prep

    @staticmethod
    def _out_of_sight(m: int) -> np.ndarray:
        """(m, 4, 4) poses 100 m under the table: a render of them is the table's alone."""
        T = np.tile(np.eye(4), (m, 1, 1))
        T[:, 2, 3] = -100.0
        return T

    def _draw(self, prep: _Prepared, state: np.ndarray) -> np.ndarray:
        return self.depth.draw(prep.view, pose7_to_matrix(state))

    @staticmethod
    def _log_likelihood(ctx: SceneContext, prep: _Prepared, state: np.ndarray, depth: np.ndarray) -> float:
        """The log-likelihood of ``state`` (m, 7) whose rendered depth is ``depth``: the depth
        agreement plus the penalty of objects out of view (a parked object is not in the scene: no
        penalty, wherever the camera has it)."""
        lk = ctx.likelihood
        ll = prep.observed.log_likelihood(
            depth, lk.sigma_m, lk.clip_m, lk.pixel_weight, lk.occluder_clip_m, prep.partial
        )
        here = ~parking.is_parked(state)
        centres_cam = state[here, :3] @ prep.T_cam_world[:3, :3].T + prep.T_cam_world[:3, 3]
        ll += likelihood.out_of_view_log_penalty(
            centres_cam, prep.radii[here], ctx.intrinsics, lk.sigma_m, lk.clip_m, lk.pixel_weight
        )
        return ll

    def render(self, ctx: SceneContext, state: np.ndarray) -> np.ndarray:
        """Depth (h', w') float32 m of one scene state (m, 7) as the context's camera sees it."""
        prep = self._prepare(ctx)
        return self._draw(prep, state)

    def evaluate(
        self, ctx: SceneContext, particles: np.ndarray, project: bool = True, moves: dict | None = None
    ) -> ShardResult:
        """Project, render and score a shard of particles, then run their MH moves if asked.

        Parameters
        ----------
        ctx : SceneContext
        particles : (k, m, 7) float64
        project : bool
            Physical projection on (PI-PF) or off (plain PF).
        moves : dict, optional
            ``steps``, ``sigma_pos_m``, ``sigma_rot_rad`` and ``seeds`` ((k,) uint64, one per
            particle of the shard): single-site Metropolis-Hastings moves, each projected
            before its acceptance test (PI-MCPF, PI-MCMC); and/or ``bases`` ((k, m, 7), the
            projected scene each particle was drawn from): the objects a particle left where
            its base has them are held still in its projection (:meth:`PhysicsWorld.project`);
            and/or ``project`` False: the shard is scored as given, unprojected, whatever ``project``
            says (the support tree's partial scenes).

        Returns
        -------
        ShardResult
            The shard's projected states (the chains' last states after moves), their scores,
            the most likely state each particle visited, evaluations, MH acceptances and the
            seconds spent in physics, rendering and the likelihood.
        """
        prep = self._prepare(ctx)
        if self.physics.config != ctx.physics:
            self.physics.config = ctx.physics
        particles = np.asarray(particles, dtype=np.float64)
        k = len(particles)
        self.physics.set_bodies(prep.specs)
        out = ShardResult.empty(k, len(ctx.models))

        bases = None if not moves else moves.get("bases")
        if moves and moves.get("project") is False:
            project = False

        def score(state: np.ndarray, base: np.ndarray | None = None):
            t0 = time.perf_counter()
            if project:
                state, ok, _ = self.physics.project(state, base)
            else:
                ok = True
            t1 = time.perf_counter()
            depth = self._draw(prep, state)
            t2 = time.perf_counter()
            ll = self._log_likelihood(ctx, prep, state, depth)
            out.physics_s += t1 - t0
            out.render_s += t2 - t1
            out.likelihood_s += time.perf_counter() - t2
            return state, ll, bool(ok)

        for i in range(k):
            state, ll, ok = score(particles[i], None if bases is None else bases[i])
            out.evaluations += 1
            b_state, b_ll, b_ok = state, ll, ok
            if moves and moves.get("steps", 0) > 0:
                chain = mcmc.metropolis_hastings(
                    state,
                    ll,
                    ok,
                    score,
                    int(moves["steps"]),
                    np.random.default_rng(int(moves["seeds"][i])),
                    moves["sigma_pos_m"],
                    moves["sigma_rot_rad"],
                )
                out.evaluations += int(moves["steps"])
                out.accepted += chain["accepted"]
                state, ll, ok = chain["state"], chain["loglik"], chain["settled"]
                b_state, b_ll, b_ok = chain["best_state"], chain["best_loglik"], chain["best_settled"]
            out.states[i], out.loglik[i], out.settled[i] = state, ll, ok
            out.best_states[i], out.best_loglik[i], out.best_settled[i] = b_state, b_ll, b_ok
        return out

    def final_check(self, ctx: SceneContext, state: np.ndarray) -> FinalCheck:
        """The scene to report for a final estimate ``state`` (m, 7, world frame), and its physical
        facts: how far each object moves in ``ctx.final.rest_s`` of plain simulation
        (:meth:`PhysicsWorld.displacement`, with Bullet's own dynamics as the evaluation tests
        stability: ``PhysicsConfig.plain``) and what it rests on (:meth:`PhysicsWorld.supports`).

        A scene in which some object moves more than ``ctx.final.rest_tol_m`` is replaced by the
        state the simulation left it in, and tested again, up to ``ctx.final.resettle_rounds``
        times: an object that leaned or floated a little reports where it comes to rest. A scene
        that still moves after that is reported in the tested state that moved least (the
        estimate itself when none moved less), flagged by ``at_rest``. The outcome depends on
        ``state`` and the context alone (every simulation starts from the saved world), never on
        the worker. The next :meth:`evaluate` restores the context's physics."""
        t0 = time.perf_counter()
        prep = self._prepare(ctx)
        cfg = ctx.final
        self.physics.config = PhysicsConfig.plain()
        self.physics.set_bodies(prep.specs)
        tested = [np.asarray(state, dtype=np.float64).copy()]
        moved = [self.physics.displacement(tested[0], cfg.rest_s)]
        while moved[-1].max(initial=0.0) > cfg.rest_tol_m and len(tested) <= cfg.resettle_rounds:
            tested.append(self.physics.get_states())  # where the test's simulation left the scene
            moved.append(self.physics.displacement(tested[-1], cfg.rest_s))
        # the last state, at rest; else (still moving) the one that moved least, the earliest of equals
        rounds = len(tested) - 1
        if moved[-1].max(initial=0.0) > cfg.rest_tol_m:
            rounds = int(np.argmin([d.max(initial=0.0) for d in moved]))
        state, loglik = tested[rounds], None
        if rounds:
            loglik = float(self._log_likelihood(ctx, prep, state, self._draw(prep, state)))
        supports = self.physics.supports(state)
        at_rest = moved[rounds] <= cfg.rest_tol_m
        return FinalCheck(state, supports, moved[rounds], at_rest, rounds, loglik, moved[0], time.perf_counter() - t0)

    def close(self) -> None:
        """Release the physics client and the renderer."""
        self.physics.close()
        self.depth.close()
