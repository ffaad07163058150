"""2D boxes: inclusive-pixel IoU, the box around each visible silhouette, pairing by obj_id; relations."""

import numpy as np
import pytest

from plausible.pipeline.evaluation import boxes2d, relations


def test_iou_of_inclusive_pixel_boxes():
    assert boxes2d.box_iou((0, 0, 9, 9), (0, 0, 9, 9)) == 1.0
    assert boxes2d.box_iou((0, 0, 9, 9), (5, 0, 14, 9)) == pytest.approx(50 / 150)  # 5 of 10 columns shared
    assert boxes2d.box_iou((0, 0, 0, 0), (0, 0, 0, 0)) == 1.0  # one pixel: x0 == x1
    assert boxes2d.box_iou((0, 0, 9, 9), (10, 0, 19, 9)) == 0.0  # touching edges share no pixel
    assert boxes2d.box_iou(None, (0, 0, 9, 9)) == 0.0


def test_silhouette_boxes_are_the_visible_pixels_extent():
    labels = np.full((20, 30), -1)
    labels[2:8, 3:12] = 0
    labels[5:15, 10:20] = 1  # in front of instance 0 where they overlap
    labels[0, 0] = 1
    boxes = boxes2d.silhouette_boxes(labels, 3)
    assert boxes[0] == (3, 2, 11, 7)
    assert boxes[1] == (0, 0, 19, 14)
    assert boxes[2] is None  # hidden everywhere
    assert boxes2d.mask_box(np.zeros((4, 4), bool)) is None


def test_pairs_by_obj_id_and_best_iou_and_counts_missing_objects_as_zero():
    est = [(4, (0, 0, 9, 9)), (4, (100, 100, 109, 109)), (7, None), (9, (0, 0, 9, 9))]
    lab = [(4, (101, 101, 110, 110)), (4, (0, 0, 9, 9)), (7, (50, 50, 60, 60)), (5, (0, 0, 5, 5))]
    rows = boxes2d.match_boxes(est, lab)
    by_est = {r["estimate"]: r for r in rows if r["estimate"] is not None}
    assert by_est[0]["iou"] == 1.0 and by_est[0]["labelled_xyxy"] == [0, 0, 9, 9]
    assert by_est[1]["iou"] == pytest.approx(81 / 119)  # the other instance's box, not the first's
    assert by_est[2]["iou"] == 0.0 and by_est[2]["labelled_xyxy"] == [50, 50, 60, 60]  # hidden: IoU 0
    assert by_est[3]["labelled_xyxy"] is None and by_est[3]["iou"] == 0.0  # no label of obj 9
    missed = [r for r in rows if r["estimate"] is None]
    assert [(r["obj_id"], r["iou"]) for r in missed] == [(5, 0.0)]
    s = boxes2d.on_box_summary(rows)
    assert s == {"labelled_boxes": 4, "on_box": 2, "box_iou_min": 0.0}


def test_relation_holds_when_every_stated_support_is_in_supported_by():
    rels = [{"obj_id": 4, "on": [0, 2]}, {"obj_id": 2, "on": [0]}, {"obj_id": 9, "on": [4]}]
    est = [(4, [2, 0, 5]), (2, [3]), (9, None)]
    got = relations.relations_held(rels, est)
    assert [r["held"] for r in got] == [True, False, False]
    assert relations.relations_held([{"obj_id": 1, "on": [0]}], []) == [{"obj_id": 1, "on": [0], "held": False}]
