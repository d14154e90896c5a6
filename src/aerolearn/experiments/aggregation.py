"""Repeats combined: every metric of several runs (scalars, lists, tables, strings) aggregated into
``values``, ``mean`` and ``std`` (or ``counts``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.experiments.windows import _f


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _flatten_records(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """:func:`_flatten`, and a list of tables (``mass_check_3s_after_drops``: one table per
    check) becomes one entry per index and field, ``key.0.rel_error``, ``key.1.rel_error``..."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten_records(v, key + "."))
        elif isinstance(v, list | tuple) and v and all(isinstance(x, Mapping) for x in v):
            for i, x in enumerate(v):
                out.update(_flatten_records(x, f"{key}.{i}."))
        else:
            out[key] = v
    return out


def _aggregate_values(vals: list[Any]) -> dict[str, Any]:
    """One metric over the repeats (None where a repeat lacks it): see :func:`aggregate`."""
    present = [v for v in vals if v is not None]
    if not present:
        return {"values": vals, "mean": None, "std": None}
    if all(_is_num(v) for v in present):
        arr = np.asarray(present, dtype=float)
        return {
            "values": [
                None if v is None else (int(v) if isinstance(v, int | np.integer) else float(v))
                for v in vals
            ],
            "mean": _f(np.mean(arr)),
            "std": _f(np.std(arr, ddof=1)) if arr.size > 1 else 0.0,
        }
    if all(isinstance(v, list | tuple) and all(_is_num(x) for x in v) for v in present):
        values = [None if v is None else [float(x) for x in v] for v in vals]
        if len({len(v) for v in present}) == 1:
            arr = np.asarray(present, dtype=float)
            std = np.std(arr, axis=0, ddof=1) if len(arr) > 1 else np.zeros(arr.shape[1:])
            return {
                "values": values,
                "mean": [float(x) for x in np.mean(arr, axis=0)],
                "std": [float(x) for x in std],
            }
        # lists of different lengths (a repeat that ended early): no element-wise statistics
        return {"values": values, "mean": None, "std": None}
    if all(isinstance(v, str | bool) for v in present):
        counts: dict[str, int] = {}
        for v in vals:
            counts[str(v)] = counts.get(str(v), 0) + 1
        return {"values": vals, "counts": counts}
    # anything else (mixed kinds, lists of strings): kept per repeat, never dropped
    return {"values": vals}


def aggregate(summaries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Combine the metrics rows of repeated runs
    (:meth:`~aerolearn.experiments.metrics.RunSummary.to_json`).

    Nested dicts are flattened with dots (``constraint_violations.count``,
    ``solve_time_ms.p99``, ``estimation.m.mae``), and so are lists of dicts, by index
    (``mass_check_3s_after_drops.0.rel_error``). For each numeric metric: ``values`` (per repeat,
    None where a repeat lacks it), ``mean`` and ``std`` over the repeats that have it (sample
    standard deviation, ddof = 1; 0.0 for a single value; None if no repeat has it). List metrics
    (``abs_error_mean_m``) get element-wise mean and std (None when the repeats' lists differ in
    length). String and bool metrics (``exit_status``) get ``counts``. Any other kind keeps its
    per-repeat ``values``. A NaN value (a diverged repeat) propagates into the mean and std.

    Returns
    -------
    dict
        ``{"n_repeats": int, "metrics": {name: {...}}}``
    """
    if isinstance(summaries, Mapping) or not isinstance(summaries, Sequence):
        raise ConfigError("summaries: expected a list of summary dicts")
    flat = [_flatten_records(s) for s in summaries]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    metrics = {k: _aggregate_values([f.get(k) for f in flat]) for k in keys if k != "window"}
    return {"n_repeats": len(flat), "metrics": metrics}
