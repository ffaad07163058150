"""A job's ``--config FILE.json``: overrides of its frozen configuration dataclasses."""

from __future__ import annotations

import json
from pathlib import Path

from plausible.pipeline.config_overrides import ConfigError, with_overrides


def apply_config_file(config, path: str | Path | None):
    """``config`` with the overrides of the JSON file at ``path`` (``config`` itself when None).

    Raises
    ------
    ConfigError
        Naming the file and what is wrong: unreadable, not JSON, an unknown field, a wrong type.
    """
    if path is None:
        return config
    try:
        overrides = json.loads(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the configuration ({e.strerror or e})") from e
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: not JSON ({e})") from e
    try:
        return with_overrides(config, overrides)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
