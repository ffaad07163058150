"""A job's ``--config FILE.json``: overrides of its frozen configuration dataclasses."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from plausible.pipeline.config_overrides import ConfigError, with_overrides

log = logging.getLogger(__name__)


def apply_config_file(config, path: str | Path | None, renamed=None):
    """``config`` with the overrides of the JSON file at ``path`` (``config`` itself when None).

    ``renamed``: ``renamed(overrides) -> (overrides, [(old, new), ...])`` moves fields an earlier
    version named otherwise to their new places (e.g. :func:`plausible.pipeline.pose.config.renamed_overrides`);
    each one moved is a warning naming the file and both names.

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
    if renamed is not None:  # fields an earlier version named otherwise, moved to their places
        overrides, moved = renamed(overrides)
        for old, new in moved:
            log.warning("%s: %s is now %s (read in its new place)", path, old, new)
    try:
        return with_overrides(config, overrides)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
