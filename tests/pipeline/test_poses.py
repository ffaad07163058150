import numpy as np

from plausible.pipeline.geometry import transforms as poses


def _random_quats(rng, n):
    return poses.quat_normalize(rng.normal(size=(n, 4)))


def test_quat_matrix_roundtrip():
    rng = np.random.default_rng(1)
    q = _random_quats(rng, 200)
    R = poses.quat_to_matrix(q)
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(poses.matrix_to_quat(R), q, atol=1e-10)


def test_quat_multiply_composes_rotations():
    rng = np.random.default_rng(2)
    a, b = _random_quats(rng, 50), _random_quats(rng, 50)
    assert np.allclose(
        poses.quat_to_matrix(poses.quat_multiply(a, b)), poses.quat_to_matrix(a) @ poses.quat_to_matrix(b), atol=1e-12
    )


def test_rpy_roundtrip_and_convention():
    rng = np.random.default_rng(3)
    rpy = np.stack([rng.uniform(-np.pi, np.pi, 100), rng.uniform(-1.5, 1.5, 100), rng.uniform(-np.pi, np.pi, 100)], 1)
    R = poses.rpy_to_matrix(rpy)
    assert np.allclose(poses.matrix_to_rpy(R), rpy, atol=1e-10)
    # yaw only turns x toward y
    assert np.allclose(poses.rpy_to_matrix(np.array([0, 0, np.pi / 2])) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_rotvec_and_geodesic_angle():
    q = poses.rotvec_to_quat(np.array([0.0, 0.0, 0.3]))
    R = poses.quat_to_matrix(q)
    assert np.isclose(poses.geodesic_angle(np.eye(3), R), 0.3)
    assert np.allclose(poses.rotvec_to_quat(np.zeros(3)), [1, 0, 0, 0])


def test_transforms_invert_and_pose7():
    rng = np.random.default_rng(4)
    p7 = np.concatenate([rng.normal(size=(10, 3)), _random_quats(rng, 10)], 1)
    T = poses.pose7_to_matrix(p7)
    assert np.allclose(poses.invert_transform(T) @ T, np.eye(4), atol=1e-12)
    assert np.allclose(poses.matrix_to_pose7(T), p7, atol=1e-10)
    pts = rng.normal(size=(5, 3))
    assert np.allclose(poses.transform_points(T[0], pts), (T[0] @ np.c_[pts, np.ones(5)].T).T[:, :3])


def test_rotation_between_turns_one_direction_onto_another():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        R = poses.rotation_between(a, b)
        assert np.allclose(R @ (a / np.linalg.norm(a)), b / np.linalg.norm(b)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(np.cross(a, b) @ R.T, np.cross(a, b))  # about the axis a x b: the smallest turn
    z = np.array([0.0, 0.0, 1.0])
    assert np.allclose(poses.rotation_between(z, z), np.eye(3))
    assert np.allclose(poses.rotation_between(z, -z), np.diag([1.0, -1.0, -1.0]))  # half a turn about x
