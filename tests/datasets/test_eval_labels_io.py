"""Evaluation labels: boxes2d_eval_only.json and dataset_info's relations read, bad ones named."""

import json

import pytest

from plausible.datasets import eval_labels_io
from plausible.datasets.bop_io import DatasetError


def test_reads_boxes_per_image_and_skips_the_convention_note(tmp_path):
    scene = tmp_path / "test" / "000001"
    scene.mkdir(parents=True)
    boxes = {"convention": "inclusive", "0": [{"obj_id": 3, "bbox_xyxy": [1, 2, 30, 40]}]}
    (scene / eval_labels_io.BOXES2D_FILE).write_text(json.dumps(boxes))
    assert eval_labels_io.scene_boxes2d(tmp_path / "test", 1) == {0: [(3, (1, 2, 30, 40))]}
    assert eval_labels_io.scene_boxes2d(tmp_path / "test", 2) is None


@pytest.mark.parametrize(
    "content, what",
    [
        ("{", "not valid JSON"),
        ('{"0": {"obj_id": 1}}', "list of boxes"),
        ('{"0": [{"bbox_xyxy": [0, 0, 1, 1]}]}', "integer obj_id"),
        ('{"0": [{"obj_id": 1, "bbox_xyxy": [5, 0, 1, 1]}]}', "x0 <= x1"),
    ],
)
def test_malformed_boxes_name_the_file(tmp_path, content, what):
    path = tmp_path / eval_labels_io.BOXES2D_FILE
    path.write_text(content)
    with pytest.raises(DatasetError, match=what) as e:
        eval_labels_io.load_boxes2d(path)
    assert str(path) in str(e.value)


def test_relations_read_and_checked(tmp_path):
    info = tmp_path / "dataset_info.json"
    assert eval_labels_io.load_relations(info) == []  # no file: nothing to check
    info.write_text(json.dumps({"relations": [], "relations_note": "all rest on the table"}))
    assert eval_labels_io.load_relations(info) == []  # the note is prose: not parsed
    info.write_text(json.dumps({"relations": [{"obj_id": 4, "on": [0, 2]}]}))
    assert eval_labels_io.load_relations(info) == [{"obj_id": 4, "on": [0, 2]}]
    info.write_text(json.dumps({"relations": [{"obj_id": 4, "on": "table"}]}))
    with pytest.raises(DatasetError, match=r"dataset_info.json: relations\[0\]"):
        eval_labels_io.load_relations(info)
