"""The comparison report: Table I's rows, cells and order from small evaluation dicts, the crop of the
depth comparison, the plots, and the whole report from a tiny real run."""

import numpy as np
import pytest

from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.evaluate import report, report_depths, report_plots, report_tables
from plausible.pipeline.evaluation import pose_errors


def _instance(category, role, pos_cm, rot_deg, scene_id=1):
    return {
        "scene_id": scene_id,
        "im_id": 0,
        "obj_id": 1,
        "category": category,
        "role": role,
        "position_error_cm": float(pos_cm),
        "roll_error_deg": float(rot_deg) / 2,
        "pitch_error_deg": 0.0,
        "yaw_error_deg": float(rot_deg) / 2,
        "rotation_error_deg": float(rot_deg),
        "add_s_mm": float(pos_cm) * 10,
    }


def _report(method, instances):
    """Shaped as ``evaluate_poses.evaluate`` returns it."""
    cats = sorted({x["category"] for x in instances})
    return {
        "method": method,
        "by_category": {c: pose_errors.summarize([x for x in instances if x["category"] == c]) for c in cats},
        "by_role": {},
        "all": pose_errors.summarize(instances),
        "instances": instances,
        "images": [],
    }


# One scene per category; slant's roles in the generator's order (support before leaning), which is
# not the alphabetical one.
INFO = {
    "scenes": {
        "1": {"category": "clutter", "roles": ["clutter"] * 3},
        "2": {"category": "slant", "roles": ["support", "leaning"]},
        "3": {"category": "touching", "roles": ["touching", "touching"]},
        "4": {"category": "stacked", "roles": ["bottom", "top"]},
        "5": {"category": "extra", "roles": ["object"]},
    }
}
INFO_CATS = {m["category"] for m in INFO["scenes"].values()}


def _instances(pos_cm, rot_deg):
    return [
        _instance("clutter", "clutter", pos_cm, rot_deg, 1),
        _instance("clutter", "clutter", pos_cm + 0.2, rot_deg, 1),
        _instance("clutter", "clutter", pos_cm + 0.4, rot_deg, 1),
        _instance("slant", "support", pos_cm, rot_deg, 2),
        _instance("slant", "leaning", pos_cm + 0.1, rot_deg, 2),
        _instance("touching", "touching", pos_cm, rot_deg, 3),
        _instance("touching", "touching", pos_cm, rot_deg, 3),
        _instance("stacked", "bottom", pos_cm, rot_deg, 4),
        _instance("stacked", "top", pos_cm, rot_deg, 4),
        _instance("extra", "object", pos_cm, rot_deg, 5),
    ]


@pytest.fixture
def reports():
    # icp first and an unknown method: both end up in METHOD_ORDER, then the rest
    return {
        "icp": _report("icp", _instances(0.5, 6.0)),  # rotation over the goal
        "mine": _report("mine", _instances(1.5, 1.0)),  # position over the goal
        "pipf": _report("pipf", _instances(0.5, 1.0)),  # within both
    }


def _table(reports):
    lines = report_tables.table_one(reports, INFO).splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    return head, rows


def test_categories_in_the_papers_order_and_roles_in_the_generators(reports):
    rows = report_tables.table_rows(reports, INFO)
    assert [(r["category"], r["object"]) for r in rows] == [
        ("touching", "all"),
        ("stacked", "bottom"),
        ("stacked", "top"),
        ("stacked", "all"),
        ("slant", "support"),
        ("slant", "leaning"),
        ("slant", "all"),
        ("clutter", "all"),
        ("extra", "all"),
    ]
    assert report_tables.ordered_categories({"zeta", "occluded", "alpha", "touching", "clutter"}) == [
        "touching",
        "occluded",
        "clutter",
        "alpha",
        "zeta",
    ]


def test_no_category_repeated_in_the_object_column(reports):
    head, rows = _table(reports)
    assert head[:4] == ["category", "object", "n", "paper PI-PF pos cm"]
    for r in rows:
        assert r[1] == "all" or r[1] not in report_tables.ordered_categories(INFO_CATS), r
    # the category is named once, on its first row
    assert [r[0] for r in rows if r[0]] == ["touching", "stacked", "slant", "clutter", "extra"]


def test_count_column_and_variance_only_where_more_than_one(reports):
    head, rows = _table(reports)
    col = head.index("pipf pos cm (var)")
    by = {}
    cat = None
    for r in rows:
        cat = r[0] or cat
        by[(cat, r[1])] = r
    assert by[("stacked", "bottom")][2] == "1" and by[("stacked", "bottom")][col].endswith("(-)")
    assert by[("extra", "all")][2] == "1" and by[("extra", "all")][col].endswith("(-)")
    assert by[("stacked", "all")][2] == "2" and by[("stacked", "all")][col].endswith("(0.00)")
    assert by[("clutter", "all")][2] == "3"
    var = np.var([0.5, 0.7, 0.9])
    assert by[("clutter", "all")][col] == f"{report_tables.PASS} 0.70 ({var:.2f})"


def test_pass_mark_for_every_method_by_the_goal(reports):
    head, rows = _table(reports)
    assert [h.split()[0] for h in head[4::2]] == ["pipf", "icp", "mine"]
    for r in rows:
        pos = dict(zip(["pipf", "icp", "mine"], r[4::2]))
        assert pos["pipf"].startswith(report_tables.PASS), r
        assert pos["icp"].startswith(report_tables.FAIL), r  # 6 deg
        assert pos["mine"].startswith(report_tables.FAIL), r  # 1.5 cm
    assert report_tables.passes({"n": 1, "position_cm_mean": 1.0, "rotation_deg_mean": 5.0})
    assert not report_tables.passes({"n": 0})
    assert "1 cm" in report_tables.TABLE_ONE_LEGEND and "5 deg" in report_tables.TABLE_ONE_LEGEND


def test_paper_values_on_every_row_of_their_category(reports):
    _, rows = _table(reports)
    cat, paper = None, {}
    for r in rows:
        cat = r[0] or cat
        paper.setdefault(cat, set()).add(r[3])
    assert paper["touching"] == {"1.8"}
    assert paper["stacked"] == {"2.2"}
    assert paper["slant"] == {"3.1-4.4"}
    assert paper["clutter"] == {"-"} and paper["extra"] == {"-"}


def test_a_method_missing_objects_shows_its_own_count(reports):
    fewer = [
        x for x in reports["pipf"]["instances"] if not (x["category"] == "clutter" and x["position_error_cm"] > 0.8)
    ]
    reports["pipf"] = _report("pipf", fewer)
    rows = {(r["category"], r["object"]): r for r in report_tables.table_rows(reports, INFO)}
    row = rows[("clutter", "all")]
    assert row["n"] == 3 and row["stats"]["pipf"]["n"] == 2
    assert report_tables.rotation_cell(row["stats"]["pipf"], row["n"]).endswith("n=2")
    assert not report_tables.rotation_cell(row["stats"]["icp"], row["n"]).endswith("n=3")


def test_crop_window_frames_the_mask_at_the_aspect():
    mask = np.zeros((480, 640), bool)
    mask[200:240, 300:330] = True
    rows, cols = report_depths.crop_window(mask, pad_px=10, aspect=4 / 3)
    assert rows.start <= 200 and rows.stop >= 240 and cols.start <= 300 and cols.stop >= 330
    h, w = rows.stop - rows.start, cols.stop - cols.start
    assert abs(w / h - 4 / 3) < 0.05 and h < 100
    # at the border it shifts inside the image; an empty mask gives the whole image
    mask[:] = False
    mask[0:5, 630:640] = True
    rows, cols = report_depths.crop_window(mask, pad_px=10)
    assert rows.start == 0 and cols.stop == 640 and cols.start >= 0
    assert report_depths.crop_window(np.zeros((48, 64), bool)) == (slice(0, 48), slice(0, 64))


def test_plots_of_synthetic_data_are_written(reports, tmp_path):
    report_plots.plot_errors(reports, tmp_path / "e.png")
    curves = {
        "pipf": {"evaluations": [16, 32, 48], "loglik": [-900.0, -500.0, -300.0], "error_cm": [5, 2, 1], "images": 2},
        "icp": {"evaluations": [1], "loglik": [-400.0], "error_cm": [3.0], "images": 2},
        "pf": {"evaluations": [], "loglik": [], "error_cm": [], "images": 0},
    }
    report_plots.plot_convergence(curves, tmp_path / "c.png")
    for name in ("e.png", "c.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_from_a_tiny_real_run(cuboid_dataset, tmp_path):
    # two methods, one image each, in this process (no Ray): the whole report with its plots
    for m in ("pipf", "icp"):
        cfg = estimate_poses.build_config(m, seed=0, particles=8, iterations=1)
        estimate_poses.run(str(cuboid_dataset), str(tmp_path / m), cfg, serial=True, limit=1, progress=False)
    index = report.build_report(str(cuboid_dataset), str(tmp_path), depth_images=1)
    text = index.read_text()
    assert "| touching | all |" in text
    assert "pipf pos cm (var)" in text and "icp pos cm (var)" in text and report_tables.TABLE_ONE_LEGEND in text
    assert "icp spends one evaluation" in text
    for png in ("errors_by_category.png", "convergence.png", "depth_comparison.png"):
        p = index.parent / png
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
