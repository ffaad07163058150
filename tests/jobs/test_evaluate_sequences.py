"""The evaluation of a real tracked sequence run: event detection and presence beside the pose errors."""

import copy
import json

import pytest

from plausible.datasets import results_io
from plausible.datasets.dataset import Dataset
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.schemas import estimates as S

FRAMES = 5  # the shared run's (tests/conftest.py: SEQUENCE_FRAMES)


@pytest.fixture(scope="module")
def evaluated(sequence_run):
    """The shared tracked sequence run (tests/conftest.py) and its evaluation."""
    root, out, _ = sequence_run
    return root, out, evaluate_poses.evaluate(str(root), str(out))


def _truth_events(root):
    events = json.loads((root / "test" / "000001" / "scene_events.json").read_text())
    return [(int(t), e["obj_id"], e["event"], e["action"]) for t, evs in events.items() for e in evs]


def test_the_report_counts_events_and_presence_and_they_add_up(evaluated):
    root, out, rep = evaluated
    truth = _truth_events(root)
    ev, pr = rep["events"], rep["presence"]
    assert ev["all"]["truth"] == len(truth)
    for c in [*ev["by_event"].values(), *ev["by_action"].values(), ev["all"]]:
        assert c["tp"] + c["fn"] == c["truth"] and c["tp"] + c["fp"] == c["reported"]
        for v in (c["precision"], c["recall"]):
            assert v is None or 0.0 <= v <= 1.0
    assert sum(c["truth"] for c in ev["by_event"].values()) == len(truth)
    assert {a for *_, a in truth} <= set(ev["by_action"])
    rows = [r for rs in results_io.estimates_by_image(out).values() for r in rs]
    reported = [r for r in rows if r[S.EVENT] in ("moved", "added", "removed")]
    assert ev["all"]["reported"] == len(reported)
    assert pr["frames"] == FRAMES
    assert pr["truth_instances"] == pr["present_right"] + pr["away_in_truth"] + pr["unreported"]
    assert pr["reported_present"] == pr["present_right"] + pr["present_not_in_truth"]
    assert pr["reported_away"] == pr["away_right"] + pr["away_in_truth"]
    assert pr["reported_present"] + pr["reported_away"] == len(rows)  # every target, every frame
    assert pr["reported_present"] == rep["all"]["n"] + pr["present_not_in_truth"]  # the matched BOP CSV rows
    assert json.loads((out / "eval" / "pipf.json").read_text())["events"]["all"] == ev["all"]
    table = evaluate_poses.format_table(rep)
    assert "events, detected in the frame they happen" in table and f"presence over {FRAMES} frames" in table


def test_an_invented_event_is_a_false_positive(evaluated):
    root, out, rep = evaluated
    estimates = copy.deepcopy(results_io.estimates_by_image(out))
    happened = {(t, o) for t, o, *_ in _truth_events(root)}
    frame, row = next(
        (k[1], r)
        for k, rs in sorted(estimates.items())
        for r in rs
        if k[1] > 0 and (k[1], r[S.OBJ_ID]) not in happened and r[S.EVENT] == "none" and r[S.PRESENT]
    )
    row[S.EVENT] = "moved"
    got = evaluate_poses.sequence_summaries(Dataset(root), estimates)["events"]
    before = rep["events"]
    assert got["all"]["fp"] == before["all"]["fp"] + 1 and got["all"]["tp"] == before["all"]["tp"]
    assert got["by_event"]["moved"]["fp"] == before["by_event"]["moved"]["fp"] + 1
    assert (frame, row[S.OBJ_ID]) in {(e["im_id"], e["obj_id"]) for e in got["invented"]}


def test_a_dataset_without_scene_events_has_no_sequence_report(tmp_path):
    (tmp_path / "test" / "000001").mkdir(parents=True)
    assert evaluate_poses.sequence_summaries(Dataset(tmp_path), {(1, 0): []}) == {}


def test_a_broken_scene_events_file_is_named(tmp_path):
    from plausible.datasets.bop_io import DatasetError
    from plausible.datasets.dataset import Dataset
    from plausible.jobs.evaluate.poses import scene_events

    (tmp_path / "test" / "000001").mkdir(parents=True)
    bad = tmp_path / "test" / "000001" / "scene_events.json"
    bad.write_text('{"0": [')
    with pytest.raises(DatasetError, match="000001/scene_events.json: not valid JSON"):
        scene_events(Dataset(tmp_path))
    bad.write_text("[1, 2]")
    with pytest.raises(DatasetError, match="expected"):
        scene_events(Dataset(tmp_path))
