"""Shared fixtures: one 2-worker local Ray for the session, small synthetic datasets."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


# Python leaves SIGINT ignored when it starts with SIGINT ignored (a background job of a script, and
# everything it starts, inherits that), and a Ctrl-C test's child then never sees its Ctrl-C: the
# wrapper puts SIGINT back to its default, then execs the command (which installs its own handler).
SIGINT_DEFAULT = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
)


@pytest.fixture
def interruptible():
    """``wrap(cmd)``: the Python command ``[sys.executable, ...]`` started with SIGINT at its default,
    whatever this process's disposition is (same process id, same arguments once started)."""

    def wrap(cmd: list[str]) -> list[str]:
        assert cmd[0] == sys.executable, cmd
        return [sys.executable, "-c", SIGINT_DEFAULT, *cmd[1:]]

    return wrap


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


SEQUENCE_FRAMES = 5  # frames of the shared tracked sequence run


@pytest.fixture(scope="session")
def sequence_run(ray_local, tmp_path_factory):
    """A generated sequence (1 scene, 3 boxes, every frame an action, 320x240, seed 5) and the estimate
    job's tracked run on it (16 particles, 2 iterations, 2 workers, every recording):
    ``(dataset root, OUT, summary)``."""
    from plausible.jobs.estimate import job
    from plausible.jobs.generate import sequences as gen
    from plausible.pipeline.synth.sequences import SequenceConfig

    frames = (SEQUENCE_FRAMES, SEQUENCE_FRAMES)
    cfg = gen.SequenceGeneratorConfig(
        scenes=1, objects=(3, 3), width=320, height=240, seed=5,
        sequence=SequenceConfig(frames=frames, still_probability=0.0),
    )  # fmt: skip
    root = gen.generate(tmp_path_factory.mktemp("data") / "seq", cfg, progress=False)
    out = tmp_path_factory.mktemp("out") / "tracked"
    config = job.build_config("pipf", 0, 16, 2)
    summary = job.run(str(root), str(out), config, workers=2, progress=False, recordings="all")
    return root, out, summary
