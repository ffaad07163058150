"""A job's ``--config FILE.json``: overrides of its frozen configuration dataclasses."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from plausible.pipeline.config_overrides import ConfigError, with_overrides
from plausible.pipeline.pose.config import RENAMED_FIELDS, EstimatorConfig, renamed_overrides

log = logging.getLogger(__name__)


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
    if isinstance(config, EstimatorConfig) and isinstance(overrides, dict):
        overrides, old = renamed_overrides(overrides)
        for name in old:
            log.warning("%s: %s is now %s (the configuration by concept)", path, name, RENAMED_FIELDS[name])
    try:
        return with_overrides(config, overrides)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
