"""Shared fixtures: one 2-worker local Ray for the session, small synthetic datasets."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray with 2 CPUs, shared by every test that needs Ray."""
    import ray

    from plausible.jobs.common.session import start_ray

    start_ray(None, 2)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def cuboid_dataset(tmp_path_factory) -> Path:
    """A generated dataset (seed 0): scenes 1-2 touching, 3-4 stacked."""
    from plausible.jobs.generate.cuboids import GeneratorConfig, generate

    out = tmp_path_factory.mktemp("data") / "cuboids"
    return generate(
        out, GeneratorConfig(scenes_per_category=2, categories=("touching", "stacked"), seed=0), progress=False
    )
