"""What a report must not hide about its solvers: each solver's solve times, failures, fallbacks
and step times against its period, the runner's compute timing, and the machine's load; as
numbers (:func:`reliability`) and plain sentences (:func:`reliability_notes`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from aerolearn.experiments.aggregation import _flatten, _is_num
from aerolearn.experiments.estimation_stats import _estimate_names, estimate_at_bound_fraction
from aerolearn.experiments.windows import _OK_CODES, AT_BOUND_WARN, Window, _f, _select
from aerolearn.log import Log


def solve_time_ms(log: Log, window: Window = None) -> dict[str, float] | None:
    """Median, 99th percentile and maximum of ``ctrl/solve_time_ms`` (ms); None if not logged.

    Non-finite entries (steps without a solve) are ignored.
    """
    if "solve_time_ms" not in log.ctrl:
        return None
    x = np.asarray(_select(log, window).ctrl["solve_time_ms"], dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    return {
        "median": _f(np.median(x)),
        "p99": _f(np.percentile(x, 99.0)),
        "max": _f(np.max(x)),
    }


def _ran(log: Log) -> np.ndarray:
    """Rows at which the controller ran a step (not skipped while it was busy, see
    :mod:`aerolearn.sim.runner`): a skipped row's controller info is NaN, no failure."""
    skipped = log.ctrl.get("compute_skipped")
    if skipped is None:
        return np.ones(len(log), dtype=bool)
    return ~(np.asarray(skipped, dtype=float) > 0.5)


def solver_failures(log: Log, window: Window = None) -> int | None:
    """Number of steps with ``ctrl/status != 0`` (NaN counts as a failure); None if not logged.

    Rows at which the controller did not run (busy with an earlier step) are not steps."""
    if "status" not in log.ctrl:
        return None
    sub = _select(log, window)
    s = np.asarray(sub.ctrl["status"], dtype=float)[_ran(sub)]
    return int(np.sum(~(s == 0)))


def compute_summary(log: Log, window: Window = None) -> dict[str, Any] | None:
    """How long the controller's steps took and how late their commands applied.

    Returns
    -------
    dict or None (a log without the runner's timing columns)
        ``mode`` (``declared``/``realtime``, :class:`~aerolearn.interfaces.ComputeTiming`),
        ``declared_ms`` (the declared latency, ms), ``median_ms``, ``p99_ms``, ``max_ms``
        (measured wall time of ``controller.step`` less its off-loop wait, ms; None where no
        step was timed), ``late_per_1000`` (per 1,000 controller events: steps whose command
        applied more than one controller period after their measurement, plus events skipped
        because the controller was still busy), ``skipped_events``, ``period_ms`` (one
        controller period, ms).
    """
    if "compute_latency_ms" not in log.ctrl:
        return None
    sub = _select(log, window)
    meta = log.meta.get("compute") or {}
    rate = log.meta.get("controller_rate_hz")
    period = meta.get("period_ms", 1e3 / float(rate) if rate else math.nan)
    ms = np.asarray(sub.ctrl.get("compute_ms", np.full(len(sub), np.nan)), dtype=float)
    ms = ms[np.isfinite(ms)]
    lat = np.asarray(sub.ctrl["compute_latency_ms"], dtype=float)
    skipped = int(np.sum(~_ran(sub)))
    late = int(np.sum(lat[np.isfinite(lat)] > period + 1e-9)) + skipped
    return {
        "mode": meta.get("mode"),
        "declared_ms": meta.get("declared_ms"),
        "median_ms": _f(np.median(ms)) if ms.size else None,
        "p99_ms": _f(np.percentile(ms, 99.0)) if ms.size else None,
        "max_ms": _f(np.max(ms)) if ms.size else None,
        "late_per_1000": _per_1000(late, len(sub)),
        "skipped_events": skipped,
        "period_ms": _f(period),
    }


# ----------------------------------------------------------------------------------- reliability
def _solver_columns(log: Log) -> dict[str, tuple[Mapping[str, np.ndarray], str, float | None]]:
    """Solver name -> (columns, key prefix, period in ms) for every solver the log shows.

    ``controller`` and ``estimator`` read the unprefixed ``status``/``fallback``/``solve_time_ms``
    columns of ``ctrl``/``est``; a prefixed column (``h_status``, ``l_solve_time_ms``: the cascade's
    two NMPCs) is a sub-solver ``controller:h``.
    """
    rate_c = log.meta.get("controller_rate_hz")
    rate_e = log.meta.get("estimator_rate_hz")
    out: dict[str, tuple[Mapping[str, np.ndarray], str, float | None]] = {}
    for src, cols, rate in (("controller", log.ctrl, rate_c), ("estimator", log.est, rate_e)):
        period = 1e3 / float(rate) if rate else None
        prefixes = {""}
        for k in cols:
            for suffix in ("_status", "_solve_time_ms", "_fallback"):
                if k.endswith(suffix) and k != suffix[1:]:
                    prefixes.add(k[: -len(suffix)] + "_")
        for pre in sorted(prefixes):
            if any(pre + key in cols for key in ("status", "fallback", "solve_time_ms")):
                name = src if not pre else f"{src}:{pre[:-1]}"
                out[name] = (cols, pre, period)
    return out


def _per_1000(count: int, steps: int) -> float:
    return 1000.0 * count / steps if steps else math.nan


def solver_reliability(log: Log, window: Window = None) -> dict[str, dict[str, Any]]:
    """Per solver: fallbacks, failures and solve time against its period.

    A step is a log row (the controller's rate). The estimator's columns hold its latest update
    sampled at that rate, so its counts are per 1,000 *logged* steps and rows before its first
    update are not counted. A failure is a ``status`` whose solution may not be applied (neither
    success nor an iteration limit; NaN counts); a fallback is a step with ``fallback = 1``.

    Returns
    -------
    dict
        solver name (``controller``, ``controller:h``, ``estimator``, ...) -> ``steps``,
        ``failures``, ``failures_per_1000``, ``fallbacks``, ``fallbacks_per_1000`` (None where
        not logged), ``solve_time_p99_ms``, ``period_ms`` (one control or estimator period),
        ``resets`` and ``rejected_fraction`` where the estimator gates its samples,
        ``solve_time_p99_over_period`` and ``solve_time_overruns`` (steps slower than the period) where timed;
        ``budget_overruns`` and ``budget_overruns_per_1000`` where the solver has a time budget
        (``overrun`` column: a solve over its budget, whose fallback command was delivered; each
        is also a fallback).
    """
    sub = _select(log, window)
    out: dict[str, dict[str, Any]] = {}
    for name, (_, pre, period) in _solver_columns(sub).items():
        cols = sub.ctrl if name.startswith("controller") else sub.est
        rows = _ran(sub) if name.startswith("controller") else np.ones(len(sub), dtype=bool)
        if name.startswith("estimator") and cols:
            seen = np.zeros(len(sub), dtype=bool)
            for v in cols.values():
                seen |= np.isfinite(np.asarray(v, dtype=float))
            rows = np.cumsum(seen) > 0
        steps = int(np.sum(rows))
        rec: dict[str, Any] = {"steps": steps, "period_ms": period}
        if pre + "status" in cols:
            st = np.asarray(cols[pre + "status"], dtype=float)[rows]
            fails = int(np.sum(~np.isin(st, _OK_CODES)))
            rec |= {"failures": fails, "failures_per_1000": _per_1000(fails, steps)}
        else:
            rec |= {"failures": None, "failures_per_1000": None}
        if pre + "fallback" in cols:
            fb = np.asarray(cols[pre + "fallback"], dtype=float)[rows]
            n_fb = int(np.sum(fb > 0.5))
            rec |= {"fallbacks": n_fb, "fallbacks_per_1000": _per_1000(n_fb, steps)}
        else:
            rec |= {"fallbacks": None, "fallbacks_per_1000": None}
        if pre + "overrun" in cols:  # a solve over its time budget: the fallback was delivered
            ov = np.asarray(cols[pre + "overrun"], dtype=float)[rows]
            n_ov = int(np.sum(ov > 0.5))
            rec |= {"budget_overruns": n_ov, "budget_overruns_per_1000": _per_1000(n_ov, steps)}
        if pre + "resets" in cols:  # estimator gating (a cumulative count)
            r = np.asarray(cols[pre + "resets"], dtype=float)[rows]
            rec["resets"] = int(np.nanmax(r)) if np.any(np.isfinite(r)) else 0
        if pre + "rejected" in cols:
            rj = np.asarray(cols[pre + "rejected"], dtype=float)[rows]
            rec["rejected_fraction"] = _f(np.mean(rj > 0.5)) if steps else math.nan
        if pre + "solve_time_ms" in cols:
            tm = np.asarray(cols[pre + "solve_time_ms"], dtype=float)[rows]
            tm = tm[np.isfinite(tm)]
            p99 = _f(np.percentile(tm, 99.0)) if tm.size else math.nan
            rec["solve_time_p99_ms"] = p99
            rec["solve_time_p99_over_period"] = p99 / period if period else None
            rec["solve_time_overruns"] = int(np.sum(tm > period)) if period else None
        out[name] = rec
    return out


def reliability(log: Log, window: Window = None) -> dict[str, Any]:
    """What a report must show of one run: saturation of estimates and solver health.

    Returns
    -------
    dict
        ``at_bound_fraction``: per estimated parameter, the fraction of the (finite) samples at a
        bound (see :func:`~aerolearn.experiments.estimation_stats.estimate_at_bound_fraction`;
        None when the log records no bounds for it);
        ``solvers``: :func:`solver_reliability`.
    """
    return {
        "at_bound_fraction": {
            name: estimate_at_bound_fraction(log, name, window) for name in _estimate_names(log)
        },
        "solvers": solver_reliability(log, window),
    }


def flat_reliability(rel: Mapping[str, Any]) -> dict[str, Any]:
    """Flatten a :func:`reliability` dict, or the ``reliability.*`` metrics of
    :func:`~aerolearn.experiments.aggregation.aggregate`
    (worst repeat: the largest value), into ``{dotted key: value}``."""
    if "metrics" in rel:  # aggregated over repeats
        flat: dict[str, Any] = {}
        for k, v in rel["metrics"].items():
            if not k.startswith("reliability.") or not isinstance(v, Mapping):
                continue
            vals = [x for x in v.get("values", []) if _is_num(x) and not math.isnan(x)]
            flat[k[len("reliability.") :]] = max(vals) if vals else None
        return flat
    return _flatten(rel)


def reliability_notes(
    label: str, rel: Mapping[str, Any], at_bound_warn: float = AT_BOUND_WARN
) -> list[str]:
    """Plain sentences for a report: each estimate at a bound for more than ``at_bound_warn`` of
    the flight, each solver that fell back or failed, and each p99 solve time above its period.

    ``rel`` is a :func:`reliability` dict, or an aggregated run of
    :func:`~aerolearn.experiments.aggregation.aggregate` (then each
    figure is its worst repeat's).
    """
    flat = flat_reliability(rel)
    notes: list[str] = []
    for k, v in flat.items():
        if k.startswith("at_bound_fraction.") and _is_num(v) and v > at_bound_warn:
            notes.append(
                f"{label}: the estimate of {k.split('.', 1)[1]} sat at a bound for "
                f"{100 * v:.1f} % of the flight (warning above {100 * at_bound_warn:g} %): the "
                "bounds did not cover what the flight needed, so the estimate and the control "
                "that used it are not to be trusted there."
            )
    solvers = sorted({k.split(".")[1] for k in flat if k.startswith("solvers.")})
    for s in solvers:

        def g(key: str, s: str = s) -> Any:
            return flat.get(f"solvers.{s}.{key}")

        fb, fails = g("fallbacks"), g("failures")
        if _is_num(fb) and fb > 0:
            notes.append(
                f"{label}: the {s} fell back {int(fb)} times "
                f"({g('fallbacks_per_1000'):.1f} per 1,000 steps) instead of applying its solution."
            )
        if _is_num(fails) and fails > 0:
            notes.append(
                f"{label}: the {s}'s solver failed on {int(fails)} steps "
                f"({g('failures_per_1000'):.1f} per 1,000 steps)."
            )
        ov = g("budget_overruns")
        if _is_num(ov) and ov > 0:
            notes.append(
                f"{label}: the {s} overran its solve-time budget on {int(ov)} steps "
                f"({g('budget_overruns_per_1000'):.1f} per 1,000 steps); each time the fallback "
                "command was delivered instead of the late solution."
            )
        resets, rej = g("resets"), g("rejected_fraction")
        if _is_num(resets) and resets > 0:
            notes.append(
                f"{label}: the {s} reset {int(resets)} times (outliers in a row or a stale "
                "window); the controller flew its nominal parameters until the window refilled."
            )
        if _is_num(rej) and rej > 0:
            notes.append(
                f"{label}: {100 * rej:.1f} % of the logged {s} samples were rejected as outliers."
            )
        p99, per = g("solve_time_p99_ms"), g("period_ms")
        if _is_num(p99) and _is_num(per) and p99 > per:
            notes.append(
                f"{label}: the {s}'s p99 solve time {p99:.2f} ms exceeds its period "
                f"{per:.2f} ms ({int(g('solve_time_overruns') or 0)} steps overran): in real time it would "
                "miss its deadline."
            )
    return notes


#: CPU share of the flying thread below which a wall-clock overrun is put down to the machine
LOADED_CPU_SHARE = 0.8


def machine_load_note(label: str, meta: dict[str, Any]) -> str | None:
    """Whether ``label``'s wall-clock overruns were the machine's load, from ``meta["machine"]``.

    The runner records the share of the flight's wall time that the flying thread had a CPU
    (``cpu_share``), the machine's 1-minute load average at the start and end and the number of
    CPUs. A share below :data:`LOADED_CPU_SHARE` means the thread waited for a core that other
    processes held: the overruns are (at least partly) the machine's load, and the same flight on
    an idle machine would overrun less. None where the log has no such record.
    """
    m = meta.get("machine") or {}
    if not _is_num(m.get("cpu_share")):
        return None
    share = float(m["cpu_share"])
    loads = [v for v in m.get("load_average") or [] if _is_num(v)]
    cpus = m.get("cpus")
    load = (
        f"load average {max(loads):.1f} on {cpus} CPUs"
        if loads and cpus
        else "no load average recorded"
    )
    if share < LOADED_CPU_SHARE:
        return (
            f"{label}: the machine was loaded during this run ({load}): the flying thread had a "
            f"CPU for {100 * share:.0f} % of the wall time, so part of the wall-clock overruns is "
            "the machine's load, not the solver's own time; rerun on an idle machine to time it."
        )
    return (
        f"{label}: the flying thread had a CPU for {100 * share:.0f} % of the wall time ({load}): "
        "the wall-clock overruns are the solver's own time, not the machine's load."
    )
