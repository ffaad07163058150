"""Every method on a small scene, on the 2-worker Ray, with the shared outputs, then the report."""

from pathlib import Path

import numpy as np
import pytest

from plausible.datasets import bop_io, results_io
from plausible.jobs.common.config_file import apply_config_file
from plausible.jobs.estimate import job as estimate_poses
from plausible.jobs.evaluate import poses as evaluate_poses
from plausible.jobs.evaluate import report
from plausible.pipeline.config_overrides import with_overrides
from plausible.pipeline.pose.config import EstimatorConfig
from plausible.schemas import estimates as S

# Every stage of each method's search (support tree, filter, pattern search with a global round, sweep) on a
# small budget: the tree a single path (what is tested here is that every method runs, not the search)
LIGHT_SEARCH = with_overrides(
    apply_config_file(EstimatorConfig(), Path(__file__).parents[1] / "data" / "light_search.json"),
    {"tree": {"beam": 1, "placements": 1}},
)


@pytest.fixture(scope="module")
def method_runs(ray_local, cuboid_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("methods")
    summaries = {}
    for m in estimate_poses.METHODS:
        cfg = estimate_poses.build_config(m, seed=0, particles=16, iterations=3, base=LIGHT_SEARCH)
        summaries[m] = estimate_poses.run(str(cuboid_dataset), str(out / m), cfg, workers=2, limit=1, progress=False)
    return out, summaries


def test_every_method_estimates_every_object(method_runs, cuboid_dataset):
    out, summaries = method_runs
    for m, s in summaries.items():
        assert s["counts"] == {"ok": 1, "error": 0, "skipped": 0}, m
        rows = results_io.load_bop_csv(results_io.bop_csv_path(out / m, m, cuboid_dataset.name, "test"))
        targets = bop_io.load_targets(cuboid_dataset / "test_targets_bop19.json")
        assert len(rows) == sum(t["inst_count"] for t in targets if t["scene_id"] == 1), m
        for r in rows:
            assert np.allclose(r["R"] @ r["R"].T, np.eye(3), atol=1e-5)
            assert 0.3 < np.linalg.norm(r["t_m"]) < 3.0  # in front of the camera, near the table


def test_methods_spend_comparable_budgets(method_runs):
    out, _ = method_runs
    evals = {}
    for m in estimate_poses.METHODS:
        rows = results_io.load_all_estimates(out / m)
        evals[m] = max(r[S.EVALUATIONS] for r in rows)
    # the filters' budget: a wide start and 3 iterations of 16, plus the same refinement for all
    refine = [r[S.EVALUATIONS] for r in results_io.load_all_estimates(out / "pipf")]
    for m in ("pimcpf", "pimcmc", "pf"):
        assert 0.5 * max(refine) <= evals[m] <= 1.5 * max(refine), (m, evals[m], max(refine))
    assert evals["icp"] == 1


def test_physics_projection_makes_estimates_rest(method_runs, cuboid_dataset):
    out, _ = method_runs
    pipf = evaluate_poses.evaluate(str(cuboid_dataset), str(out / "pipf"), "pipf")["all"]
    assert pipf["unsupported_objects"] == 0 and pipf["max_penetration_mm_mean"] < 5


def test_report_has_every_method_and_plots(method_runs, cuboid_dataset):
    out, _ = method_runs
    index = report.build_report(str(cuboid_dataset), str(out))
    text = index.read_text()
    for m in estimate_poses.METHODS:
        assert f"| {m} |" in text
    assert "paper PI-PF" in text and "| touching |" in text
    for png in ("errors_by_category.png", "convergence.png", "depth_comparison.png"):
        p = index.parent / png
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
