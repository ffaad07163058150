"""Frozen configuration dataclasses changed from nested dicts (a job's ``--config FILE.json``)."""

from __future__ import annotations

import dataclasses


class ConfigError(ValueError):
    """An override names no field, or gives a value of the wrong kind; the message names its path."""


def _coerce(value, default, annotation: str, path: str):
    if value is None and (default is None or "None" in annotation or "Optional" in annotation):
        return None
    if default is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if isinstance(default, int) and not float(value).is_integer():
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return type(default)(value)
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ConfigError(f"{path}: expected a string, got {value!r}")
    return value


def with_overrides(config, overrides: dict, path: str = ""):
    """A copy of the frozen dataclass ``config`` with ``overrides`` applied.

    Parameters
    ----------
    config : dataclass instance
        Nested dataclass fields are overridden by nested dicts; missing keys keep their values.
    overrides : dict
        As :func:`dataclasses.asdict` lays the configuration out, or any part of it.
    path : str
        Where ``config`` sits, for messages (``"filter."``).

    Raises
    ------
    ConfigError
        Naming the first unknown key or mistyped value, e.g. ``filter.n_particle: unknown field``.
    """
    if not isinstance(overrides, dict):
        raise ConfigError(f"{path.rstrip('.') or 'configuration'}: expected an object, got {overrides!r}")
    annotations = {f.name: str(f.type) for f in dataclasses.fields(config)}
    names = set(annotations)
    changes = {}
    for key, value in overrides.items():
        where = f"{path}{key}"
        if key not in names:
            raise ConfigError(f"{where}: unknown field (known: {', '.join(sorted(names))})")
        current = getattr(config, key)
        if dataclasses.is_dataclass(current):
            changes[key] = with_overrides(current, value, f"{where}.")
        else:
            changes[key] = _coerce(value, current, annotations[key], where)
    return dataclasses.replace(config, **changes)
