"""Headlines that say what they rest on: a headline flown again at the alternatives of a value.

Where an experiment's headline (e.g. SL-FLC's z improvement over FLC) depends on a value that the
thesis does not state (the ground-effect circle's speed, the body factor ``K_b``, the fans' drag
area), the experiment names that value (:class:`Assumption`: what was used, where it comes from,
which alternatives were considered) and :func:`sensitivity` flies the headline again at each
alternative, one value changed at a time, everything else (scenario, seed, labels) identical.
The result goes into ``extra["sensitivity"]`` of ``metrics.json``; :func:`table_lines` renders the
report's table. In ``--quick`` an experiment may fly fewer alternatives; the result then lists
what it skipped and the report says so.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Assumption:
    """A value a headline rests on that the thesis does not state.

    Attributes
    ----------
    key : short identifier (``metrics.json``)
    name : what it is, in words
    unit : its unit
    used : the value the experiment's headline was flown with
    source : where that value comes from
    alternatives : the other values considered
    """

    key: str
    name: str
    unit: str
    used: float
    source: str
    alternatives: tuple[float, ...]


def sensitivity(
    headline: str,
    used: Mapping[str, Any],
    assumptions: Sequence[Assumption],
    fly: Callable[[Assumption, float], Mapping[str, Any]],
    skipped: Mapping[str, str] | None = None,
    note: str | None = None,
) -> dict[str, Any]:
    """Fly the headline at every alternative of every assumption (one at a time).

    Parameters
    ----------
    headline : what the headline is, with its unit (e.g. ``"z tracking improvement, %"``)
    used : the headline's figures as flown (``{"headline": value, ...supporting figures}``)
    assumptions : the values it rests on
    fly : ``fly(assumption, value)`` flies the experiment with that one value changed and
        returns the same figures as ``used``
    skipped : assumption key -> why its alternatives were not flown (``--quick``)
    note : a sentence the report prints above the table (e.g. that ``--quick`` flew fewer)

    Returns
    -------
    dict
        ``headline``, ``used`` and, per assumption, ``key``, ``name``, ``unit``, ``used``,
        ``source``, ``alternatives`` (each ``{"value": v, **figures}``) and ``skipped`` (None or
        the reason); JSON-ready.
    """
    skipped = dict(skipped or {})
    out: dict[str, Any] = {
        "headline": headline,
        "used": dict(used),
        "assumptions": [],
        "note": note,
    }
    for a in assumptions:
        why = skipped.get(a.key)
        alts = [] if why else [{"value": v, **fly(a, v)} for v in a.alternatives]
        out["assumptions"].append(
            {
                "key": a.key,
                "name": a.name,
                "unit": a.unit,
                "used": a.used,
                "source": a.source,
                "alternatives": alts,
                "skipped": why,
                "considered": list(a.alternatives),
            }
        )
    return out


def _num(v: Any, fmt: str = ".1f") -> str:
    return "–" if not isinstance(v, int | float) or math.isnan(v) else format(v, fmt)


def table_lines(sens: Mapping[str, Any]) -> list[str]:
    """Markdown lines of a :func:`sensitivity` result: one row per value flown."""
    used = sens["used"].get("headline")
    lines = [f"**{sens['note']}**", ""] if sens.get("note") else []
    lines += [
        f"Headline: {sens['headline']}. Each row changes one value and flies the same scenario "
        "and seed again.",
        "",
        "| value | source | value flown | headline |",
        "|---|---|---|---|",
    ]
    for a in sens["assumptions"]:
        unit = f" {a['unit']}" if a["unit"] else ""
        lines.append(f"| {a['name']} | {a['source']} | {a['used']:g}{unit} (used) | {_num(used)} |")
        for alt in a["alternatives"]:
            lines.append(
                f"| {a['name']} | alternative | {alt['value']:g}{unit} | "
                f"{_num(alt.get('headline'))} |"
            )
        if a.get("skipped"):
            vals = ", ".join(f"{v:g}{unit}" for v in a["considered"])
            lines.append(f"| {a['name']} | alternative | {vals} | not flown: {a['skipped']} |")
    lines.append("")
    return lines


def notes(sens: Mapping[str, Any]) -> list[str]:
    """One plain sentence per assumption: the headline's range over the values flown."""
    out = []
    used = sens["used"].get("headline")
    for a in sens["assumptions"]:
        unit = f" {a['unit']}" if a["unit"] else ""
        if a.get("skipped"):
            out.append(
                f"The headline ({sens['headline']}) rests on the {a['name']} "
                f"({a['used']:g}{unit}, {a['source']}); its alternatives were not flown "
                f"({a['skipped']})."
            )
            continue
        alts = "; ".join(
            f"{_num(alt.get('headline'))} at {alt['value']:g}{unit}" for alt in a["alternatives"]
        )
        out.append(
            f"The headline ({sens['headline']}) rests on the {a['name']}: {_num(used)} at the "
            f"{a['used']:g}{unit} used ({a['source']}); {alts}."
        )
    return out
