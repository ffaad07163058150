"""Pose errors against ground truth: symmetry-aware rotation errors, ADD-S, instance matching, Table I.

All poses are model-to-camera (``R_m2c`` (3, 3), ``t_m2c`` (3,) in m); symmetries are the
model's discrete ones (``ObjectModel.symmetries``) and its continuous ones (``models_info.json``'s
``symmetries_continuous``: a can or a bottle turned about its axis is the same pose).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from plausible.pipeline.geometry.symmetry import closest_symmetric_rotation
from plausible.pipeline.geometry.transforms import geodesic_angle, make_transform, matrix_to_rpy
from plausible.pipeline.pose.icp import box_surface_points

CONTINUOUS_STEPS = 72  # turns about a continuous symmetry axis tried for MSSD (5 deg apart)
MSSD_POINTS = 2000  # model points MSSD is taken over at most


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def closest_turn(R_est: np.ndarray, R_base: np.ndarray, axis: np.ndarray) -> float:
    """The angle (rad) of the turn ``Q`` about ``axis`` (model frame) that brings ``R_base @ Q``
    closest to ``R_est`` (geodesically): it maximises ``trace(Q^T M)``, ``M = R_base^T R_est``,
    which is ``A cos(a) + B sin(a) + const`` with the coefficients below."""
    M = R_base.T @ R_est
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return float(np.arctan2(np.trace(K.T @ M), np.trace(M) - axis @ M @ axis))


def symmetric_transforms(model, continuous: tuple = (), steps: int = 0) -> np.ndarray:
    """(k, 4, 4) model-frame symmetry transforms (t in m): the identity, the discrete ones, and
    with a continuous axis each of those composed with ``steps`` turns about it."""
    discrete = [np.eye(4)] + [np.asarray(s, np.float64) for s in model.symmetries]
    if not continuous or steps <= 0:
        return np.array(discrete)
    axis, offset = continuous[0]
    out = []
    for a in np.linspace(0.0, 2 * np.pi, steps, endpoint=False):
        Q = axis_rotation(axis, a)
        T_turn = np.eye(4)
        T_turn[:3, :3], T_turn[:3, 3] = Q, offset - Q @ offset
        out += [D @ T_turn for D in discrete]
    return np.array(out)


def closest_symmetric_pose(
    R_est: np.ndarray, R_gt: np.ndarray, t_gt: np.ndarray, model, continuous: tuple = ()
) -> tuple[np.ndarray, np.ndarray]:
    """The ground-truth pose under the model's symmetries closest in rotation to the estimate.

    Parameters
    ----------
    R_est, R_gt : (3, 3) float64
        Model-to-camera rotations.
    t_gt : (3,) float64, m
    model : ObjectModel
        Its discrete symmetries.
    continuous : tuple of ((3,) axis, (3,) offset m)
        Continuous symmetries (model frame); one axis: the best turn about it, exactly; two or
        more (a ball): every rotation is a symmetry.

    Returns
    -------
    R : (3, 3) float64
    t : (3,) float64, m
    """
    if len(continuous) > 1:
        return R_est.copy(), t_gt.copy()
    best = None
    for S in symmetric_transforms(model):
        R_base, t_base = R_gt @ S[:3, :3], t_gt + R_gt @ S[:3, 3]
        if continuous:
            axis, offset = continuous[0]
            Q = axis_rotation(axis, closest_turn(R_est, R_base, axis))
            R_base, t_base = R_base @ Q, t_base + R_base @ (offset - Q @ offset)
        angle = float(geodesic_angle(R_est, R_base))
        if best is None or angle < best[0]:
            best = (angle, R_base, t_base)
    return best[1], best[2]


def mssd(points_model: np.ndarray, T_est: np.ndarray, T_gt: np.ndarray, symmetries: np.ndarray) -> float:
    """MSSD (m): the largest model-point distance between estimate and truth, least over symmetries.

    Parameters
    ----------
    points_model : (n, 3) float64, m
    T_est, T_gt : (4, 4) float64
        Model-to-camera poses.
    symmetries : (k, 4, 4) float64
        Model-frame symmetry transforms, the identity included.
    """
    est = points_model @ T_est[:3, :3].T + T_est[:3, 3]
    best = np.inf
    for S in symmetries:
        T = T_gt @ S
        gt = points_model @ T[:3, :3].T + T[:3, 3]
        best = min(best, float(np.max(np.linalg.norm(est - gt, axis=1))))
    return best


def add_s(points_model: np.ndarray, T_est: np.ndarray, T_gt: np.ndarray) -> float:
    """ADD-S (m): mean distance from each ground-truth model point to the nearest estimated one."""
    est = points_model @ T_est[:3, :3].T + T_est[:3, 3]
    gt = points_model @ T_gt[:3, :3].T + T_gt[:3, 3]
    return float(np.mean(cKDTree(est).query(gt)[0]))


def model_points(model) -> np.ndarray:
    """(k, 3) float64 model-frame points (m) for ADD-S: a box's surface grid, else the mesh vertices."""
    if model.is_box:
        return box_surface_points(model.half_extents, 0.01)[0]
    return model.vertices


def match_instances(est: list[dict], gt: list) -> list[tuple[int, int]]:
    """(estimate index, ground-truth index) pairs: same obj_id, nearest translations (Hungarian)."""
    pairs = []
    for obj_id in {g.obj_id for g in gt}:
        gi = [i for i, g in enumerate(gt) if g.obj_id == obj_id]
        ei = [i for i, e in enumerate(est) if e["obj_id"] == obj_id]
        if not ei:
            continue
        cost = np.array([[np.linalg.norm(est[e]["t_m"] - gt[g].t_m2c_m) for g in gi] for e in ei])
        rows, cols = linear_sum_assignment(cost)
        pairs += [(ei[r], gi[c]) for r, c in zip(rows, cols)]
    return pairs


def summarize(group: list[dict]) -> dict:
    """Table I statistics of a group of :func:`instance_errors` rows (mean and variance as the paper)."""
    if not group:
        return {"n": 0}
    a = {k: np.array([x[k] for x in group]) for k in group[0] if isinstance(group[0][k], (float, int, bool))}
    p, r = a["position_error_cm"], a["rotation_error_deg"]
    return {
        "n": len(group),
        "position_cm_mean": float(p.mean()),
        "position_cm_var": float(p.var()),
        "position_cm_median": float(np.median(p)),
        **{
            f"{k}_deg_{s}": float(f(a[f"{k}_error_deg"]))
            for k in ("roll", "pitch", "yaw")
            for s, f in (("mean", np.mean), ("var", np.var))
        },
        "rotation_deg_mean": float(r.mean()),
        "rotation_deg_median": float(np.median(r)),
        "add_s_mm_mean": float(a["add_s_mm"].mean()),
        **({"mssd_mm_mean": float(a["mssd_mm"].mean())} if "mssd_mm" in a else {}),
        "within_1cm_5deg": float(np.mean((p < 1.0) & (r < 5.0))),
    }


def instance_errors(
    R_est: np.ndarray,
    t_est_m: np.ndarray,
    R_gt: np.ndarray,
    t_gt_m: np.ndarray,
    model,
    T_world_cam: np.ndarray,
    continuous: tuple = (),
) -> dict:
    """The errors of one matched instance.

    Parameters
    ----------
    R_est, R_gt : (3, 3) float64
        Estimated and true model-to-camera rotations.
    t_est_m, t_gt_m : (3,) float64, m
    model : ObjectModel
    T_world_cam : (4, 4) float64
        Roll, pitch and yaw errors are those of the world-frame rotation taking the truth
        (its symmetric copy closest to the estimate) to the estimate.
    continuous : tuple of ((3,) unit axis, (3,) offset m)
        The model's continuous symmetries (``plausible.datasets.models_io.continuous_symmetries``).

    Returns
    -------
    dict
        ``position_error_cm`` (to the symmetric copy's origin), ``roll_error_deg``,
        ``pitch_error_deg``, ``yaw_error_deg``, ``rotation_error_deg`` (geodesic),
        ``add_s_mm``, ``mssd_mm``.
    """
    continuous = tuple(continuous)
    if continuous:
        R_gt_sym, t_gt_sym = closest_symmetric_pose(R_est, R_gt, t_gt_m, model, continuous)
    else:  # discrete symmetries: the origin is on every symmetry axis
        syms = np.array([np.eye(3)] + [s[:3, :3] for s in model.symmetries])
        R_gt_sym, t_gt_sym = closest_symmetric_rotation(R_est, R_gt, syms), t_gt_m
    Rw = T_world_cam[:3, :3]
    d_rpy = np.degrees(np.abs(matrix_to_rpy((Rw @ R_est) @ (Rw @ R_gt_sym).T)))
    T_est, T_gt = make_transform(R_est, t_est_m), make_transform(R_gt, t_gt_m)
    pts = model_points(model)
    pts = pts[:: max(1, len(pts) // MSSD_POINTS)]
    steps = CONTINUOUS_STEPS if len(continuous) == 1 else 0
    if len(continuous) > 1:  # a ball: every turn is a symmetry, only its centre matters
        mssd_m = float(np.linalg.norm(t_est_m - t_gt_m))
    else:
        mssd_m = mssd(pts, T_est, T_gt, symmetric_transforms(model, continuous, steps))
    return {
        "position_error_cm": float(np.linalg.norm(t_est_m - t_gt_sym) * 100),
        "roll_error_deg": float(d_rpy[0]),
        "pitch_error_deg": float(d_rpy[1]),
        "yaw_error_deg": float(d_rpy[2]),
        "rotation_error_deg": float(np.degrees(geodesic_angle(R_est, R_gt_sym))),
        "add_s_mm": add_s(model_points(model), T_est, T_gt) * 1000,
        "mssd_mm": mssd_m * 1000,
    }
