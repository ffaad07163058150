"""The run's environment: the Ray session the drivers use and the package versions a run records."""

from __future__ import annotations

import importlib.metadata as md
import os
import platform
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # plausible/
DEFAULT_PACKAGES = ("numpy", "scipy", "ray", "pybullet", "pyrender", "trimesh", "open3d", "pyarrow", "rerun-sdk")


def start_ray(address: str | None = None, workers: int | None = None) -> None:
    """Connect to ``address`` (a running cluster) or start a local Ray of ``workers`` CPUs; no-op if up.

    A local Ray's workers import ``plausible`` from where this driver does; a cluster is sent
    the package itself (``py_modules``), so its nodes need only the pinned dependencies.
    """
    import logging

    import ray

    from plausible.jobs.console import VERBOSE_ENV, verbose

    if ray.is_initialized():
        return
    env_vars = {"PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    if verbose():
        env_vars[VERBOSE_ENV] = "1"
    quiet = {} if verbose() else {"logging_level": logging.ERROR}  # Ray's start-up INFO and WARNING lines
    if address:
        ray.init(address=address, runtime_env={"py_modules": [str(PACKAGE_DIR)], "env_vars": env_vars}, **quiet)
    else:
        ray.init(
            num_cpus=workers or os.cpu_count(),
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {**env_vars, "PYTHONPATH": str(PACKAGE_DIR.parent)}},
            **quiet,
        )


def package_versions(packages: tuple[str, ...] = DEFAULT_PACKAGES) -> dict:
    """``{"python": ..., package: version or None}`` for a run's ``run.json``."""
    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out
