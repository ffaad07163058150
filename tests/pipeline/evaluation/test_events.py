"""Event detection and presence counts of sequences, on constructed rows."""

import pytest

from plausible.pipeline.evaluation import events

# scene 1: frame 1 box 10 pushed, frame 2 box 10 picked, frame 4 box 10 placed back on the table;
# scene 2: frame 1 box 3 stacked onto box 2
SCENE_EVENTS = {
    1: {
        "0": [],
        "1": [{"obj_id": 10, "event": "moved", "action": "push"}],
        "2": [{"obj_id": 10, "event": "removed", "action": "pick"}],
        "3": [],
        "4": [{"obj_id": 10, "event": "added", "action": "place"}],
    },
    2: {"0": [], "1": [{"obj_id": 3, "event": "moved", "action": "stack"}]},
}


def _row(scene, im, obj, event="none", present=True, status="ok"):
    return {"scene_id": scene, "im_id": im, "obj_id": obj, "status": status, "present": present, "event": event}


def _frames(scene, n, objs=(2, 3, 10)):
    return [_row(scene, t, o) for t in range(n) for o in objs]


def _set(rows, scene, im, obj, **kw):
    for r in rows:
        if (r["scene_id"], r["im_id"], r["obj_id"]) == (scene, im, obj):
            r.update(kw)
    return rows


def _perfect():
    rows = _frames(1, 5) + _frames(2, 2)
    _set(rows, 1, 1, 10, event="moved")
    _set(rows, 1, 2, 10, event="removed", present=False)
    _set(rows, 1, 3, 10, present=False)
    _set(rows, 1, 4, 10, event="added")
    _set(rows, 2, 1, 3, event="moved")
    return rows


def test_truth_events_are_flattened_and_limited_to_the_frames_evaluated():
    truth = events.truth_events(SCENE_EVENTS)
    assert [(e["scene_id"], e["im_id"], e["event"]) for e in truth] == [
        (1, 1, "moved"),
        (1, 2, "removed"),
        (1, 4, "added"),
        (2, 1, "moved"),
    ]
    assert truth[0]["action"] == "push"
    assert len(events.truth_events(SCENE_EVENTS, frames={(1, 0), (1, 1), (1, 2)})) == 2
    assert events.frame_actions(truth) == {(1, 1): "push", (1, 2): "pick", (1, 4): "place", (2, 1): "stack"}


def test_a_perfect_report_detects_every_event():
    truth = events.truth_events(SCENE_EVENTS)
    s = events.event_summary(truth, events.reported_events(_perfect()))
    assert s["all"] == {"truth": 4, "reported": 4, "tp": 4, "fp": 0, "fn": 0, "precision": 1.0, "recall": 1.0}
    assert s["by_event"]["moved"]["tp"] == 2 and s["by_event"]["added"]["recall"] == 1.0
    assert set(s["by_action"]) == {"push", "pick", "place", "stack"}
    assert s["late"] == 0 and s["missed"] == [] and s["invented"] == []


def test_an_invented_event_is_a_false_positive_of_its_frames_action():
    truth = events.truth_events(SCENE_EVENTS)
    rows = _set(_perfect(), 1, 1, 2, event="moved")  # box 2 did not move when box 10 was pushed
    rows = _set(rows, 1, 3, 3, event="moved")  # nor box 3 in frame 3, where nothing happened
    s = events.event_summary(truth, events.reported_events(rows))
    assert s["all"]["fp"] == 2 and s["all"]["tp"] == 4 and s["all"]["precision"] == pytest.approx(4 / 6)
    assert s["by_event"]["moved"] == {
        "truth": 2,
        "reported": 4,
        "tp": 2,
        "fp": 2,
        "fn": 0,
        "precision": 0.5,
        "recall": 1.0,
    }
    assert s["by_action"]["push"]["fp"] == 1 and s["by_action"]["push"]["precision"] == 0.5
    assert s["by_action"]["none"] == {
        "truth": 0,
        "reported": 1,
        "tp": 0,
        "fp": 1,
        "fn": 0,
        "precision": 0.0,
        "recall": None,
    }
    assert {(e["im_id"], e["obj_id"]) for e in s["invented"]} == {(1, 2), (3, 3)}


def test_an_event_reported_a_frame_late_is_missed_and_invented():
    truth = events.truth_events(SCENE_EVENTS)
    rows = _set(_perfect(), 1, 4, 10, event="none")  # seen back one frame late
    rows += [_row(1, 5, o) for o in (2, 3)] + [_row(1, 5, 10, event="added")]
    s = events.event_summary(truth, events.reported_events(rows))
    assert s["by_event"]["added"] == {
        "truth": 1,
        "reported": 1,
        "tp": 0,
        "fp": 1,
        "fn": 1,
        "precision": 0.0,
        "recall": 0.0,
    }
    assert s["late"] == 1 and s["late_events"][0]["im_id"] == 4
    assert s["by_action"]["none"]["fp"] == 1  # frame 5 has no action of its own
    assert s["all"]["tp"] + s["all"]["fn"] == len(truth)


def test_wrong_kinds_error_rows_and_nones_are_not_detections():
    truth = events.truth_events(SCENE_EVENTS)
    rows = _set(_perfect(), 1, 2, 10, event="moved", present=True)  # a pick taken for a move
    rows = [r for r in rows if (r["scene_id"], r["im_id"]) != (2, 1)] + [
        {"scene_id": 2, "im_id": 1, "obj_id": None, "status": "error", "present": None, "event": None}
    ]
    s = events.event_summary(truth, events.reported_events(rows))
    assert s["by_event"]["removed"]["fn"] == 1 and s["by_event"]["moved"]["fp"] == 1
    assert s["by_event"]["moved"]["fn"] == 1  # the stack of the failed frame
    assert s["by_action"]["stack"]["recall"] == 0.0 and s["by_action"]["pick"]["fp"] == 1
    for c in [*s["by_event"].values(), *s["by_action"].values(), s["all"]]:
        assert c["tp"] + c["fn"] == c["truth"] and c["tp"] + c["fp"] == c["reported"]
        for v in (c["precision"], c["recall"]):
            assert v is None or 0.0 <= v <= 1.0


def test_no_events_anywhere_leave_precision_and_recall_undefined():
    s = events.event_summary([], [])
    assert s["all"]["precision"] is None and s["all"]["recall"] is None


def test_presence_counts_add_up():
    truth = {(1, 0): [2, 3, 10], (1, 1): [2, 3, 10], (1, 2): [2, 3], (1, 3): [2, 3], (2, 0): [2, 3]}
    rows = _frames(1, 4)
    _set(rows, 1, 1, 3, present=False)  # in the frame, reported away
    _set(rows, 1, 2, 10, present=False)  # rightly away
    # (1, 3): box 10 reported present though it is not there
    rows += [{"scene_id": 2, "im_id": 0, "obj_id": None, "status": "error", "present": None, "event": None}]
    rows += [_row(3, 0, 2)]  # a frame not evaluated is left out
    p = events.presence_summary(truth, rows)
    assert p["frames"] == 5 and p["truth_instances"] == 12
    assert p["present_not_in_truth"] == 1 and p["away_in_truth"] == 1 and p["unreported"] == 2
    assert p["reported_present"] == 10 and p["reported_away"] == 2 and p["away_right"] == 1
    assert p["truth_instances"] == p["present_right"] + p["away_in_truth"] + p["unreported"]
    assert p["reported_present"] == p["present_right"] + p["present_not_in_truth"]
    assert p["reported_away"] == p["away_right"] + p["away_in_truth"]
    wrong = sorted((e["scene_id"], e["im_id"], e["obj_id"], e["error"]) for e in p["errors"])
    assert wrong == [
        (1, 1, 3, "away_in_truth"),
        (1, 3, 10, "present_not_in_truth"),
        (2, 0, 2, "unreported"),
        (2, 0, 3, "unreported"),
    ]
