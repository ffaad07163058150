"""A parked object (away, or not placed yet) is not in the scene: the evaluator (real pybullet and
ray casting) scores a scene with one parked as the scene without it, wherever the camera looks from."""

from __future__ import annotations

import numpy as np
import pytest

from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.pose.config import LikelihoodConfig, PhysicsConfig
from plausible.pipeline.pose.parking import park
from plausible.pipeline.synth.views import look_at
from plausible.workers.evaluator import ParticleEvaluator, SceneContext
from tests.workers.test_final_check import H, _box_model

SCENE = np.array([[0.0, 0.0, H[2], 1, 0, 0, 0], [0.0, 0.15, H[2], 1, 0, 0, 0]], float)


@pytest.fixture(scope="module")
def evaluator():
    ev = ParticleEvaluator()
    yield ev
    ev.close()


def _context(evaluator, n: int, eye: np.ndarray, observed: np.ndarray) -> SceneContext:
    """``n`` boxes seen from ``eye``; the observed depth is that of ``observed`` (k, 7) alone."""
    intr = Intrinsics(200.0, 200.0, 79.5, 59.5, 160, 120)
    look = dict(intrinsics=intr, likelihood=LikelihoodConfig(), physics=PhysicsConfig())
    seen = SceneContext(
        key=f"parked-seen-{eye.tolist()}-{len(observed)}",
        models=tuple(_box_model(i + 1) for i in range(len(observed))),
        observed_depth_m=np.zeros((120, 160), np.float32),
        T_world_cam=look_at(eye, np.array([0.0, 0.07, 0.03])),
        **look,
    )
    depth = evaluator.render(seen, observed)
    return SceneContext(
        key=f"parked-{eye.tolist()}-{n}",
        models=tuple(_box_model(i + 1) for i in range(n)),
        observed_depth_m=depth,
        T_world_cam=seen.T_world_cam,
        **look,
    )


@pytest.mark.parametrize("eye", [[0.5, 0.07, 0.5], [-0.5, 0.07, 0.5]], ids=["parked behind", "parked ahead"])
def test_a_parked_object_costs_nothing_wherever_the_camera_looks_from(evaluator, eye):
    eye = np.asarray(eye, float)
    ctx = _context(evaluator, 2, eye, SCENE[:1])  # box 1 was taken away
    alone = _context(evaluator, 1, eye, SCENE[:1])
    away = park(SCENE, 1, np.array([H, H]))
    ll_away = evaluator.evaluate(ctx, away[None], project=False).loglik[0]
    ll_alone = evaluator.evaluate(alone, SCENE[None, :1], project=False).loglik[0]
    ll_kept = evaluator.evaluate(ctx, SCENE[None], project=False).loglik[0]
    assert abs(ll_away - ll_alone) < 1e-6 * max(1.0, abs(ll_alone))  # as if it were not in the scene
    assert ll_away > ll_kept  # and away explains the depth better than kept where the depth sees through it
