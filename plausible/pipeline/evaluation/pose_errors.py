"""Pose errors against ground truth: symmetry-aware rotation errors, ADD-S, instance matching, Table I.

All poses are model-to-camera (``R_m2c`` (3, 3), ``t_m2c`` (3,) in m); symmetries are the
model's discrete ones (``ObjectModel.symmetries``).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from plausible.pipeline.pose.icp import box_surface_points
from plausible.pipeline.poses import geodesic_angle, make_transform, matrix_to_rpy
from plausible.pipeline.symmetry import closest_symmetric_rotation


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
        "within_1cm_5deg": float(np.mean((p < 1.0) & (r < 5.0))),
    }


def instance_errors(
    R_est: np.ndarray, t_est_m: np.ndarray, R_gt: np.ndarray, t_gt_m: np.ndarray, model, T_world_cam: np.ndarray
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

    Returns
    -------
    dict
        ``position_error_cm``, ``roll_error_deg``, ``pitch_error_deg``, ``yaw_error_deg``,
        ``rotation_error_deg`` (geodesic), ``add_s_mm``.
    """
    syms = np.array([np.eye(3)] + [s[:3, :3] for s in model.symmetries])
    R_gt_sym = closest_symmetric_rotation(R_est, R_gt, syms)
    Rw = T_world_cam[:3, :3]
    d_rpy = np.degrees(np.abs(matrix_to_rpy((Rw @ R_est) @ (Rw @ R_gt_sym).T)))
    T_est, T_gt = make_transform(R_est, t_est_m), make_transform(R_gt, t_gt_m)
    return {
        "position_error_cm": float(np.linalg.norm(t_est_m - t_gt_m) * 100),
        "roll_error_deg": float(d_rpy[0]),
        "pitch_error_deg": float(d_rpy[1]),
        "yaw_error_deg": float(d_rpy[2]),
        "rotation_error_deg": float(np.degrees(geodesic_angle(R_est, R_gt_sym))),
        "add_s_mm": add_s(model_points(model), T_est, T_gt) * 1000,
    }
