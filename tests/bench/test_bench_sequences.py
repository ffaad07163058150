"""bench_sequences: the figures of a run from constructed rows, and one tiny real bench run."""

import math
from pathlib import Path

from bench import bench_sequences as bench

FILTER_ONLY = Path(__file__).parents[1] / "data" / "filter_only.json"  # the page is tested, not the search


def _row(im, obj, evals, t, event="none", present=True):
    return {
        "latency_s": 2 * t,
        "scene_id": 1,
        "im_id": im,
        "obj_id": obj,
        "status": "ok",
        "evaluations": evals if present else None,
        "time_s": t,
        "event": event,
        "present": present,
    }


def _inst(im, pos_cm, rot_deg):
    return {"scene_id": 1, "im_id": im, "position_error_cm": pos_cm, "rotation_error_deg": rot_deg}


def test_the_figures_leave_out_each_scenes_first_frame():
    estimates = {
        (1, 0): [_row(0, 2, 1000, 10.0), _row(0, 3, 1000, 10.0)],
        (1, 1): [_row(1, 2, 100, 1.0), _row(1, 3, None, 1.0, "removed", present=False)],
        (1, 2): [_row(2, 2, 300, 3.0), _row(2, 3, None, 3.0, present=False)],
        (1, 3): [{"scene_id": 1, "im_id": 3, "obj_id": None, "status": "error", "time_s": 0.1, "event": None}],
    }
    held = {(1, 0): [2, 3], (1, 1): [2], (1, 2): [2], (1, 3): [2]}  # box 3 was taken away in frame 1
    report = {"instances": [_inst(0, 9.0, 90.0), _inst(0, 9.0, 90.0), _inst(1, 0.5, 2.0), _inst(2, 2.0, 2.0)]}
    f = bench.run_figures(report, estimates, held)
    assert f["frames"] == 3 and f["failed"] == 1 and f["matched"] == 2
    assert f["counted"] == 3 and f["unreported"] == 1  # frame 3 failed: its box is wrong
    assert f["position_cm"] == 1.25 and f["within"] == 1 and f["within_share"] == 1 / 3
    assert f["evaluations"] == 200 and f["time_s"] == 2.0  # a row away has no evaluations
    assert f["first_evaluations"] == 1000 and f["present_not_in_truth"] == 0 and f["away_in_truth"] == 0
    assert f["latency_s"] == 4.0
    alone = {**f, "evaluations": 800.0, "time_s": 8.0, "latency_s": 8.0}
    table = bench.runs_table({"tracked": f, "alone": alone}, {"tracked": 10.0, "alone": 40.0})
    assert table.splitlines()[-1].startswith("| tracked / alone | | | | | | | 0.25 | 0.25 | 0.50 | 0.25 |")
    assert "| 33% (1 / 3) |" in table.splitlines()[2]
    assert bench.frame_work(estimates)[(1, 1)]["events"] == [(3, "removed")]
    assert math.isnan(bench.run_figures({"instances": []}, {}, {})["position_cm"])


def test_a_box_reported_away_when_present_and_one_reported_present_when_away_count_as_wrong():
    """Frame 1 holds boxes 2 and 3; the run reports 3 away and 4 present: of the 3 counted (2, 3
    and the invented 4) only box 2, matched within 1 cm and 5 deg, is right."""
    estimates = {
        (1, 0): [_row(0, 2, 10, 1.0), _row(0, 3, 10, 1.0)],
        (1, 1): [_row(1, 2, 10, 1.0), _row(1, 3, None, 1.0, "removed", present=False), _row(1, 4, 10, 1.0, "added")],
    }
    held = {(1, 0): [2, 3], (1, 1): [2, 3]}
    report = {"instances": [_inst(0, 0.1, 1.0), _inst(0, 0.1, 1.0), _inst(1, 0.2, 1.0)]}
    counts = bench.instance_counts({(1, 1): [2, 3]}, estimates, report["instances"][2:])
    assert counts == {
        "truth_instances": 2,
        "present_not_in_truth": 1,
        "away_in_truth": 1,
        "unreported": 0,
        "matched": 1,
        "within": 1,
        "counted": 3,
    }
    f = bench.run_figures(report, estimates, held)
    assert f["position_cm"] == 0.2 and f["within_share"] == 1 / 3  # the matched mean alone would flatter
    assert bench.first_frames(held) == {(1, 0)}


def test_a_tiny_bench_run_prints_both_runs_the_events_and_every_frame(tmp_path, capsys):
    args = ["--seed", "3", "--scenes", "1", "--frames", "2", "--objects", "2", "--width", "320", "--height", "240"]
    args += ["--particles", "12", "--iterations", "1", "--config", str(FILTER_ONLY), "--per-frame"]
    args += ["--out", str(tmp_path / "out"), "--dataset", str(tmp_path / "data" / "seq")]
    assert bench.main(args) == 0
    text = capsys.readouterr().out
    assert text == (tmp_path / "out" / "bench_sequences.md").read_text()
    assert "generator seed 3 (tuning: 0-999; a check, not a measurement" in text  # which seeds it used
    assert f"config {FILTER_ONLY}" in text  # and the configuration both runs were given
    lines = text.splitlines()
    runs = {ln.split("|")[1].strip(): ln for ln in lines if ln.startswith(("| tracked", "| alone"))}
    assert set(runs) == {"tracked", "alone", "tracked / alone"}
    assert runs["tracked"].split("|")[2].strip() == "1"  # frames after the first
    assert "## Events of the tracked run" in text and any(ln.startswith("| all |") for ln in lines)
    assert sum(ln.startswith("| 1 | ") for ln in lines) == 2  # one line per frame
    assert (tmp_path / "data" / "seq" / "dataset_info.json").exists()


def test_box_counts_and_runs_are_read_and_a_bad_run_is_refused(capsys):
    assert bench.box_range("5") == (5, 5) and bench.box_range("5-9") == (5, 9)
    ap = bench.build_parser()
    args = ap.parse_args(["--objects", "5-9", "--distractors", "--camera", "moving"])
    assert bench.dataset_tag(args).endswith("-k5-9-640x480-moving-distractors")
    assert bench.main(["--runs", "alone"]) == 2  # the tracked run is what the page is about
    assert bench.main(["--runs", "tracked,twice"]) == 2
    assert "--runs" in capsys.readouterr().err
