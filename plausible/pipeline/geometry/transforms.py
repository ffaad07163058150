"""Rotation and rigid-transform conversions: quaternions (w, x, y, z), matrices, roll/pitch/yaw."""

from __future__ import annotations

import numpy as np

from plausible.pipeline.geometry import checks


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with a non-negative scalar part.

    Parameters
    ----------
    q : (..., 4) float64
        Quaternions (w, x, y, z).

    Returns
    -------
    (..., 4) float64
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (rotation ``b`` first, then ``a``).

    Parameters
    ----------
    a, b : (..., 4) float64
        Quaternions (w, x, y, z), broadcastable.

    Returns
    -------
    (..., 4) float64
    """
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions.

    Parameters
    ----------
    q : (..., 4) float64
        Quaternions (w, x, y, z); need not be normalised.

    Returns
    -------
    (..., 3, 3) float64
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z), w >= 0, from rotation matrices (Shepperd's method).

    Parameters
    ----------
    R : (..., 3, 3) float64

    Returns
    -------
    (..., 4) float64
    """
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    # Candidate (4 * component^2) for w, x, y, z; pick the largest for stability.
    cand = np.stack([1 + tr, 1 + 2 * diag[:, 0] - tr, 1 + 2 * diag[:, 1] - tr, 1 + 2 * diag[:, 2] - tr], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((R.shape[0], 4))
    s = np.sqrt(np.maximum(cand[np.arange(len(k)), k], 1e-300)) * 2.0  # = 4 * |component|
    r = R
    for idx in range(4):
        sel = k == idx
        if not np.any(sel):
            continue
        rs, ss = r[sel], s[sel]
        if idx == 0:
            q[sel] = np.stack(
                [
                    ss / 4,
                    (rs[:, 2, 1] - rs[:, 1, 2]) / ss,
                    (rs[:, 0, 2] - rs[:, 2, 0]) / ss,
                    (rs[:, 1, 0] - rs[:, 0, 1]) / ss,
                ],
                1,
            )
        elif idx == 1:
            q[sel] = np.stack(
                [
                    (rs[:, 2, 1] - rs[:, 1, 2]) / ss,
                    ss / 4,
                    (rs[:, 0, 1] + rs[:, 1, 0]) / ss,
                    (rs[:, 0, 2] + rs[:, 2, 0]) / ss,
                ],
                1,
            )
        elif idx == 2:
            q[sel] = np.stack(
                [
                    (rs[:, 0, 2] - rs[:, 2, 0]) / ss,
                    (rs[:, 0, 1] + rs[:, 1, 0]) / ss,
                    ss / 4,
                    (rs[:, 1, 2] + rs[:, 2, 1]) / ss,
                ],
                1,
            )
        else:
            q[sel] = np.stack(
                [
                    (rs[:, 1, 0] - rs[:, 0, 1]) / ss,
                    (rs[:, 0, 2] + rs[:, 2, 0]) / ss,
                    (rs[:, 1, 2] + rs[:, 2, 1]) / ss,
                    ss / 4,
                ],
                1,
            )
    return quat_normalize(q).reshape(shape + (4,))


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) from rotation vectors (axis * angle, rad).

    Parameters
    ----------
    v : (..., 3) float64

    Returns
    -------
    (..., 4) float64
    """
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle, with its limit 1/2 at zero.
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half), v * scale], axis=-1)


def rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    """Rotation matrices from roll, pitch, yaw (rad): ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.

    This is the paper's pose form and the URDF/ROS convention (fixed axes x, y, z).

    Parameters
    ----------
    rpy : (..., 3) float64

    Returns
    -------
    (..., 3, 3) float64
    """
    rpy = np.asarray(rpy, dtype=np.float64)
    r, p, y = np.moveaxis(rpy, -1, 0)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.stack(
        [
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        ],
        axis=-1,
    )
    return R.reshape(rpy.shape[:-1] + (3, 3))


def matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) with ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; pitch in [-pi/2, pi/2].

    Parameters
    ----------
    R : (..., 3, 3) float64

    Returns
    -------
    (..., 3) float64
    """
    R = np.asarray(R, dtype=np.float64)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def pose7_to_matrix(pose7: np.ndarray) -> np.ndarray:
    """Homogeneous transforms from poses (x, y, z, qw, qx, qy, qz).

    Parameters
    ----------
    pose7 : (..., 7) float64
        Translation in metres and quaternion (w, x, y, z).

    Returns
    -------
    (..., 4, 4) float64
    """
    pose7 = np.asarray(pose7, dtype=np.float64)
    T = np.zeros(pose7.shape[:-1] + (4, 4))
    T[..., :3, :3] = quat_to_matrix(pose7[..., 3:7])
    T[..., :3, 3] = pose7[..., :3]
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose7(T: np.ndarray) -> np.ndarray:
    """Poses (x, y, z, qw, qx, qy, qz) from homogeneous transforms.

    Parameters
    ----------
    T : (..., 4, 4) float64

    Returns
    -------
    (..., 7) float64
    """
    T = np.asarray(T, dtype=np.float64)
    return np.concatenate([T[..., :3, 3], matrix_to_quat(T[..., :3, :3])], axis=-1)


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Homogeneous transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms.

    Parameters
    ----------
    T : (..., 4, 4) float64

    Returns
    -------
    (..., 4, 4) float64
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a rigid transform (4, 4) to points (k, 3); a wrong shape raises ValueError."""
    T = checks.pose("T", T)
    points = checks.points("points", points)
    return points @ T[:3, :3].T + T[:3, 3]


def geodesic_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of the relative rotation ``R_a^T R_b``.

    Parameters
    ----------
    R_a, R_b : (..., 3, 3) float64

    Returns
    -------
    (...,) float64 in [0, pi]
    """
    R_rel = np.einsum("...ji,...jk->...ik", R_a, R_b)
    cos = (np.trace(R_rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) float64: the smallest rotation taking the direction of ``a`` (3,) to that of ``b`` (3,).

    Opposite directions are turned half a turn about the axis of ``x`` (else ``y``) orthogonal to ``a``.
    """
    a = np.asarray(a, np.float64) / np.linalg.norm(a)
    b = np.asarray(b, np.float64) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(np.clip(a @ b, -1.0, 1.0))
    s = np.linalg.norm(v)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        e = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        k = e - (e @ a) * a
        k /= np.linalg.norm(k)
        return 2.0 * np.outer(k, k) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]) / s
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)
