"""The final physical check of an estimate (``ParticleEvaluator.final_check``, real pybullet): a
scene that moves in 1 s of plain simulation is reported where it comes to rest, one at rest as it is."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from plausible.pipeline.geometry.camera import Intrinsics
from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix
from plausible.pipeline.pose.config import FinalCheckConfig, LikelihoodConfig, PhysicsConfig
from plausible.pipeline.synth.views import look_at
from plausible.pipeline.types import ObjectModel
from plausible.workers.evaluator import ParticleEvaluator, SceneContext

H = np.array([0.05, 0.04, 0.03])  # half extents (m)
ON_TABLE = np.array([0.0, 0.0, H[2], 1.0, 0.0, 0.0, 0.0])


def _box_model(obj_id: int = 1) -> ObjectModel:
    import trimesh

    mesh = trimesh.creation.box(2 * H)
    return ObjectModel(
        obj_id, np.asarray(mesh.vertices), np.asarray(mesh.faces, np.int64), 2 * H, float(np.linalg.norm(2 * H)),
        True, 0.2, 0.6, 0.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def evaluator():
    ev = ParticleEvaluator()
    yield ev
    ev.close()


def _context(evaluator, n: int, final: FinalCheckConfig = FinalCheckConfig(), observed: np.ndarray | None = None):
    """Boxes seen from 60 cm up and aside; the observed depth is that of ``observed`` (m, 7)."""
    intr = Intrinsics(200.0, 200.0, 79.5, 59.5, 160, 120)
    ctx = SceneContext(
        key=f"final-{n}",
        models=tuple(_box_model(i + 1) for i in range(n)),
        observed_depth_m=np.zeros((120, 160), np.float32),
        intrinsics=intr,
        T_world_cam=look_at(np.array([0.4, 0.0, 0.45]), np.array([0.0, 0.0, 0.03])),
        likelihood=LikelihoodConfig(),
        physics=PhysicsConfig(),
        final=final,
    )
    if observed is not None:
        ctx = replace(ctx, key=ctx.key + "-seen", observed_depth_m=evaluator.render(ctx, observed))
    return ctx


def _tilted_on_an_edge(deg: float) -> np.ndarray:
    """The box turned ``deg`` about y, its lowest edge on the table."""
    a = np.radians(deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * H @ R.T
    return np.concatenate([[0.0, 0.0, -corners[:, 2].min()], matrix_to_quat(R)])


@pytest.mark.parametrize(
    "start",
    [ON_TABLE + [0, 0, 0.03, 0, 0, 0, 0], _tilted_on_an_edge(35.0)],
    ids=["floating 3 cm above the table", "tilted on an edge"],
)
def test_a_moving_estimate_is_reported_where_it_comes_to_rest(evaluator, start):
    ctx = _context(evaluator, 1, observed=ON_TABLE[None])
    check = evaluator.final_check(ctx, start[None])
    assert check.resettled and 1 <= check.rounds <= FinalCheckConfig.resettle_rounds
    assert check.estimate_displacement_m[0] > 0.01  # the estimate itself moves
    assert check.displacement_m[0] < 0.002 and check.at_rest.tolist() == [True]
    assert abs(check.state[0, 2] - np.sort(H)[0]) < 0.002  # lying on a face on the table ...
    assert np.max(np.abs(quat_to_matrix(check.state[0, 3:])[2])) > 0.999
    assert check.supports == [[-1]]  # ... which holds it up
    # the reported state's own log-likelihood: it explains the observed box on the table better
    as_estimated = evaluator.evaluate(ctx, start[None, None], project=False).loglik[0]
    assert check.loglik is not None and check.loglik > as_estimated


def test_an_estimate_at_rest_is_reported_unchanged(evaluator):
    stack = np.array([ON_TABLE, ON_TABLE + [0.01, 0, 2 * H[2], 0, 0, 0, 0]])
    check = evaluator.final_check(_context(evaluator, 2), stack)
    assert check.rounds == 0 and not check.resettled and check.loglik is None
    assert np.array_equal(check.state, stack)
    assert check.at_rest.tolist() == [True, True] and check.displacement_m.max() < 0.002
    assert np.array_equal(check.displacement_m, check.estimate_displacement_m)
    assert check.supports == [[-1], [0]]


def test_without_re_settling_a_moving_estimate_is_flagged(evaluator):
    start = (ON_TABLE + [0, 0, 0.03, 0, 0, 0, 0])[None]
    check = evaluator.final_check(_context(evaluator, 1, FinalCheckConfig(resettle_rounds=0)), start)
    assert check.rounds == 0 and np.array_equal(check.state, start)
    assert check.at_rest.tolist() == [False] and check.displacement_m[0] > 0.02
    assert check.supports == [[]]  # floating


def test_the_check_depends_on_the_state_alone(evaluator):
    """A worker that checked other scenes before gives the same answer as a fresh one."""
    start = _tilted_on_an_edge(35.0)[None]
    ctx = _context(evaluator, 1)
    evaluator.evaluate(ctx, np.repeat(start[None], 2, axis=0))  # the projection's world in between
    a = evaluator.final_check(ctx, start)
    fresh = ParticleEvaluator()
    try:
        b = fresh.final_check(ctx, start)
    finally:
        fresh.close()
    assert np.array_equal(a.state, b.state) and np.array_equal(a.displacement_m, b.displacement_m)
    assert a.rounds == b.rounds and a.supports == b.supports and a.loglik == b.loglik


def test_what_never_comes_to_rest_is_reported_where_it_moved_least_and_flagged(evaluator):
    """With a tolerance nothing meets, every round is tried: the re-settled states move far less
    than the floating estimate, so one of them is reported, flagged as not at rest."""
    start = (ON_TABLE + [0, 0, 0.03, 0, 0, 0, 0])[None]
    strict = FinalCheckConfig(rest_tol_m=1e-12, resettle_rounds=2)
    check = evaluator.final_check(_context(evaluator, 1, strict), start)
    assert check.rounds in (1, 2) and check.at_rest.tolist() == [False]
    assert check.displacement_m[0] < 0.002 < 0.02 < check.estimate_displacement_m[0]
    assert abs(check.state[0, 2] - H[2]) < 0.002
