"""A concave object in physics: a mug's V-HACD parts keep its cavity hollow, upright and on its side."""

from pathlib import Path

import numpy as np
import pytest

from plausible.pipeline.geometry.transforms import matrix_to_quat, quat_to_matrix, rpy_to_matrix
from plausible.pipeline.pose.config import PhysicsConfig
from plausible.pipeline.types import ObjectModel

BALL_RADIUS_M = 0.012


def _mug_model() -> ObjectModel:
    """pybullet_data's mug, 13 cm across, centred on its bounding box, z up, handle toward +y."""
    import pybullet_data
    import trimesh

    mesh = trimesh.load(Path(pybullet_data.getDataPath()) / "objects" / "mug.obj", force="mesh")
    mesh.apply_scale(0.13 / np.linalg.norm(mesh.extents))
    mesh.apply_translation(-0.5 * (mesh.bounds[0] + mesh.bounds[1]))
    v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    size = mesh.extents.astype(np.float64)
    return ObjectModel(1, v, f, size, float(np.linalg.norm(size)), False, 0.25, 0.6, 0.0)


def _ball() -> ObjectModel:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2, radius=BALL_RADIUS_M)
    size = m.extents.astype(np.float64)
    return ObjectModel(2, m.vertices, np.asarray(m.faces, np.int64), size, 2 * BALL_RADIUS_M, False, 0.01, 0.6, 0.0)


def _cavity_centre(model: ObjectModel) -> np.ndarray:
    """Model-frame centre of the mug's opening: the middle of the top rim's vertices."""
    v = model.vertices
    rim = v[v[:, 2] > v[:, 2].max() - 0.004]
    return np.array([rim[:, 0].mean(), rim[:, 1].mean(), 0.0])


def _settle(states: np.ndarray, cache_dir: str) -> tuple[np.ndarray, bool]:
    """Project mug + ball with the default projection given 1 s (a mug on its side rolls to rest
    later than the estimator's 0.4 s), then 1 s more of Bullet's plain dynamics."""
    from plausible.workers.physics.world import PhysicsWorld

    w = PhysicsWorld(PhysicsConfig(max_time_s=1.0), collision_cache=cache_dir)
    specs = [w.shapes.body_spec(m) for m in (_mug_model(), _ball())]
    w.set_bodies(specs)
    out, settled, _ = w.project(states)
    check = PhysicsWorld(PhysicsConfig.plain(max_time_s=1.0, min_time_s=1.0))
    check.set_bodies(specs)
    after, _, _ = check.project(out)
    check.close()
    w.close()
    return after, settled and np.linalg.norm(after[:, :3] - out[:, :3], axis=1).max() < 0.005


def _scene(R_world_mug: np.ndarray, model: ObjectModel) -> np.ndarray:
    """Mug resting on the table in orientation ``R_world_mug``, the ball in its cavity."""
    v_world = model.vertices @ R_world_mug.T
    mug_t = np.array([0.0, 0.0, -v_world[:, 2].min() + 0.001])
    c = _cavity_centre(model)
    depth = 0.6 * model.size[2]  # from the rim into the cup
    ball_model = c + np.array([0.0, 0.0, 0.5 * model.size[2] - depth])
    ball_t = R_world_mug @ ball_model + mug_t
    q = matrix_to_quat(R_world_mug)
    return np.array([[*mug_t, *q], [*ball_t, 1.0, 0.0, 0.0, 0.0]])


def _inside(states: np.ndarray, model: ObjectModel) -> bool:
    """The ball's centre is inside the mug's cup, in the mug frame: within the rim's radius of
    the cavity axis and below the rim."""
    R = quat_to_matrix(states[0, 3:])
    p = R.T @ (states[1, :3] - states[0, :3])
    c = _cavity_centre(model)
    return bool(np.linalg.norm(p[:2] - c[:2]) < 0.03 and p[2] < 0.5 * model.size[2] - 0.5 * BALL_RADIUS_M)


@pytest.mark.parametrize("pose", ["upright", "side"])
def test_a_ball_in_a_mug_stays_in_it_upright_and_on_its_side(ray_local, tmp_path, pose):
    model = _mug_model()
    R = np.eye(3) if pose == "upright" else rpy_to_matrix(np.array([0.0, np.pi / 2, 0.0]))  # opening toward +x
    start = _scene(R, model)
    assert _inside(start, model)
    after, settled = ray_local.get(ray_local.remote(_settle).remote(start, str(tmp_path)))
    assert settled
    assert _inside(after, model)  # a convex hull would have pushed it out or held it on the lid
    axis = quat_to_matrix(after[0, 3:])[:, 2]
    assert abs(axis[2]) > 0.97 if pose == "upright" else abs(axis[2]) < 0.35  # still upright / on its side
    assert list(tmp_path.glob("obj_000001_*.obj"))  # the decomposition went into the cache


def test_the_decomposition_is_cached_and_differs_from_the_hull(tmp_path):
    from plausible.workers.physics.collision_shapes import CollisionShapes

    model = _mug_model()
    shapes = CollisionShapes(tmp_path)
    spec = shapes.body_spec(model)
    dec = shapes.decomposition(model.vertices, model.faces, "obj_000001")
    assert Path(spec.collision_obj) == dec.path and dec.path.parent == tmp_path
    assert len(dec.parts) >= 4  # a cup and a handle are not one convex piece
    mtime = dec.path.stat().st_mtime_ns
    again = CollisionShapes(tmp_path).decomposition(model.vertices, model.faces, "obj_000001")  # another owner
    assert again.path.stat().st_mtime_ns == mtime and len(again.parts) == len(dec.parts)  # read, not redone
