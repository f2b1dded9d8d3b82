"""Frozen-dataclass configuration: strict construction from mappings, TOML/JSON round trips.

A config class is a ``@dataclass(frozen=True)`` whose fields may carry range limits in their
metadata, made with :func:`param`::

    @dataclass(frozen=True)
    class EdgeConfig:
        threshold: float = param(40.0, "edge threshold (LSB)", ge=0, le=255)

:func:`from_mapping` rejects unknown keys and out-of-range or wrongly typed values with a
:class:`~focalnav.core.errors.ConfigError` that names the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from focalnav.core.errors import ConfigError

T = TypeVar("T")


def param(default: Any, doc: str = "", *, ge: float | None = None, le: float | None = None,
          gt: float | None = None, lt: float | None = None, choices: tuple | None = None) -> Any:
    """A dataclass field with documentation and range limits (checked by :func:`validate`)."""
    meta = {"doc": doc, "ge": ge, "le": le, "gt": gt, "lt": lt, "choices": choices}
    if isinstance(default, (list, dict, set)):
        raise TypeError("mutable defaults are not allowed in frozen configs; use a tuple")
    return dataclasses.field(default=default, metadata=meta)


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(name: str, value: Any, annotation: Any) -> Any:
    """Coerce ``value`` to ``annotation`` where that loses nothing; else raise ConfigError."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(name, value, arg)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{name}: invalid value {value!r}")
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(f"{name}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{name}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(f"{name}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if annotation is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{name}: expected true or false, got {value!r}")
    if annotation is int:
        if isinstance(value, bool):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
        raise ConfigError(f"{name}: expected an integer, got {value!r}")
    if annotation is float:
        if isinstance(value, bool):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        try:
            out = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{name}: expected a number, got {value!r}") from None
        if math.isnan(out):
            raise ConfigError(f"{name}: NaN is not allowed")
        return out
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    if dataclasses.is_dataclass(annotation) and isinstance(value, Mapping):
        return from_mapping(annotation, value, _prefix=f"{name}.")
    return value


def validate(config: Any, *, _prefix: str = "") -> None:
    """Check every field of ``config`` against the limits given with :func:`param`."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        meta = field.metadata
        name = _prefix + field.name
        if meta.get("choices") is not None and value not in meta["choices"]:
            raise ConfigError(f"{name}: {value!r} is not one of {list(meta['choices'])}")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if isinstance(value, float) and math.isnan(value):
                raise ConfigError(f"{name}: NaN is not allowed")
            for key, ok, word in (("ge", lambda v, b: v >= b, ">="), ("le", lambda v, b: v <= b, "<="),
                                  ("gt", lambda v, b: v > b, ">"), ("lt", lambda v, b: v < b, "<")):
                bound = meta.get(key)
                if bound is not None and not ok(value, bound):
                    raise ConfigError(f"{name}: {value!r} must be {word} {bound}")


def from_mapping(cls: type[T], data: Mapping[str, Any], *, _prefix: str = "") -> T:
    """Build config class ``cls`` from ``data``; unknown keys and bad values raise ConfigError."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{_prefix or cls.__name__}: expected a table of settings, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key {_prefix}{unknown[0]!s} for {cls.__name__}"
            f" (known: {', '.join(sorted(names))})")
    hints = _field_types(cls)
    kwargs = {k: _coerce(_prefix + k, v, hints[k]) for k, v in data.items()}
    config = cls(**kwargs)
    validate(config, _prefix=_prefix)
    return config


def replace(config: T, **changes: Any) -> T:
    """Like :func:`dataclasses.replace`, with the same checks as :func:`from_mapping`."""
    merged = {**to_mapping(config), **changes}
    return from_mapping(type(config), merged)


def to_mapping(config: Any) -> dict[str, Any]:
    """Plain dict of a config (nested configs become dicts, tuples become lists)."""
    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v
    return plain(config)


def describe(cls: type) -> list[tuple[str, Any, str]]:
    """(name, default, doc) of every field of config class ``cls``, for help texts."""
    return [(f.name, f.default, f.metadata.get("doc", "")) for f in dataclasses.fields(cls)]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        raise ConfigError("TOML cannot store None; leave the key out instead")
    raise ConfigError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(config: Any) -> str:
    """TOML text of a (possibly nested) config; :func:`loads_toml` reads it back."""
    flat, tables = [], []
    for key, value in to_mapping(config).items():
        if value is None:
            continue
        if isinstance(value, dict):
            body = "\n".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
            tables.append(f"[{key}]\n{body}\n")
        else:
            flat.append(f"{key} = {_toml_value(value)}")
    return "\n".join(flat) + ("\n\n" if flat and tables else "\n" if flat else "") + "\n".join(tables)


def loads_toml(cls: type[T], text: str) -> T:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {exc}") from None
    return from_mapping(cls, data)


def load(cls: type[T], path: str | Path) -> T:
    """Read a config from a ``.toml`` or ``.json`` file."""
    from focalnav.core.textio import read_text

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    text = read_text(path, what="config file")
    if path.suffix == ".json":
        try:
            return from_mapping(cls, json.loads(text))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"invalid JSON in {path}: {exc}") from None
    return loads_toml(cls, text)
