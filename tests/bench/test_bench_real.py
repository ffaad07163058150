"""The real-frame bench's figures and verdicts from an evaluation report."""

from bench.bench_real import frame_figures, verdict_table, verdicts


def _image(**kw):
    base = {"scene_id": 1, "im_id": 0, "time_s": 50.0, "latency_s": 25.0, "explained_share": 0.5}
    base.update({"max_penetration_mm": 1.0, "max_displacement_mm": 2.0})
    return {**base, **kw}


def test_figures_and_verdicts_of_a_labelled_frame_without_ground_truth(tmp_path):
    report = {
        "images": [_image(labelled_boxes=5, on_box=4, box_iou_min=0.1, relations_stated=1, relations_held=1)],
        "instances": [],
        "all": {"labelled_boxes": 5, "on_box": 4, "box_iou_min": 0.1, "relations_stated": 1, "relations_held": 1},
    }
    f = frame_figures(tmp_path, report)  # no scene_gt.json there
    assert f["gt"] is None and f["explained_target"] == 0.45 and f["seconds"] == 25.0
    v = verdicts(f)
    assert v == {"box": False, "gt": None, "rel": True, "plaus": True, "expl": True, "time": True}


def test_ground_truth_frame_compares_the_explained_share_with_the_truths(tmp_path):
    scene = tmp_path / "test" / "000001"
    scene.mkdir(parents=True)
    gt = {"obj_id": 1, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500]}
    (scene / "scene_gt.json").write_text('{"0": [%s, %s]}' % ((str(gt).replace("'", '"'),) * 2))
    inst = {"position_error_cm": 1.0, "add_s_mm": 5.0, "diameter_mm": 100.0}
    report = {
        "images": [_image(explained_share_truth=0.6, explained_share_estimate=0.45, max_displacement_mm=6.0)],
        "instances": [inst],  # one of the two ground-truth objects estimated
        "all": {},
    }
    f = frame_figures(tmp_path, report)
    assert (f["gt"], f["gt_right"]) == (2, 1)
    assert f["explained"] == 0.45 and abs(f["explained_target"] - 0.5) < 1e-12
    v = verdicts(f)
    assert v["gt"] is False and v["expl"] is False and v["plaus"] is False and v["box"] is None
    lines = verdict_table({"a_bop": f, "b_bop": {"images": 0, "error": "exit 2"}})
    assert lines[-1].split()[-1] == "0/2" and "FAIL" in lines[2]
