"""The tables of ``report.md``: the tracking table of every run label (with the runner's compute
timing), the experiment's scalar metrics, and each solver's and estimate's reliability."""

from __future__ import annotations

import json
import math
from typing import Any

from aerolearn.experiments import solver_stats
from aerolearn.experiments.base import ExperimentResult

#: metric keys shown in the report's main table
_TABLE = (
    ("euclidean_error_mean_m", "Euclidean [cm]", 100.0),
    ("path_error_mean_m", "path [cm]", 100.0),
    ("z_error_mean_m", "z [cm]", 100.0),
)


def _fmt(v: Any, scale: float = 1.0) -> str:
    if isinstance(v, dict) and "mean" in v:
        m, s = v.get("mean"), v.get("std")
        return "–" if m is None else f"{m * scale:.2f} ± {(s or 0) * scale:.2f}"
    if isinstance(v, int | float) and not isinstance(v, bool):
        return f"{v * scale:.2f}"
    return "–" if v is None else str(v)


def _is_tracking(runs: dict[str, dict[str, Any]]) -> bool:
    """A tracking experiment: every run has a Euclidean error, or raised (its row says error)."""
    flown = [r for r in runs.values() if _metric(r, "error") is None]
    return bool(flown) and all(_metric(r, "euclidean_error_mean_m") is not None for r in flown)


def _error_notes(runs: dict[str, dict[str, Any]]) -> list[str]:
    """A note per run label that raised (its metrics are missing)."""
    notes = []
    for label, run in runs.items():
        err = _metric(run, "error")
        if isinstance(err, dict):
            err = next((e for e in err.get("values") or [] if e), None)
        if err:
            notes.append(f"{label}: the run raised {err}; it has no metrics and no log.")
    return notes


def _metric(run: dict[str, Any], key: str) -> Any:
    if "metrics" in run:  # aggregated over repeats
        return run["metrics"].get(key)
    return run.get(key)


def _tracking_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    """The standard table of a tracking experiment: errors, exit status, solver statistics and
    the controller's computation timing (:func:`aerolearn.experiments.solver_stats.compute_summary`:
    the mode, the declared latency, the measured step time and the late commands per 1,000
    controller events)."""
    lines: list[str] = []
    head = [
        "run",
        *[h for _, h, _ in _TABLE],
        "exit",
        "solve median [ms]",
        "solve p99 [ms]",
        "failures",
        "compute",
        "declared [ms]",
        "step median [ms]",
        "step p99 [ms]",
        "step max [ms]",
        "late /1000",
    ]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, run in runs.items():
        row = [label, *[_fmt(_metric(run, k), s) for k, _, s in _TABLE]]
        status = _metric(run, "exit_status")
        err = _metric(run, "error")
        if isinstance(status, str) and isinstance(err, str):
            row.append(_cell(f"{status}: {err}"))
        else:
            row.append(
                status
                if isinstance(status, str)
                else json.dumps((status or {}).get("counts", status))
            )
        st = run.get("solve_time_ms") if "metrics" not in run else None
        if st:
            row += [f"{st['median']:.3f}", f"{st['p99']:.3f}"]
        elif "metrics" in run and run["metrics"].get("solve_time_ms.median"):
            row += [
                _fmt(run["metrics"]["solve_time_ms.median"]),
                _fmt(run["metrics"]["solve_time_ms.p99"]),
            ]
        else:
            row += ["–", "–"]
        fails = _metric(run, "solver_failures")
        row.append(str(fails) if isinstance(fails, int) else _fmt(fails))
        row += _compute_cells(run)
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    return lines


def _compute_cells(run: dict[str, Any]) -> list[str]:
    """The computation-timing cells of a run's row (plain, or aggregated over repeats)."""
    keys = ("declared_ms", "median_ms", "p99_ms", "max_ms", "late_per_1000")
    if "metrics" in run:
        m = run["metrics"]
        mode = m.get("compute.mode")
        if isinstance(mode, dict):
            mode = "/".join(sorted((mode.get("counts") or {}).keys())) or None
        return [str(mode or "–"), *[_fmt(m.get(f"compute.{k}")) for k in keys]]
    comp = run.get("compute")
    if not isinstance(comp, dict):
        return ["–"] * (len(keys) + 1)
    digits = {"median_ms": 3, "p99_ms": 3, "max_ms": 3}
    cells = [str(comp.get("mode") or "–")]
    for k in keys:
        v = comp.get(k)
        cells.append(f"{v:.{digits.get(k, 1)}f}" if isinstance(v, int | float) else "–")
    return cells


def _scalar_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    """A run-by-metric table of every scalar metric (experiments without tracking errors)."""
    keys: list[str] = []
    for run in runs.values():
        keys += [k for k, v in run.items() if isinstance(v, int | float) and k not in keys]
    if not keys:
        return ["(see metrics.json)", ""]
    lines = ["| run | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for label, run in runs.items():
        cells = [_fmt_scalar(run.get(k)) for k in keys]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _reliability(result: ExperimentResult) -> dict[str, Any]:
    """Per run label: its reliability figures (from the run's metrics, else from its log)."""
    out: dict[str, Any] = {}
    for label, run in result.runs.items():
        if "metrics" in run and any(k.startswith("reliability.") for k in run["metrics"]):
            out[label] = run  # aggregated over repeats: the notes take the worst repeat
        elif isinstance(run.get("reliability"), dict):
            out[label] = run["reliability"]
        elif label in result.logs:
            out[label] = solver_stats.reliability(result.logs[label])
    for label, lg in result.logs.items():
        if label not in out:
            out[label] = solver_stats.reliability(lg)
    return out


def _worst_at_bound(rel: Any) -> tuple[str, float] | None:
    flat = solver_stats.flat_reliability(rel)
    vals = [
        (k.split(".", 1)[1], v)
        for k, v in flat.items()
        if k.startswith("at_bound_fraction.") and isinstance(v, int | float)
    ]
    return max(vals, key=lambda kv: kv[1]) if vals else None


def _reliability_table(rel: dict[str, Any]) -> list[str]:
    """Run-by-run: the longest time an estimate sat at a bound, and each solver's health."""
    lines = [
        "| run | solver | fallbacks /1000 | failures /1000 | budget overruns /1000 | "
        "p99 solve / period |",
        "|---|---|---|---|---|---|",
    ]
    rows = 0
    for label, r in rel.items():
        flat = solver_stats.flat_reliability(r)
        for s in sorted({k.split(".")[1] for k in flat if k.startswith("solvers.")}):

            def g(key: str, s: str = s, flat: dict = flat) -> str:
                v = flat.get(f"solvers.{s}.{key}")
                return "–" if not isinstance(v, int | float) or math.isnan(v) else f"{v:.2f}"

            p99, per = g("solve_time_p99_ms"), g("period_ms")
            ratio = "–" if "–" in (p99, per) else f"{p99} / {per} ms"
            lines.append(
                f"| {label} | {s} | {g('fallbacks_per_1000')} | {g('failures_per_1000')} | "
                f"{g('budget_overruns_per_1000')} | {ratio} |"
            )
            rows += 1
    out = [*lines, ""] if rows else []
    worst = [(label, _worst_at_bound(r)) for label, r in rel.items()]
    at = [(label, w) for label, w in worst if w is not None]
    if at:
        out += ["| run | estimate longest at a bound | fraction of the flight |", "|---|---|---|"]
        out += [f"| {label} | {name} | {100 * v:.1f} % |" for label, (name, v) in at]
        out.append("")
    return out


def _cell(text: str) -> str:
    """A Markdown table cell: ``|`` (as in ``mean |z error|``) would end the cell."""
    return str(text).replace("|", "\\|")


def _fmt_scalar(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return "–" if v is None else str(v)
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"
