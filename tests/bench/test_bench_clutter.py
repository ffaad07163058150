import math

from bench.bench_clutter import category_rows, markdown_table


def _inst(cat, role, pos_cm, rot_deg, scene):
    return {
        "category": cat,
        "role": role,
        "position_error_cm": pos_cm,
        "rotation_error_deg": rot_deg,
        "scene_id": scene,
        "im_id": 0,
    }


def test_the_table_separates_visible_objects_from_hidden_supports_and_marks_the_goals():
    report = {
        "by_category": {"occluded": {}, "touching": {}},
        "instances": [
            _inst("touching", "touching", 0.5, 2.0, 1),
            _inst("touching", "touching", 3.0, 40.0, 1),
            _inst("occluded", "occluder", 0.2, 1.0, 2),
            _inst("occluded", "hidden support", 1.5, 80.0, 2),
        ],
        "images": [
            {"category": "touching", "scene_id": 1, "im_id": 0, "time_s": 10.0, "max_displacement_mm": 1.0},
            {"category": "occluded", "scene_id": 2, "im_id": 0, "time_s": 20.0, "max_displacement_mm": 7.0},
        ],
    }
    per_image = {(1, 0): {"explained": 0.9, "confidence": 0.8}, (2, 0): {"explained": 0.7, "confidence": math.nan}}
    rows = {r["category"]: r for r in category_rows(report, per_image)}
    assert list(rows) == ["touching", "occluded", "ALL"]  # the paper's order, then all
    assert rows["touching"]["visible_cm"] == 1.75 and rows["touching"]["within"] == 0.5
    assert math.isnan(rows["touching"]["hidden_cm"])
    assert rows["occluded"]["visible_cm"] == 0.2 and rows["occluded"]["hidden_cm"] == 1.5
    assert rows["ALL"]["disp_max_mm"] == 7.0 and rows["ALL"]["time_s"] == 15.0
    assert rows["ALL"]["explained"] == 0.8 and rows["ALL"]["confidence"] == 0.8  # NaN left out
    table = markdown_table(list(rows.values()))
    touching, occluded = table.splitlines()[2:4]
    assert "1.75 X" in touching and "| - |" in touching  # no hidden support there
    assert "0.20 ok" in occluded and "1.50 ok" in occluded and "7.0 X" in occluded


def test_the_harder_categories_get_their_own_rows_and_folders():
    from bench.bench_clutter import set_suffix
    from plausible.pipeline.synth.cuboid_scenes import CATEGORIES

    cats = ["clutter6", "clutter8", "mixed"]
    report = {
        "by_category": {"mixed": {}, "clutter8": {}, "clutter6": {}},
        "instances": [
            _inst("clutter6", "bottom", 0.5, 2.0, 1),
            _inst("clutter8", "middle", 2.0, 3.0, 2),
            _inst("mixed", "lying", 1.0, 9.0, 3),
        ],
        "images": [{"category": c, "scene_id": k, "im_id": 0, "time_s": 1.0} for k, c in enumerate(cats, 1)],
    }
    rows = category_rows(report)
    assert [r["category"] for r in rows] == [*cats, "ALL"]  # the generator's order, not the dict's
    assert rows[1]["visible_cm"] == 2.0 and rows[3]["visible"] == 3
    assert set_suffix(CATEGORIES) == "" and set_suffix(("clutter6", "mixed")) == "-clutter6-mixed"
