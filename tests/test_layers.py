"""The layers are enforced: the import contracts of pyproject.toml hold, and break when a layer
imports what it must not; the README's layout table names every sub-package."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"], cwd=root, env=env, capture_output=True, text=True, timeout=300
    )


def test_the_import_contracts_hold():
    r = _lint(REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


def _lint_with_import(tmp_path: Path, module: str, line: str) -> subprocess.CompletedProcess:
    """lint-imports on a copy of the package whose ``module`` (a path under plausible/) gets ``line``."""
    shutil.copytree(REPO / "plausible", tmp_path / "plausible", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    path = tmp_path / "plausible" / module
    path.write_text(path.read_text() + f"\n{line}  # noqa\n")
    return _lint(tmp_path)


def test_a_pipeline_module_importing_pybullet_breaks_the_contracts(tmp_path):
    r = _lint_with_import(tmp_path, "pipeline/geometry/transforms.py", "import pybullet")
    assert r.returncode != 0
    assert "pipeline is numpy and scipy" in r.stdout and "BROKEN" in r.stdout
    assert "plausible.pipeline.geometry.transforms -> pybullet" in r.stdout


def test_a_dataset_reader_importing_a_job_breaks_the_layers(tmp_path):
    r = _lint_with_import(tmp_path, "datasets/bop_io.py", "from plausible.jobs.estimate import recording")
    assert r.returncode != 0 and "layers" in r.stdout and "BROKEN" in r.stdout


def test_a_wing_reaching_into_another_breaks_the_independence(tmp_path):
    r = _lint_with_import(tmp_path, "jobs/evaluate/report.py", "from plausible.jobs.estimate import job")
    assert r.returncode != 0 and "wings are independent" in r.stdout and "BROKEN" in r.stdout
    assert "plausible.jobs.evaluate.report -> plausible.jobs.estimate.job" in r.stdout


def test_common_importing_a_wing_breaks_the_layers(tmp_path):
    r = _lint_with_import(tmp_path, "jobs/common/session.py", "from plausible.jobs.catalogue import worker")
    assert r.returncode != 0 and "stand on jobs.common" in r.stdout and "BROKEN" in r.stdout


def test_the_geometry_kit_importing_a_concept_breaks_the_contracts(tmp_path):
    r = _lint_with_import(tmp_path, "pipeline/geometry/camera.py", "from plausible.pipeline.pose import config")
    assert r.returncode != 0 and "geometry kit" in r.stdout and "BROKEN" in r.stdout


def test_the_readme_layout_names_every_sub_package():
    readme = (REPO / "README.md").read_text()
    table = readme[readme.index("## Layout") :]
    table = table[: table.index("\n## ", 5)]
    listed = set(re.findall(r"`(plausible/[\w/]+?)/?`", table))
    packages = {str(p.parent.relative_to(REPO)) for p in (REPO / "plausible").rglob("*/__init__.py")}
    missing = sorted(packages - listed)
    assert not missing, f"README layout table lacks {missing}"


def test_no_function_in_jobs_or_pipeline_is_over_80_lines():
    """Drivers that read like their steps: a longer function is a pipeline waiting to be named."""
    import ast

    long = []
    for package in ("jobs", "pipeline"):
        for path in sorted((REPO / "plausible" / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > 80:
                        long.append(f"{path.relative_to(REPO)}:{node.name} ({n} lines)")
    assert not long, long
