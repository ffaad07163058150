"""plausible evaluate against evaluation-only labels: 2D boxes of a scene, relations of the dataset."""

import json
import shutil

import numpy as np

from plausible.datasets import eval_labels_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.pipeline.geometry import camera
from plausible.pipeline.geometry.transforms import transform_points
from plausible.pipeline.types import ImageKey
from tests.jobs.test_evaluate_poses import _write_results


def _projected_box(ds, g, intr):
    """The box around a ground-truth instance's projected model vertices (its whole silhouette)."""
    uv = camera.project(transform_points(g.T_cam_obj, ds.load_model(g.obj_id).vertices), intr)
    return [int(np.floor(uv[:, 0].min())), int(np.floor(uv[:, 1].min())), int(uv[:, 0].max()), int(uv[:, 1].max())]


def test_evaluate_scores_each_estimates_visible_box_against_the_labelled_one(cuboid_dataset, tmp_path):
    data = tmp_path / "cuboids"
    shutil.copytree(cuboid_dataset, data)
    ds = Dataset(str(data), "test")
    rec = ds.load_image(ImageKey(1, 0))
    labelled = [{"obj_id": g.obj_id, "bbox_xyxy": _projected_box(ds, g, rec.intrinsics)} for g in rec.gt]
    labelled.append({"obj_id": 99, "bbox_xyxy": [0, 0, 20, 20]})  # an object no estimate gives
    (data / "test" / "000001" / eval_labels_io.BOXES2D_FILE).write_text(json.dumps({"0": labelled}))
    info = json.loads((data / "dataset_info.json").read_text())
    info["relations"] = [{"obj_id": rec.gt[0].obj_id, "on": [0]}]
    (data / "dataset_info.json").write_text(json.dumps(info))

    _write_results(data, tmp_path / "run", "gt", lambda R, t, cam: (R, t))  # the truth as the estimate
    rep = evaluate_poses.evaluate(str(data), str(tmp_path / "run"), "gt", plausibility=False, search_gap=False)
    rows = [r for r in rep["boxes2d"] if (r["scene_id"], r["im_id"]) == (1, 0)]
    assert {r["scene_id"] for r in rep["boxes2d"]} == {1}  # only the labelled scene
    found = [r for r in rows if r["estimate"] is not None]
    assert len(found) == len(rec.gt)
    for r in found:  # the visible silhouette lies within the whole one, and the front one is on its box
        x0, y0, x1, y1 = r["box_xyxy"]
        lx0, ly0, lx1, ly1 = r["labelled_xyxy"]
        assert x0 >= lx0 - 1 and y0 >= ly0 - 1 and x1 <= lx1 + 1 and y1 <= ly1 + 1
    assert max(r["iou"] for r in found) > 0.9
    missed = [r for r in rows if r["estimate"] is None]
    assert [(r["obj_id"], r["iou"]) for r in missed] == [(99, 0.0)]
    image = next(x for x in rep["images"] if (x["scene_id"], x["im_id"]) == (1, 0))
    assert image["labelled_boxes"] == len(rec.gt) + 1 and image["on_box"] <= len(rec.gt)
    assert image["box_iou_min"] == 0.0
    assert rep["all"]["labelled_boxes"] == image["labelled_boxes"]
    # the run has no estimates rows, so no supported_by: the stated relation does not hold
    assert image["relations_stated"] == 1 and image["relations_held"] == 0
    table = evaluate_poses.format_table(rep)
    assert f"000001_000000: {image['on_box']}/{len(rec.gt) + 1} on box (min IoU 0.00)" in table

    # every estimate 20 cm to the side: off its box
    _write_results(data, tmp_path / "off", "off", lambda R, t, cam: (R, t + np.array([0.2, 0.0, 0.0])))
    off = evaluate_poses.evaluate(str(data), str(tmp_path / "off"), "off", plausibility=False, search_gap=False)
    assert next(x for x in off["images"] if x["scene_id"] == 1)["on_box"] == 0
