"""``aerolearn compare DIR1 DIR2 ...``: the metrics of finished runs side by side.

Each ``DIR`` is a run directory with a ``metrics.json`` as written by
:func:`aerolearn.experiments.report.write_report` (``runs``: run label -> metrics; with repeats,
label -> ``{"n_repeats", "metrics": {name: {"mean", "std", ...}}}``). Every run of every directory
becomes one column, named ``DIR/label``; every scalar metric one row (nested dicts are flattened
with dots; repeats show ``mean ± std``). The figure draws one bar chart per metric that at least
two columns have and that is not the same in all of them, with the repeats' standard deviation
as error bars. Below the table come the configuration keys whose values differ between the
directories (``config`` of ``metrics.json``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from aerolearn.atomic import write_text
from aerolearn.errors import ConfigError
from aerolearn.experiments.plots import save

#: at most this many metrics are drawn in the figure (the table has them all)
MAX_FIGURE_METRICS = 12


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not ({"mean", "std"} <= set(v)):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _value(v: Any) -> tuple[float, float] | None:
    """``(value, spread)`` of a scalar or an aggregated ``{"mean", "std"}`` metric, else None."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return (float(v), 0.0) if math.isfinite(float(v)) else None
    if isinstance(v, dict) and isinstance(v.get("mean"), int | float):
        return float(v["mean"]), float(v.get("std") or 0.0)
    return None


def config_differences(dirs: list[str | Path]) -> dict[str, list[Any]]:
    """Configuration keys (flattened with dots) whose values differ between the runs of ``dirs``.

    Reads each ``metrics.json``'s ``config``; a key missing from a run shows as None.
    """
    flat = []
    for d in dirs:
        doc = json.loads((Path(d) / "metrics.json").read_text())
        cfg = doc.get("config") or {}
        flat.append(_flatten(cfg) if isinstance(cfg, dict) else {})
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    return {
        k: [f.get(k) for f in flat] for k in keys if len({json.dumps(f.get(k)) for f in flat}) > 1
    }


def load_runs(dirs: list[str | Path]) -> dict[str, dict[str, tuple[float, float]]]:
    """Column name ``DIR/label`` -> metric -> ``(value, spread)`` of the runs in ``dirs``.

    Raises :class:`~aerolearn.errors.ConfigError` naming a directory without a readable
    ``metrics.json``.
    """
    if not dirs:
        raise ConfigError("compare: give at least one run directory")
    cols: dict[str, dict[str, tuple[float, float]]] = {}
    for d in dirs:
        p = Path(d) / "metrics.json"
        if not p.is_file():
            raise ConfigError(f"compare: {d} has no metrics.json (not a finished run?)")
        try:
            doc = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"compare: {p} is not valid JSON: {exc}") from None
        runs = doc.get("runs")
        if not isinstance(runs, dict) or not runs:
            raise ConfigError(f"compare: {p} has no runs")
        name = Path(d).resolve().name
        for label, run in runs.items():
            metrics = run.get("metrics", run) if isinstance(run, dict) else {}
            vals = {k: _value(v) for k, v in _flatten(metrics).items()}
            col = f"{name}/{label}"
            i = 2
            while col in cols:  # two directories of the same name
                col, i = f"{name}({i})/{label}", i + 1
            cols[col] = {k: v for k, v in vals.items() if v is not None}
    return cols


def _fmt(v: tuple[float, float] | None) -> str:
    if v is None:
        return "–"
    m, s = v
    return f"{m:.4g} ± {s:.2g}" if s else f"{m:.4g}"


def table(cols: dict[str, dict[str, tuple[float, float]]]) -> str:
    """A Markdown table: one row per metric, one column per run (``–`` where a run lacks it)."""
    keys: list[str] = []
    for c in cols.values():
        keys += [k for k in c if k not in keys]
    names = list(cols)
    lines = ["| metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(_fmt(cols[n].get(k)) for n in names) + " |")
    return "\n".join(lines) + "\n"


def figure(cols: dict[str, dict[str, tuple[float, float]]]):
    """Bar charts of the metrics at least two runs share and that differ (all, for a single run).

    At most :data:`MAX_FIGURE_METRICS`, in table order; None when no metric qualifies.
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = list(cols)
    keys: list[str] = []
    for c in cols.values():
        keys += [k for k in c if k not in keys]
    need = min(2, len(names))
    keys = [k for k in keys if sum(k in cols[n] for n in names) >= need]
    if len(names) > 1:  # a metric equal in every run says nothing in a comparison
        keys = [k for k in keys if len({cols[n][k] for n in names if k in cols[n]}) > 1]
    keys = keys[:MAX_FIGURE_METRICS]
    if not keys:
        return None
    ncol = 3 if len(keys) > 4 else min(2, len(keys))
    nrow = math.ceil(len(keys) / ncol)
    fig = Figure(figsize=(4.0 * ncol, 2.8 * nrow + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    x = np.arange(len(names))
    for ax, k in zip(axes, keys, strict=False):
        v = [cols[n].get(k, (np.nan, 0.0)) for n in names]
        ax.bar(x, [a for a, _ in v], yerr=[b for _, b in v], color=[f"C{i % 10}" for i in x])
        ax.set_title(k, fontsize="small")
        ax.set_xticks(x, [str(i + 1) for i in x])
        ax.grid(True, axis="y", alpha=0.3)
    for ax in axes[len(keys) :]:
        ax.set_visible(False)
    legend = "; ".join(f"{i + 1}: {n}" for i, n in enumerate(names))
    fig.suptitle(f"Runs compared — {legend}", fontsize="small")
    return fig


def compare(dirs: list[str | Path], out: str | Path | None = None) -> tuple[str, Path | None]:
    """Compare the runs of ``dirs``; write ``compare.md`` and ``compare.png`` into ``out``.

    Returns the Markdown table and the figure's path (None when ``out`` is None or nothing is
    shared). Without ``out`` nothing is written.
    """
    cols = load_runs(list(dirs))
    text = table(cols)
    diff = config_differences(list(dirs))
    if len(dirs) > 1:
        names = [Path(d).resolve().name for d in dirs]
        if diff:
            text += "\nConfiguration differences:\n\n| key | " + " | ".join(names) + " |\n"
            text += "|---|" + "---|" * len(names) + "\n"
            for k, vals in diff.items():
                cells = ["–" if v is None else json.dumps(v) for v in vals]
                text += f"| {k} | " + " | ".join(cells) + " |\n"
        else:
            text += "\nThe runs' configurations are identical.\n"
    if out is None:
        return text, None
    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    write_text(o / "compare.md", "# Runs compared\n\n" + text)
    fig = figure(cols)
    if fig is None:
        return text, None

    return text, save(fig, o / "compare.png")
