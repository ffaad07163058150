"""Stroke files: round trip, structural errors naming the file and place, per-annotation problems."""

import json

import numpy as np
import pytest

from plausible.datasets import strokes_io
from plausible.datasets.bop_io import DatasetError


def _file(tmp_path, obj, scene=1, im=0):
    p = strokes_io.strokes_path(tmp_path, scene, im)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return p


def test_round_trip(tmp_path):
    a = strokes_io.Annotation(
        "000001_000000_00",
        (
            strokes_io.Stroke("geometric", np.array([[1.5, 2.25], [3.0, 4.0], [5.0, 1.0]])),
            strokes_io.Stroke("symmetry", np.array([[5.0, 6.0], [7.0, 8.0], [9.0, 9.5]])),
        ),
        obj_id=3,
    )
    b = strokes_io.Annotation(
        "000001_000000_01", (strokes_io.Stroke("geometric", np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])),)
    )
    path = strokes_io.strokes_path(tmp_path, 1, 0)
    strokes_io.save_strokes(path, strokes_io.StrokeFile(1, 0, (a, b)))
    sf = strokes_io.load_strokes(path)
    assert (sf.scene_id, sf.im_id, len(sf.annotations), sf.problems) == (1, 0, 2, ())
    a2 = sf.annotations[0]
    assert a2.obj_id == 3 and a2.n_geometric == 1 and a2.n_symmetry == 1
    assert np.allclose(a2.strokes[1].points_uv, a.strokes[1].points_uv)
    assert sf.annotations[1].obj_id is None
    assert strokes_io.list_stroke_files(tmp_path) == [path]


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "not valid JSON"),
        ([], "expected an object"),
        ({"scene_id": 1, "annotations": []}, "missing 'im_id'"),
        ({"scene_id": 2, "im_id": 0, "annotations": []}, "path says scene 1"),
        ({"scene_id": 1, "im_id": 0, "annotations": {}}, "'annotations' must be a list"),
    ],
)
def test_bad_files_name_the_file_and_the_problem(tmp_path, content, message):
    path = _file(tmp_path, content)
    with pytest.raises(DatasetError, match=message) as e:
        strokes_io.load_strokes(path)
    assert str(path) in str(e.value)


def test_a_bad_annotation_is_a_problem_and_the_others_survive(tmp_path):
    good = {"annotation_id": "a0", "strokes": [{"kind": "geometric", "points": [[1, 2], [3, 4], [5, 3]]}]}
    bad_kind = {"annotation_id": "a1", "obj_id": 4, "strokes": [{"kind": "outline", "points": [[1, 2]]}]}
    bad_point = {"annotation_id": "a2", "strokes": [{"kind": "geometric", "points": [[1, 2], [3]]}]}
    no_id = {"strokes": []}
    dup = dict(good)
    path = _file(tmp_path, {"scene_id": 1, "im_id": 0, "annotations": [good, bad_kind, bad_point, no_id, dup]})
    sf = strokes_io.load_strokes(path)
    assert [a.annotation_id for a in sf.annotations] == ["a0"]
    probs = {p.annotation_id: p for p in sf.problems}
    assert set(probs) == {"a1", "a2", "000001_000000_bad03", "000001_000000_bad04"}
    assert "annotations[1].strokes[0].kind" in probs["a1"].message and probs["a1"].obj_id == 4
    assert "annotations[2].strokes[0].points[1]" in probs["a2"].message
    assert "repeats" in probs["000001_000000_bad04"].message
    assert all(str(path) in p.message for p in sf.problems)
    with pytest.raises(DatasetError, match="kind must be one of"):
        strokes_io.load_strokes(path, strict=True)


def test_missing_file(tmp_path):
    with pytest.raises(DatasetError, match="file not found"):
        strokes_io.load_strokes(tmp_path / "strokes" / "000001" / "000000.json")
    assert strokes_io.list_stroke_files(tmp_path) == []


@pytest.mark.parametrize("points", [[[1, 2]], [[1, 2], [3, 4]]])
def test_an_annotation_of_a_one_or_two_point_geometric_stroke_is_strokes_too_short(tmp_path, points):
    short = {"annotation_id": "s", "strokes": [{"kind": "geometric", "points": points}]}
    # a short stroke beside one of 3 points is kept: the annotation still outlines its object
    mixed = {"annotation_id": "m", "strokes": [short["strokes"][0], {"kind": "geometric", "points": [[0, 0]] * 3}]}
    path = _file(tmp_path, {"scene_id": 1, "im_id": 0, "annotations": [short, mixed]})
    sf = strokes_io.load_strokes(path)
    assert [a.annotation_id for a in sf.annotations] == ["m"]
    (p,) = sf.problems
    assert p.code == "strokes_too_short" and p.annotation_id == "s"
    assert str(path) in p.message and f"have {len(points)} point(s)" in p.message
    with pytest.raises(DatasetError, match="strokes_too_short"):
        strokes_io.load_strokes(path, strict=True)
