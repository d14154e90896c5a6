"""TOML of a configuration with each field's meaning and unit as comments (``aerolearn show``).

The comments come from the numpy-style ``Attributes`` section of each configuration dataclass's
docstring (``name : meaning, unit``; ``a, b : ...`` documents several fields at once). A
12-entry ``noise_std`` (one value per state) is written one entry per line, each labelled with its
state and unit. The text parses back (``tomllib``) to the same mapping as
:func:`aerolearn.config.to_mapping`.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import re
from collections.abc import Mapping
from typing import Any

import tomli_w

from aerolearn.config import to_mapping

#: the 12 states with their units, in the order of ``noise_std``
STATE_LABELS = (
    "x [m]",
    "y [m]",
    "z [m]",
    "u [m/s]",
    "v [m/s]",
    "w [m/s]",
    "phi [rad]",
    "theta [rad]",
    "psi [rad]",
    "p [rad/s]",
    "q [rad/s]",
    "r [rad/s]",
)

_ENTRY = re.compile(r"^([A-Za-z_][\w]*(?:\s*,\s*[A-Za-z_][\w]*)*)\s+:\s*(.*)$")


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> description from the ``Attributes`` section of ``cls``'s docstring."""
    doc = inspect.getdoc(cls) or ""
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes")
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    current: list[str] = []
    for ln in lines[start + 2 :]:
        if not ln.strip():
            break
        if ln.startswith(" ") and current:
            for name in current:
                out[name] += " " + ln.strip()
            continue
        current = []
        for part in re.split(r";\s+(?=[A-Za-z_][\w, ]*\s:\s)", ln.strip()):
            m = _ENTRY.match(part)
            if not m:
                continue
            names = [n.strip() for n in m.group(1).split(",")]
            desc = m.group(2).strip()
            parts = [x.strip() for x in desc.split(",")]
            for i, name in enumerate(names):
                # "radius, speed, z : circle, m, m/s, m" -> "circle, m/s" for speed
                if len(names) > 1 and len(parts) == len(names) + 1:
                    out[name] = f"{parts[0]}, {parts[i + 1]}"
                else:
                    out[name] = desc
            current += names
    return out


def _value(v: Any) -> str:
    return tomli_w.dumps({"k": v}).split("=", 1)[1].strip()


def _is_table(v: Any) -> bool:
    return (dataclasses.is_dataclass(v) and not isinstance(v, type)) or isinstance(v, Mapping)


def _emit(obj: Any, path: str, out: list[str]) -> None:
    docs = field_docs(type(obj)) if dataclasses.is_dataclass(obj) else {}
    if dataclasses.is_dataclass(obj):
        items = [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init]
    else:
        items = [(str(k), v) for k, v in obj.items()]
    tables = []
    for name, v in items:
        if _is_table(v):
            tables.append((name, v))
            continue
        doc = docs.get(name)
        if v is None:
            out.append(f"# {name}: {doc + ' ' if doc else ''}(not set)")
            continue
        data = to_mapping(v)
        if doc:
            out.append(f"# {doc}")
        if name.endswith("noise_std") and isinstance(data, list) and len(data) == 12:
            out.append(f"{name} = [")
            out += [f"  {_value(x)},  # {lab}" for x, lab in zip(data, STATE_LABELS, strict=True)]
            out.append("]")
        elif isinstance(data, list) and not any(isinstance(x, dict) for x in data):
            out.append(f"{name} = [" + ", ".join(_value(x) for x in data) + "]")
        else:
            out.append(tomli_w.dumps({name: data}).rstrip("\n"))
    for name, v in tables:
        sub = f"{path}.{name}" if path else name
        out.append("")
        doc = docs.get(name)
        if doc:
            out.append(f"# {doc}")
        out.append(f"[{sub}]")
        _emit(v, sub, out)


def dumps_commented(obj: Any) -> str:
    """TOML text of the dataclass ``obj`` with each field's meaning and unit as a comment."""
    out: list[str] = []
    head = (inspect.getdoc(type(obj)) or "").splitlines()
    if head and not isinstance(obj, enum.Enum):
        out.append(f"# {type(obj).__name__}: {head[0]}")
    _emit(obj, "", out)
    return "\n".join(out).strip("\n") + "\n"
