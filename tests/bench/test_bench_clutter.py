import math

from bench.bench_clutter import category_rows, instance_counts, markdown_table


def _inst(cat, role, pos_cm, rot_deg, scene):
    return {
        "category": cat,
        "role": role,
        "position_error_cm": pos_cm,
        "rotation_error_deg": rot_deg,
        "scene_id": scene,
        "im_id": 0,
    }


def _truth(cat, scene, *roles):
    return {"scene_id": scene, "im_id": 0, "category": cat, "roles": list(roles)}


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
    truth = [_truth("touching", 1, "touching", "touching"), _truth("occluded", 2, "occluder", "hidden support")]
    per_image = {(1, 0): {"explained": 0.9, "confidence": 0.8}, (2, 0): {"explained": 0.7, "confidence": math.nan}}
    rows = {r["category"]: r for r in category_rows(report, truth, per_image)}
    assert list(rows) == ["touching", "occluded", "ALL"]  # the paper's order, then all
    assert rows["touching"]["visible_cm"] == 1.75 and rows["touching"]["within_share"] == 0.5
    assert math.isnan(rows["touching"]["hidden_cm"])
    assert rows["occluded"]["visible_cm"] == 0.2 and rows["occluded"]["hidden_cm"] == 1.5
    assert rows["ALL"]["disp_max_mm"] == 7.0 and rows["ALL"]["time_s"] == 15.0
    assert rows["ALL"]["explained"] == 0.8 and rows["ALL"]["confidence"] == 0.8  # NaN left out
    assert rows["ALL"]["failed"] == 0
    table = markdown_table(list(rows.values()))
    touching, occluded = table.splitlines()[2:4]
    assert "1.75 X" in touching and "| 0 / 0 | - |" in touching  # no hidden support there
    assert "0.20 ok" in occluded and "1.50 ok" in occluded and "7.0 X" in occluded


def test_a_failed_image_is_wrong_in_every_denominator_and_has_its_own_column():
    """Scene 2's image failed (no estimate): its instances count in the truth and as outside 1 cm
    and 5 deg; scene 3's image lost one of its two instances; the means cannot meet the goal then."""
    report = {
        "by_category": {"touching": {}},
        "instances": [
            _inst("touching", "touching", 0.5, 2.0, 1),
            _inst("touching", "touching", 0.4, 1.0, 1),
            _inst("touching", "touching", 0.3, 1.0, 3),
        ],
        "images": [{"category": "touching", "scene_id": s, "im_id": 0, "time_s": 1.0} for s in (1, 3)],
    }
    truth = [_truth("touching", s, "touching", "touching") for s in (1, 2, 3)]
    truth.append(_truth("stacked", 4, "bottom", "top"))  # a whole category failed
    counts = instance_counts(truth[:3], report)
    assert counts == {
        "images": 3,
        "failed": 1,
        "visible": 6,
        "hidden": 0,
        "visible_matched": 3,
        "hidden_matched": 0,
        "within": 3,
    }
    rows = {r["category"]: r for r in category_rows(report, truth)}
    assert list(rows) == ["touching", "stacked", "ALL"]  # the failed category has its row
    assert rows["touching"]["within_share"] == 0.5 and rows["touching"]["failed"] == 1
    assert rows["stacked"]["failed"] == 1 and rows["stacked"]["within_share"] == 0.0
    assert rows["ALL"]["images"] == 4 and rows["ALL"]["failed"] == 2 and rows["ALL"]["within_share"] == 3 / 8
    table = markdown_table(list(rows.values()))
    touching, stacked, everything = table.splitlines()[2:5]
    assert "| touching | 3 | 1 | 3 / 6 | 0.40 X |" in touching  # under the goal, but instances missing
    assert "50% (3 / 6)" in touching
    assert stacked.startswith("| stacked | 1 | 1 | 0 / 2 | - |")
    assert "| ALL | 4 | 2 | 3 / 8 |" in everything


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
    truth = [
        _truth(c, k, {"clutter6": "bottom", "clutter8": "middle", "mixed": "lying"}[c]) for k, c in enumerate(cats, 1)
    ]
    rows = category_rows(report, truth)
    assert [r["category"] for r in rows] == [*cats, "ALL"]  # the generator's order, not the dict's
    assert rows[1]["visible_cm"] == 2.0 and rows[3]["visible"] == 3
    assert set_suffix(CATEGORIES) == "" and set_suffix(("clutter6", "mixed")) == "-clutter6-mixed"
