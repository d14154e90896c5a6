"""Frozen-dataclass configurations loaded from TOML, with strict validation.

Every configuration of aerolearn is a frozen dataclass. :func:`from_mapping` builds one from a
(possibly nested) mapping such as a parsed TOML table: unknown keys raise a :class:`ConfigError`
that names them, enums are parsed from their values, tuples from lists, nested dataclasses
recursively. :func:`to_mapping` is the inverse (used by ``aerolearn show``), and
:func:`merge` overlays a partial mapping on a complete one (used by ``--config``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import tomli_w

from aerolearn.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")  # from_mapping builds dataclasses only
E = TypeVar("E", bound=enum.Enum)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{where}: {value!r} matches none of {tp}: {'; '.join(errors)}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table for {tp.__name__}, got {value!r}")
        return from_mapping(tp, value, where=where)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return as_enum(tp, value, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if args and len(args) != len(value):
            raise ConfigError(f"{where}: expected {len(args)} entries, got {len(value)}")
        return tuple(
            _convert(v, a, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any], where: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``, rejecting unknown keys by name.

    Fields missing from ``data`` take their defaults; a missing field without default is an error.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where or cls.__name__}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    prefix = f"{where}." if where else ""
    if unknown:
        names = ", ".join(prefix + k for k in unknown)
        raise ConfigError(
            f"unknown key(s) {names} for {cls.__name__}; allowed: {', '.join(fields)}"
        )
    kwargs = {k: _convert(v, hints[k], prefix + k) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None


def to_mapping(obj: Any) -> Any:
    """Turn a dataclass (recursively) into plain TOML-serialisable data."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            if not f.init:
                continue
            v = to_mapping(getattr(obj, f.name))
            if v is not None:
                out[f.name] = v
        return out
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple | list):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_mapping(v) for k, v in obj.items()}
    return obj


def merge(base: Mapping[str, Any], override: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Overlay ``override`` on ``base`` (nested tables merge; other values replace).

    Keys absent from ``base`` are kept (a field whose default is None has no TOML value);
    :func:`from_mapping` then rejects the ones that are not fields, naming them.
    """
    out = dict(base)
    for k, v in override.items():
        path = f"{where}.{k}" if where else k
        if isinstance(v, Mapping) and isinstance(base.get(k), Mapping):
            out[k] = merge(base[k], v, path)
        else:
            out[k] = v
    return out


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error becomes a :class:`ConfigError` naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {p} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{p}: not UTF-8 text, as TOML must be ({exc.reason} at byte {exc.start})"
        ) from None
    except OSError as exc:
        raise ConfigError(f"config file {p} cannot be read: {exc.strerror or exc}") from None


def dumps_toml(obj: Any) -> str:
    """Serialise a dataclass or mapping as TOML text."""
    return tomli_w.dumps(to_mapping(obj))


def as_enum(cls: type[E], value: Any, field: str) -> E:
    """``value`` (a member or its value) as a member of the enum ``cls``; anything else raises a
    :class:`ConfigError` naming ``field`` and the allowed values."""
    if isinstance(value, cls):
        return value
    try:
        return cls(value)
    except ValueError:
        allowed = ", ".join(repr(m.value) for m in cls)
        raise ConfigError(f"{field}: {value!r} is not one of {allowed}") from None


def require(cond: bool, field: str, message: str) -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``cond`` holds."""
    if not cond:
        raise ConfigError(f"{field}: {message}")


def _numbers(value: Any) -> list[float] | None:
    """``value`` as a flat list of floats (a number or a sequence of numbers), else None."""
    items = value if isinstance(value, list | tuple) else [value]
    out = []
    for v in items:
        if isinstance(v, bool | np.bool_) or not isinstance(
            v, int | float | np.integer | np.floating
        ):
            return None
        out.append(float(v))
    return out


def require_finite(value: Any, field: str, message: str = "must be finite") -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` (a number or a sequence of
    numbers) is numeric and free of NaN and infinity.

    Unlike a comparison such as ``min(w) >= 0``, which NaN passes when it is not the first
    element, this sees every element.
    """
    nums = _numbers(value)
    if nums is None:
        raise ConfigError(f"{field}: expected numbers, got {value!r}")
    if not all(math.isfinite(v) for v in nums):
        raise ConfigError(f"{field}: {message}, got {value!r}")


def require_number(value: Any, field: str) -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` is one finite real number
    (not a bool, not a sequence)."""
    if isinstance(value, list | tuple) or _numbers(value) is None:
        raise ConfigError(f"{field}: expected a number, got {value!r}")
    require_finite(value, field)


def require_vector(value: Any, n: int | None, field: str) -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` is a list or tuple of finite
    numbers (or a 1-D array), of length ``n`` when given."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, list | tuple) or _numbers(value) is None:
        raise ConfigError(f"{field}: expected a list of numbers, got {value!r}")
    if n is not None and len(value) != n:
        raise ConfigError(f"{field}: expected {n} values, got {len(value)}")
    require_finite(value, field)


def require_positive(value: Any, field: str, unit: str = "") -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` is one finite number > 0
    (in ``unit``, shown in the message)."""
    require_number(value, field)
    require(value > 0, field, f"must be positive{f' ({unit})' if unit else ''}")


def require_int(value: Any, field: str, minimum: int | None = None) -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` is an integer (not a bool,
    not ``2.5``; an integral float such as ``3.0`` is refused too) and, if given, ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigError(f"{field}: expected an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{field}: must be >= {minimum}, got {value!r}")


def require_weights(value: Any, n: int, field: str) -> None:
    """Raise a :class:`ConfigError` naming ``field`` unless ``value`` is a list or tuple of ``n``
    finite non-negative numbers, or a 1-D array of them (a cost's weights)."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, list | tuple) or _numbers(value) is None or len(value) != n:
        raise ConfigError(f"{field}: needs {n} non-negative weights, got {value!r}")
    require_finite(value, field, "weights must be finite")
    require(all(v >= 0 for v in value), field, f"{n} weights must be >= 0, got {value!r}")
