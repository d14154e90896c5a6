"""Standard figures of a run or a comparison of runs, drawn from logs only.

Each function takes ``logs: Mapping[str, Log]`` (run label -> log, e.g. ``{"nmpc": a,
"nmpc-nmhe": b}``) and returns a :class:`matplotlib.figure.Figure` rendered with the Agg canvas. No
figure is ever shown and pyplot is not used, so nothing accumulates in pyplot's figure manager;
:func:`save` writes a PNG. Each label keeps its colour (``C0``, ``C1``, ...) across figures; the
reference is drawn dashed black.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from aerolearn.atomic import atomic_open
from aerolearn.errors import ConfigError
from aerolearn.experiments.metrics import euclidean_error
from aerolearn.log import Log

#: resolution of :func:`save`, dots per inch
DPI = 150

_COMMAND_LABELS = {
    "attitude-thrust": (
        r"$\phi_{des}$ [rad]",
        r"$\theta_{des}$ [rad]",
        r"$\psi_{des}$ [rad]",
        r"$F_z$ [N]",
    ),
    "actuators": (r"$u_1$", r"$u_2$", r"$u_3$", r"$u_4$"),
}
_PARAM_UNITS = {"m": "kg", "Fx": "N", "Fy": "N", "Fz": "N", "KF": "N s²", "Ktau": "N m s²"}


def _new(nrows: int = 1, height: float = 2.6, width: float = 8.0) -> Figure:
    fig = Figure(figsize=(width, max(2.5, height * nrows)), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _check(logs: Mapping[str, Log]) -> list[tuple[str, Log, str]]:
    if not isinstance(logs, Mapping) or not logs:
        raise ConfigError("logs: expected a non-empty mapping of run label -> Log")
    out = []
    for i, (label, log) in enumerate(logs.items()):
        if not isinstance(log, Log):
            raise ConfigError(f"logs[{label!r}]: expected a Log, got {type(log).__name__}")
        out.append((str(label), log, f"C{i % 10}"))
    return out


def trajectory(logs: Mapping[str, Log]) -> Figure:
    """Top view (x-y) and height over time of each run against the reference.

    Returns a figure with two axes: ``x [m]``-``y [m]`` (equal aspect) and ``z [m]`` over ``t [s]``.
    The reference drawn is the first log's.
    """
    runs = _check(logs)
    fig = _new(width=11.0, height=4.0)
    ax_xy, ax_z = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
    ref = runs[0][1]
    ax_xy.plot(ref.ref_pos[:, 0], ref.ref_pos[:, 1], "k--", lw=1.2, label="reference")
    ax_z.plot(ref.t, ref.ref_pos[:, 2], "k--", lw=1.2, label="reference")
    for label, log, c in runs:
        ax_xy.plot(log.pos[:, 0], log.pos[:, 1], color=c, lw=1.2, label=label)
        ax_z.plot(log.t, log.pos[:, 2], color=c, lw=1.2, label=label)
    ax_xy.set(xlabel="x [m]", ylabel="y [m]", title="Top view")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_z.set(xlabel="t [s]", ylabel="z [m]", title="Height")
    for ax in (ax_xy, ax_z):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle("Position tracking")
    return fig


def errors(logs: Mapping[str, Log]) -> Figure:
    """Euclidean error and absolute z error over time (two axes); legend shows each mean."""
    runs = _check(logs)
    fig = _new(2)
    ax_e, ax_z = fig.subplots(2, 1, sharex=True)
    for label, log, c in runs:
        e = euclidean_error(log)
        ez = np.abs(log.pos[:, 2] - log.ref_pos[:, 2])
        ax_e.plot(log.t, e, color=c, lw=1.0, label=f"{label} (mean {np.mean(e):.3f} m)")
        ax_z.plot(log.t, ez, color=c, lw=1.0, label=f"{label} (mean {np.mean(ez):.3f} m)")
    ax_e.set(ylabel="Euclidean error [m]", title="Tracking error")
    ax_z.set(xlabel="t [s]", ylabel=r"$|z - z_{ref}|$ [m]")
    for ax in (ax_e, ax_z):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return fig


def _command_labels(log: Log) -> Sequence[str]:
    m = log.command.shape[1]
    names = log.meta.get("command_names")
    if names is not None and len(names) == m:
        return [str(n) for n in names]
    labels = _COMMAND_LABELS.get(str(log.meta.get("command_kind")), ())
    return list(labels) if len(labels) == m else [f"$u_{i + 1}$" for i in range(m)]


def _bounds_of(log: Log, i: int) -> tuple[float, ...]:
    """The finite command bounds of channel ``i`` in ``log.meta`` (lower first), command units."""
    out = []
    for key in ("command_lower", "command_upper"):
        b = log.meta.get(key)
        if b is not None and i < len(b) and b[i] is not None and np.isfinite(float(b[i])):
            out.append(float(b[i]))
    return tuple(out)


def commands(logs: Mapping[str, Log]) -> Figure:
    """Each command channel over time with each run's own bounds (dotted, from its meta).

    One axis per channel of ``log.command``; labels from ``meta["command_names"]`` or
    ``meta["command_kind"]``. Bounds that every run shares are drawn once, in black; where the
    runs' bounds differ each run's are drawn in its colour.
    """
    runs = _check(logs)
    first = runs[0][1]
    m = first.command.shape[1]
    fig = _new(m, height=2.0)
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    for label, log, c in runs:
        for i, ax in enumerate(axes):
            if i < log.command.shape[1]:
                ax.plot(log.t, log.command[:, i], color=c, lw=1.0, label=label)
    for i, (ax, name) in enumerate(zip(axes, _command_labels(first), strict=True)):
        per_run = [(label, c, _bounds_of(log, i)) for label, log, c in runs]
        if len({b for _, _, b in per_run}) == 1:
            for k, b in enumerate(per_run[0][2]):
                ax.axhline(b, color="k", ls=":", lw=1.0, label="bounds" if k == 0 else None)
        else:
            for label, c, bounds in per_run:
                for k, b in enumerate(bounds):
                    ax.axhline(
                        b, color=c, ls=":", lw=1.2, label=f"{label} bounds" if k == 0 else None
                    )
            ax.legend(fontsize="x-small", ncol=4)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", ncol=4)
    axes[0].set_title(f"Commands ({first.meta.get('command_kind', 'unknown kind')})")
    axes[-1].set_xlabel("t [s]")
    return fig


def estimates(logs: Mapping[str, Log]) -> Figure:
    """Each estimated parameter over time with its truth (dashed) and bounds (dotted).

    One axis per distinct name in ``meta["estimate_names"]`` over all logs; a single empty axis
    saying so when no log has estimates.
    """
    runs = _check(logs)
    names: list[str] = []
    for _, log, _ in runs:
        if log.estimate.ndim == 2 and log.estimate.shape[1] > 0:
            names += [n for n in log.meta.get("estimate_names", []) if n not in names]
    if not names:
        fig = _new()
        ax = fig.subplots()
        ax.text(0.5, 0.5, "no estimates logged", ha="center", va="center", transform=ax.transAxes)
        ax.set(title="Estimates", xlabel="t [s]")
        return fig
    fig = _new(len(names), height=2.2)
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    for ax, name in zip(axes, names, strict=True):
        truth_done = bounds_done = False
        for label, log, c in runs:
            if name not in log.meta.get("estimate_names", []):
                continue
            ax.plot(log.t, log.estimate_of(name), color=c, lw=1.0, label=f"{label} estimate")
            if not truth_done and name in log.meta.get("truth_names", []):
                ax.plot(log.t, log.truth_of(name), "k--", lw=1.0, label="truth")
                truth_done = True
            b = (log.meta.get("estimate_bounds") or {}).get(name)
            if not bounds_done and b is not None:
                for v in b:
                    if v is not None and np.isfinite(v):
                        ax.axhline(float(v), color="k", ls=":", lw=1.0)
                ax.plot([], [], "k:", lw=1.0, label="bounds")
                bounds_done = True
        unit = _PARAM_UNITS.get(name)
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[0].set_title("Learned parameters")
    axes[-1].set_xlabel("t [s]")
    return fig


def solver_stats(logs: Mapping[str, Log]) -> Figure:
    """KKT tolerance (``ctrl/kkt``, log scale) and solve time (``ctrl/solve_time_ms``) per step.

    One axis per quantity that some run logged (a PID run has no KKT panel); runs that did not log
    a column are skipped on that axis.
    """
    runs = _check(logs)
    has_kkt = any("kkt" in log.ctrl for _, log, _ in runs)
    has_time = any("solve_time_ms" in log.ctrl for _, log, _ in runs)
    panels = [p for p, there in (("kkt", has_kkt), ("time", has_time)) if there] or ["time"]
    fig = _new(len(panels))
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    ax = dict(zip(panels, axes, strict=True))
    for label, log, c in runs:
        if "kkt" in ax and "kkt" in log.ctrl:
            kkt = np.asarray(log.ctrl["kkt"], dtype=float)
            ax["kkt"].semilogy(log.t, np.where(kkt > 0, kkt, np.nan), color=c, lw=1.0, label=label)
        if "time" in ax and "solve_time_ms" in log.ctrl:
            st = log.ctrl["solve_time_ms"]
            ax["time"].plot(
                log.t, st, color=c, lw=1.0, label=f"{label} (median {np.nanmedian(st):.2f} ms)"
            )
    if "kkt" in ax:
        ax["kkt"].set(ylabel="KKT tolerance [-]")
    if "time" in ax:
        ax["time"].set(ylabel="solve time [ms]")
    axes[0].set_title("Solver statistics")
    axes[-1].set_xlabel("t [s]")
    for a in axes:
        a.grid(True, alpha=0.3)
        if a.get_lines():
            a.legend(fontsize="small")
        else:
            a.text(0.5, 0.5, "not logged", ha="center", va="center", transform=a.transAxes)
    return fig


def boxplot(
    values: Mapping[str, Mapping[str, Sequence[float]]],
    ylabel: str,
    title: str = "",
    xlabel: str = "",
) -> Figure:
    """Grouped box plots: one group per outer key (e.g. drop level), one box per inner label.

    Parameters
    ----------
    values : ``{group: {label: per-repeat values}}``, e.g. level -> controller -> mean errors
    ylabel : y axis label with units, e.g. ``"mean Euclidean error [m]"``
    title, xlabel : optional

    Returns
    -------
    Figure with one axis.
    """
    if not isinstance(values, Mapping) or not values:
        raise ConfigError("values: expected a non-empty mapping group -> label -> values")
    labels: list[str] = []
    for grp, inner in values.items():
        if not isinstance(inner, Mapping):
            raise ConfigError(f"values[{grp!r}]: expected a mapping label -> values")
        labels += [str(k) for k in inner if str(k) not in labels]
    fig = _new(width=max(6.0, 1.2 * len(values) * max(1, len(labels))), height=4.0)
    ax = fig.subplots()
    width = 0.8 / len(labels)
    for j, lab in enumerate(labels):
        data, pos = [], []
        for g, inner in enumerate(values.values()):
            v = {str(k): x for k, x in inner.items()}.get(lab)
            if v is None:
                continue
            arr = np.asarray(v, dtype=float).ravel()
            arr = arr[np.isfinite(arr)]
            if arr.size:
                data.append(arr)
                pos.append(g - 0.4 + width * (j + 0.5))
        if not data:
            continue
        bp = ax.boxplot(
            data,
            positions=pos,
            widths=0.9 * width,
            patch_artist=True,
            manage_ticks=False,
            medianprops={"color": "k"},
        )
        for patch in bp["boxes"]:
            patch.set(facecolor=f"C{j % 10}", alpha=0.6)
        ax.plot([], [], "s", color=f"C{j % 10}", alpha=0.6, label=lab)
    ax.set_xticks(range(len(values)), [str(g) for g in values])
    ax.set(ylabel=ylabel, xlabel=xlabel, title=title or "Statistics over repeats")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def save(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG to ``path`` (parents created; ``.png`` added if missing) and close it.

    Returns the path written; a suffix other than ``.png`` raises :class:`ConfigError`.
    """
    p = Path(path)
    if not p.suffix:
        p = p.with_suffix(".png")
    elif p.suffix.lower() != ".png":
        raise ConfigError(f"path: plots are saved as PNG, got {p.name!r}")
    with atomic_open(p, "wb") as fh:
        fig.savefig(fh, dpi=dpi, format="png")
    pyplot = sys.modules.get("matplotlib.pyplot")
    if pyplot is not None:  # only a pyplot-managed figure needs closing there
        pyplot.close(fig)
    fig.clear()
    return p
