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


def test_search_gap_tells_search_failures_from_right_images(cuboid_dataset, tmp_path):
    # the truth itself: right, and it scores as well as itself (gap ~ 0 after its projection)
    _write_results(cuboid_dataset, tmp_path / "gt", "gt", lambda R, t, cam: (R, t))
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path / "gt"), "gt", plausibility=False)
    assert {x["outcome"] for x in rep["images"]} == {"right"}
    assert all(abs(x["search_gap"]) < 20.0 for x in rep["images"])
    assert rep["all"]["right_images"] == len(rep["images"]) and rep["all"]["search_failures"] == 0

    # every object 6 cm off along world x: wrong, and the truth scores far better, so each is a
    # search failure, counted per category and listed in the table
    def shifted(R, t, cam):
        return R, t + cam.R_w2c @ np.array([0.06, 0.0, 0.0])

    _write_results(cuboid_dataset, tmp_path / "off", "off", shifted)
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path / "off"), "off", plausibility=False)
    assert {x["outcome"] for x in rep["images"]} == {"search"}
    assert all(x["loglik_truth"] > x["loglik_estimate"] + 50 for x in rep["images"])
    assert {c: s["search_failures"] for c, s in rep["by_category"].items()} == {"touching": 2, "stacked": 2}
    assert "search failures (the truth's log-likelihood above" in evaluate_poses.format_table(rep)


def test_search_gap_skipped_on_request(cuboid_dataset, tmp_path):
    _write_results(cuboid_dataset, tmp_path, "gt", lambda R, t, cam: (R, t))
    rep = evaluate_poses.evaluate(str(cuboid_dataset), str(tmp_path), "gt", plausibility=False, search_gap=False)
    assert all("outcome" not in x for x in rep["images"]) and "search_failures" not in rep["all"]


def test_outcome_needs_a_wrong_image_and_a_gap():
    from plausible.jobs.evaluate.search_gap import SEARCH_TOL, instance_right, outcome

    assert outcome(True, -50.0) == "right"
    assert outcome(False, SEARCH_TOL + 0.5) == "search"
    assert outcome(False, SEARCH_TOL - 0.5) == "model" and outcome(False, -30.0) == "model"
    assert outcome(False, None) == "unscored"
    row = {"position_error_cm": 3.0, "rotation_error_deg": 40.0, "add_s_mm": 9.0}
    assert not instance_right(row, diameter_mm=60.0) and instance_right(row, diameter_mm=100.0)
