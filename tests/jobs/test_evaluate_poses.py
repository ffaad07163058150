"""Evaluation from a BOP CSV: ground truth scores zero error; a known offset scores that offset."""

import numpy as np
import pytest

from plausible.datasets import bop_io, results_io
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.pipeline.geometry.transforms import rpy_to_matrix
from plausible.schemas import estimates as S


def _write_results(dataset, out, method, transform):
    rows = []
    for sdir in sorted((dataset / "test").iterdir()):
        gt = bop_io.load_scene_gt(sdir / "scene_gt.json")
        cams = bop_io.load_scene_camera(sdir / "scene_camera.json")
        for im_id, insts in gt.items():
            for g in insts:
                R, t = transform(g.R_m2c, g.t_m2c_m, cams[im_id])
                rows.append(
                    {
                        S.SCENE_ID: int(sdir.name),
                        S.IM_ID: im_id,
                        S.OBJ_ID: g.obj_id,
                        S.STATUS: "ok",
                        S.SCORE: 1.0,
                        S.R_M2C: R.reshape(-1).tolist(),
                        S.T_M2C_MM: (t * 1000).tolist(),
                        S.TIME_S: 0.5,
                    }
                )
    results_io.save_bop_csv(results_io.bop_csv_path(out, method, dataset.name, "test"), rows)


def test_ground_truth_scores_zero_and_is_plausible(cuboid_dataset, tmp_path):
    _write_results(cuboid_dataset, tmp_path, "gt", lambda R, t, cam: (R, t))
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path), "gt")
    a = rep["all"]
    assert a["n"] == len(bop_io.load_targets(cuboid_dataset / "test_targets_bop19.json"))
    assert a["position_cm_mean"] < 1e-3 and a["rotation_deg_mean"] < 1e-2 and a["add_s_mm_mean"] < 0.01
    assert a["within_1cm_5deg"] == 1.0
    assert a["unsupported_objects"] == 0 and a["implausible_images"] == 0
    assert a["max_penetration_mm_mean"] < 2.0 and a["displacement_1s_mm_mean"] < 3.0
    assert set(rep["by_category"]) == {"touching", "stacked"}
    assert (tmp_path / "eval" / "gt.json").exists()


def test_known_offsets_score_those_offsets(cuboid_dataset, tmp_path):
    dR = rpy_to_matrix(np.array([0.0, 0.0, np.deg2rad(10.0)]))
    _write_results(cuboid_dataset, tmp_path, "off", lambda R, t, cam: (R @ dR, t + np.array([0.01, 0.0, 0.0])))
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path), "off", plausibility=False)
    errs = np.array([[x["position_error_cm"], x["rotation_error_deg"]] for x in rep["instances"]])
    assert np.allclose(errs[:, 0], 1.0, atol=1e-3)
    assert np.allclose(errs[:, 1], 10.0, atol=1e-3)
    assert rep["all"]["within_1cm_5deg"] == 0.0


def test_floating_estimate_is_flagged(cuboid_dataset, tmp_path):
    # lift everything 3 cm up (world z): the lowest objects float and fall
    _write_results(cuboid_dataset, tmp_path, "up", lambda R, t, cam: (R, t + cam.R_w2c @ np.array([0.0, 0.0, 0.03])))
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path), "up")
    assert rep["all"]["unsupported_objects"] > 0
    assert rep["all"]["displacement_1s_mm_mean"] > 10


def test_missing_csv_names_the_file(cuboid_dataset, tmp_path):
    with pytest.raises(FileNotFoundError, match="nope_"):
        evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path), "nope")
