"""Chapter 5's figures and thesis rows: the disturbance estimates, the per-axis errors, the
sweep's heat maps."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.experiments import metrics, plots
from aerolearn.experiments.base import ThesisRow
from aerolearn.experiments.gp.wall import THESIS_AXES, THESIS_EUCLIDEAN
from aerolearn.log import Log


def disturbance_figure(logs: dict[str, Log]) -> Figure:
    """Fig. 5.4e: learned (GP, with its 95 % band) and estimated (NMHE) forces against the truth."""
    fig = plots._new(2)
    axes = fig.subplots(2, 1, sharex=True)
    for i, (name, ax) in enumerate(zip(("Fx", "Fy"), axes, strict=True)):
        for j, (label, log) in enumerate(logs.items()):
            if j == 0:
                ax.plot(log.t, log.truth[:, 1 + i], color="0.6", lw=0.6, label="true")
            c = f"C{j % 10}"
            if "gp_Fx" in log.ctrl:
                key = "gp_" + name
                std = log.ctrl["gp_std_" + "xy"[i]]
                mean = log.ctrl[key]
                act = log.ctrl["gp_active"] > 0.5
                m = np.where(act, mean, np.nan)
                ax.plot(log.t, m, color=c, lw=0.9, label=f"{label} (GP, k=0)")
                ax.fill_between(
                    log.t,
                    m - 1.96 * std,
                    m + 1.96 * std,
                    color=c,
                    alpha=0.2,
                    lw=0,
                    label=f"{label} 95 %",
                )
            elif name in log.meta.get("estimate_names", []):
                ax.plot(log.t, log.estimate_of(name), color=c, lw=0.9, label=f"{label} (NMHE)")
        ax.set(ylabel=f"{name} [N]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=3)
    axes[0].set(title="Learned vs true disturbance")
    axes[-1].set(xlabel="t [s]")
    return fig


def axis_errors_figure(logs: dict[str, Log]) -> Figure:
    """Fig. 5.4c: absolute error per axis over time."""
    fig = plots._new(3)
    axes = fig.subplots(3, 1, sharex=True)
    for j, (label, log) in enumerate(logs.items()):
        e = np.abs(log.pos - log.ref_pos)
        for i, ax in enumerate(axes):
            ax.plot(log.t, e[:, i], color=f"C{j % 10}", lw=0.9, label=label)
    for i, ax in enumerate(axes):
        ax.set(ylabel=f"|{'xyz'[i]} error| [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    axes[-1].set(xlabel="t [s]")
    return fig


def _fmt_pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f} %"


def _cm(runs: dict[str, dict[str, Any]], key: str) -> str:
    v = runs.get(key, {}).get("euclidean_error_mean_m")
    return "–" if v is None else f"{100 * v:.2f}"


def _thesis_rows(runs: dict[str, dict[str, Any]]) -> list[ThesisRow]:
    rows = []
    for lab, val in THESIS_EUCLIDEAN.items():
        rows.append(ThesisRow(f"Euclidean mean error {lab} [cm]", f"{val}", _cm(runs, lab)))
    for lab, per_axis in THESIS_AXES.items():
        ours = runs.get(lab, {}).get("abs_error_mean_m")
        rows.append(
            ThesisRow(
                f"|x|, |y|, |z| mean error {lab} [cm]",
                ", ".join(f"{v}" for v in per_axis),
                "–" if ours is None else ", ".join(f"{100 * v:.2f}" for v in ours),
            )
        )

    def e(k):
        return runs.get(k, {}).get("euclidean_error_mean_m")

    rows.append(
        ThesisRow(
            "GP-NMPC improvement over NMPC (target >= 20 %)",
            "35.6 %",
            _fmt_pct(metrics.improvement_pct(e("nmpc"), e("gp-nmpc"))),
        )
    )
    rows.append(
        ThesisRow(
            "GP-NMPC improvement over NMHE-NMPC (target >= 10 %)",
            "23 %",
            _fmt_pct(metrics.improvement_pct(e("nmpc-nmhe"), e("gp-nmpc"))),
        )
    )
    if "nmpc-nmhe_thesis-ur" in runs:
        rows.append(
            ThesisRow(
                "GP-NMPC improvement over the thesis's NMHE-NMPC (u_r(4) = 1.2 m g - 2 F_z)",
                "23 %",
                _fmt_pct(metrics.improvement_pct(e("nmpc-nmhe_thesis-ur"), e("gp-nmpc"))),
            )
        )
    if "gp-nmpc_pp" in runs:
        rows.append(
            ThesisRow(
                "pseudo-periodic kernel vs SE (GP-NMPC Euclidean) [cm]",
                "– (future work §7.2)",
                f"{_cm(runs, 'gp-nmpc_pp')} vs {_cm(runs, 'gp-nmpc')}",
            )
        )
    gp = runs.get("gp-nmpc", {}).get("gp_step_time_ms")
    if gp:
        rows.append(
            ThesisRow(
                "GP update + horizon prediction per step, median [ms]",
                "≈ 59 (17 Hz on a laptop)",
                f"{gp['median']:.2f}",
            )
        )
    return rows


def sweep_figure(grid: dict[str, np.ndarray], f_m, periods, base: str) -> Figure:
    """Heat map of GP-NMPC's improvement over ``base`` (%) on the f_m x T grid."""
    fig = plots._new(1, height=4.0, width=6.0)
    ax = fig.subplots()
    imp = metrics.improvement_pct(grid[base], grid["gp-nmpc"])
    lim = float(np.nanmax(np.abs(imp))) if np.isfinite(imp).any() else 1.0
    im = ax.imshow(imp, origin="lower", cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
    for i in range(len(f_m)):
        for j in range(len(periods)):
            ax.text(j, i, f"{imp[i, j]:.0f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(periods)), [f"{p:g}" for p in periods])
    ax.set_yticks(range(len(f_m)), [f"{f:g}" for f in f_m])
    ax.set(xlabel="T [s]", ylabel="f_m [N]", title=f"GP-NMPC improvement over {base} [%]")
    fig.colorbar(im, ax=ax)
    return fig
