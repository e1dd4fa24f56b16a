"""Building the simulator's parameter dataclasses from plain (Hydra) dicts, with clear errors.

Each module of ``src.sim.lgpr`` owns one dataclass of physical parameters whose defaults are
the values documented in ``configs/world/lgpr.yaml``; this helper fills one from a mapping.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def from_mapping(cls: type[T], values: Mapping[str, Any] | T | None, where: str) -> T:
    """Instantiate dataclass ``cls`` from ``values`` (a mapping, an instance or None).

    Unknown keys raise ValueError naming ``where`` and the accepted keys; lists become tuples so
    the result stays hashable and comparable.
    """
    if values is None:
        return cls()
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        raise TypeError(f"{where}: expected a mapping of parameters, got {type(values).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"{where}: unknown parameter(s) {unknown}; expected some of {sorted(names)}")
    clean = {k: (tuple(tuple(x) if isinstance(x, (list, tuple)) else x for x in v)
                 if isinstance(v, (list, tuple)) else v) for k, v in values.items()}
    return cls(**clean)


def as_plain(obj) -> dict:
    """Dataclass -> JSON-friendly dict (tuples become lists)."""
    def conv(v):
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v
    return {k: conv(v) for k, v in dataclasses.asdict(obj).items()}
