"""Parameter dataclasses filled from plain (Hydra) mappings, with errors that name the key and file.

One source for each default (ARCHITECTURE.md, "Configuration"): a tunable's value lives either in
its config file or in its dataclass; every loader goes through ``from_mapping``, which rejects
unknown keys so that a misspelt key is an error, never a silently ignored default.

Nested dataclass fields are filled recursively; lists become tuples (hashable, comparable).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from src.utils.errors import MapliteError

T = TypeVar("T")


class ConfigError(MapliteError, ValueError):
    """A config mapping that does not fit its dataclass: names where, the key and what is accepted."""


def _as_tuple(value):
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuple(x) for x in value)
    return value


def _field_types(cls) -> dict[str, Any]:
    try:
        return typing.get_type_hints(cls)
    except Exception:  # forward references a module cannot resolve: fall back to no nesting
        return {}


def from_mapping(cls: type[T], values: Mapping[str, Any] | T | None, where: str) -> T:
    """Instantiate dataclass ``cls`` from ``values`` (a mapping, an instance or None = defaults).

    ``where`` names the source for messages, e.g. ``"configs/maplite/stack.yaml"`` or
    ``"world.radar"``; nested fields extend it (``where.speed``). Unknown keys raise ConfigError
    naming ``where``, the keys and the accepted ones.
    """
    if values is None:
        return cls()
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        try:  # OmegaConf DictConfig and other mapping-likes
            values = dict(values)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{where}: expected a mapping of {cls.__name__} parameters, "
                              f"got {type(values).__name__}") from err
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; expected some of {sorted(names)}")
    types = _field_types(cls)
    kwargs = {}
    for key, value in values.items():
        hint = types.get(key)
        if isinstance(hint, type) and dataclasses.is_dataclass(hint) and not isinstance(value, hint):
            kwargs[key] = from_mapping(hint, value, f"{where}.{key}")
        else:
            kwargs[key] = _as_tuple(value)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: {err}") from err


def as_plain(obj) -> dict:
    """Dataclass -> JSON-friendly dict (tuples become lists)."""
    def conv(v):
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v
    return {k: conv(v) for k, v in dataclasses.asdict(obj).items()}
