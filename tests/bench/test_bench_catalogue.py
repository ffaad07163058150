"""The catalogue benchmark's comparison of runs (bench/bench_catalogue.py): pure functions on evaluations."""

from bench import bench_catalogue


def _ev(sims: dict, failed=()):
    return {
        "annotations": [{"annotation_id": k, "similarity": v} for k, v in sims.items()],
        "failed": [{"annotation_id": k} for k in failed],
    }


def test_an_annotation_more_than_two_points_worse_or_failed_is_listed_worst_first():
    one = _ev({"a": 90.0, "b": 80.0, "c": 70.0, "d": 60.0})
    four = _ev({"a": 88.5, "b": 95.0, "c": 60.0}, failed=["d"])
    assert bench_catalogue.worse_than(one, four) == [("d", -60.0), ("c", -10.0)]
    assert bench_catalogue.worse_than(four, one) == [("b", -15.0)]
