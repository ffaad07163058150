"""The run's environment: the Ray session the drivers use and the package versions a run records."""

from __future__ import annotations

import importlib.metadata as md
import os
import platform
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # plausible/
DEFAULT_PACKAGES = ("numpy", "scipy", "ray", "pybullet", "pyrender", "trimesh", "open3d", "pyarrow", "rerun-sdk")


JOB_CONFIG_ENV = "RAY_JOB_CONFIG_JSON_ENV_VAR"  # set by Ray in the driver of a `ray job submit`


def in_ray_job() -> bool:
    """Whether this process is the driver of a Ray job (``ray job submit``): the job's runtime
    environment (its ``--working-dir``) is already set and must not be set again."""
    return JOB_CONFIG_ENV in os.environ


def resolve_address(explicit: str | None = None) -> str | None:
    """The Ray cluster to join: ``explicit`` (``--ray-address``), else ``$RAY_ADDRESS`` when it
    names a cluster (``host:port``, ``ray://host:port``); None: start a new local Ray.

    ``auto`` joins whichever cluster was started last on this machine, perhaps another user's:
    it is taken from ``--ray-address auto`` only, never from the environment (except in a Ray
    job, whose driver Ray points at its own cluster).
    """
    from plausible.pipeline.config_overrides import ConfigError

    if explicit:
        return explicit.strip()
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if env == "auto" and not in_ray_job():
        raise ConfigError(
            "RAY_ADDRESS=auto would join whichever Ray cluster was started last on this machine; "
            "name yours (RAY_ADDRESS=host:6379) or pass --ray-address auto"
        )
    return env or None


def start_ray(address: str | None = None, workers: int | None = None) -> None:
    """Connect to ``address`` (a running cluster) or start a new local Ray of ``workers`` CPUs;
    no-op if up. Never joins a cluster it was not given (a local start is ``address="local"``).

    A local Ray's workers import ``plausible`` from where this driver does; a cluster is sent
    the package itself (``py_modules``), so its nodes need only the pinned dependencies; inside
    a Ray job the job's own runtime environment (``--working-dir .``) already carries it.
    """
    import logging

    import ray

    from plausible.jobs.common.console import VERBOSE_ENV, verbose

    if ray.is_initialized():
        return
    env_vars = {"PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    if verbose():
        env_vars[VERBOSE_ENV] = "1"
    quiet = {} if verbose() else {"logging_level": logging.ERROR}  # Ray's start-up INFO and WARNING lines
    if address and in_ray_job():
        ray.init(address=address, **quiet)
    elif address:
        ray.init(address=address, runtime_env={"py_modules": [str(PACKAGE_DIR)], "env_vars": env_vars}, **quiet)
    else:
        ray.init(
            address="local",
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
