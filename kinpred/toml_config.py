"""Typed dataclasses from TOML tables: every key checked against the field's type, errors naming the key.

Shared by the run configuration (kinpred.training.config) and the dataset description
(kinpred.data.dataset).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, Literal

from kinpred.errors import KinpredError


def _type_name(hint) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def convert(value, hint, where: str, path: Path):
    """``value`` (from TOML) checked against the type ``hint``; ints are accepted for floats."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [h for h in typing.get_args(hint) if h is not type(None)]
        for option in options:
            try:
                return convert(value, option, where, path)
            except KinpredError:
                continue
        raise KinpredError(f"{where} must be {' or '.join(_type_name(o) for o in options)}, got {value!r}",
                           path=path)
    if origin is Literal:
        allowed = typing.get_args(hint)
        if value not in allowed:
            raise KinpredError(f"{where} must be one of {', '.join(map(repr, allowed))}, got {value!r}",
                               path=path)
        return value
    if origin in (tuple, list):
        args = typing.get_args(hint)
        item = args[0] if args else Any
        if not isinstance(value, (list, tuple)):
            raise KinpredError(f"{where} must be a list, got {value!r}", path=path)
        items = [convert(v, item, f"{where}[{i}]", path) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if hint is Any:
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise KinpredError(f"{where} must be a number, got {value!r}", path=path)
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise KinpredError(f"{where} must be an integer, got {value!r}", path=path)
        return value
    if hint in (bool, str):
        if not isinstance(value, hint):
            raise KinpredError(f"{where} must be {hint.__name__}, got {value!r}", path=path)
        return value
    raise KinpredError(f"{where}: unsupported config type {_type_name(hint)}", path=path)


def range_violation(ranges: dict, section: str, key: str, value) -> str | None:
    """What ``value`` of ``section.key`` must be where ``ranges`` ((section, key) -> (predicate, what the value
    must be)) holds a rule it breaks; None where it is in range or the key has no rule."""
    rule = ranges.get((section, key))
    return None if rule is None or rule[0](value) else rule[1]


def typed_dataclass(cls, values: dict, section: str, path: Path, ranges: dict | None = None):
    """An instance of the dataclass ``cls`` from a TOML table; unknown keys and bad types raise.

    ranges: (section, key) -> (predicate, what the value must be), checked after the type."""
    if not isinstance(values, dict):
        raise KinpredError(f"[{section}] must be a table", path=path)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    for key in values:
        if key not in names:
            raise KinpredError(f"unknown key {section}.{key} (known: {', '.join(sorted(names))})", path=path)
    kwargs = {}
    for key, value in values.items():
        converted = convert(value, hints[key], f"{section}.{key}", path)
        must = range_violation(ranges or {}, section, key, converted)
        if must is not None:
            raise KinpredError(f"{section}.{key} must be {must}, got {value!r}", path=path)
        kwargs[key] = converted
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as error:  # a dataclass's own __post_init__ validation
        raise KinpredError(f"[{section}]: {error}", path=path) from None
    except KinpredError as error:
        raise KinpredError(f"[{section}]: {error.message}", path=path) from None
