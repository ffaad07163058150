"""Which Ray cluster the jobs join: only one they are given (``plausible.jobs.common.session``)."""

import pytest

from plausible.jobs.common import session
from plausible.pipeline.config_overrides import ConfigError


def test_the_address_comes_from_the_option_then_a_concrete_ray_address(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv(session.JOB_CONFIG_ENV, raising=False)
    assert session.resolve_address(None) is None  # a new local Ray
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.5:6379")
    assert session.resolve_address(None) == "10.0.0.5:6379"
    assert session.resolve_address("ray://h:10001") == "ray://h:10001"
    assert session.resolve_address("auto") == "auto"  # asked for explicitly


def test_auto_from_the_environment_is_refused_outside_a_ray_job(monkeypatch):
    monkeypatch.delenv(session.JOB_CONFIG_ENV, raising=False)
    monkeypatch.setenv("RAY_ADDRESS", "auto")
    with pytest.raises(ConfigError, match="RAY_ADDRESS=auto would join"):
        session.resolve_address(None)
    monkeypatch.setenv(session.JOB_CONFIG_ENV, "{}")  # `ray job submit`'s driver: Ray set it
    assert session.in_ray_job() and session.resolve_address(None) == "auto"
