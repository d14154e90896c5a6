"""The campaign's cells (runs of one fault type and label), its survival table, figures and notes."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.experiments import plots
from aerolearn.experiments.faults.config import EXCEPTION, FaultCampaignConfig


def aggregate(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Campaign figures of the runs of one fault type and label (see the module docstring)."""
    n = len(results)
    statuses = Counter(str(r["status"]) for r in results)
    exc = [r for r in results if r["status"] == EXCEPTION]
    flown = [r for r in results if r["status"] != EXCEPTION]
    exc_m = [r["excursion_m"] for r in flown if math.isfinite(r["excursion_m"])]
    steps = sum(r["steps"] for r in flown)

    def per_1000(c):
        return 1000.0 * c / steps if steps else None

    at_b = [
        r["estimate_at_bound_fraction"]
        for r in flown
        if r["estimate_at_bound_fraction"] is not None
    ]
    lost = [r for r in flown if r["status"] != "ok"]
    at_cmd: dict[str, float] = {}
    for name in sorted({k for r in lost for k in r.get("command_at_bound_fraction") or {}}):
        vals = [r["command_at_bound_fraction"].get(name) for r in lost]
        vals = [v for v in vals if v is not None]
        at_cmd[name] = float(np.mean(vals)) if vals else math.nan
    return {
        "runs": n,
        "survived": statuses.get("ok", 0),
        "lost_command_at_bound_fraction": at_cmd,
        "max_excursion_m": max(exc_m) if exc_m else None,
        "median_excursion_m": float(np.median(exc_m)) if exc_m else None,
        "fallbacks_per_1000": per_1000(sum(r["fallbacks"] for r in flown)),
        "estimator_fallbacks_per_1000": per_1000(sum(r["estimator_fallbacks"] for r in flown)),
        "non_finite_commands": sum(r["non_finite_commands"] for r in flown),
        "command_bound_violations": sum(r["command_bound_violations"] for r in flown),
        "estimate_at_bound_fraction": float(np.mean(at_b)) if at_b else None,
        "exceptions": len(exc),
        "statuses": dict(sorted(statuses.items())),
        "exception_messages": sorted({r["exception"] for r in exc})[:3],
        "frozen_detections": {
            side: sum(int((r.get("frozen_detections") or {}).get(side, 0)) for r in flown)
            for side in sorted({k for r in flown for k in r.get("frozen_detections") or {}})
        },
        "beyond_authority": sum(1 for r in flown if r.get("beyond_authority")),
        "beyond_authority_lost": sum(
            1 for r in flown if r.get("beyond_authority") and r["status"] != "ok"
        ),
        "within_authority_lost": sum(
            1 for r in flown if r.get("beyond_authority") is False and r["status"] != "ok"
        ),
        "authority_n": max((r["authority_n"] for r in flown if "authority_n" in r), default=None),
        "required_horizontal_force_n_max": max(
            (r["required_horizontal_force_n"] for r in flown if "required_horizontal_force_n" in r),
            default=None,
        ),
        "runs_with_frozen_detection": sum(
            1 for r in flown if any((r.get("frozen_detections") or {}).values())
        ),
        "excursions_m": [r.get("excursion_m") for r in results],
        "wall_s_mean": float(np.mean([r["wall_s"] for r in results])) if results else None,
    }


#: the survival a cell must reach (runs ok of N) not to be named in the notes
TARGET_SURVIVAL = 0.9


def survival_table(table: dict[str, dict[str, dict[str, Any]]], labels: list[str]) -> list[str]:
    """The campaign's table as Markdown lines: fault row x label, ``k/N`` runs survived
    (``–``: not flown), a cell below :data:`TARGET_SURVIVAL` in bold."""
    lines = ["| fault | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for kind, row in table.items():
        cells = []
        for lab in labels:
            a = row.get(lab)
            if a is None or not a["runs"]:
                cells.append("–")
                continue
            text = f"{a['survived']}/{a['runs']}"
            cells.append(f"**{text}**" if a["survived"] < TARGET_SURVIVAL * a["runs"] else text)
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    return lines


def survival_figure(table: dict[str, dict[str, dict[str, Any]]], labels: list[str]) -> Figure:
    """Heat map of the fraction of runs survived, fault type x label, annotated ``k/N``."""
    kinds = list(table)
    frac = np.full((len(kinds), len(labels)), np.nan)
    fig = Figure(figsize=(1.6 + 1.3 * len(labels), 1.2 + 0.42 * len(kinds)), layout="constrained")
    ax = fig.subplots()
    for i, k in enumerate(kinds):
        for j, lab in enumerate(labels):
            a = table[k].get(lab)
            if a is None or not a["runs"]:
                ax.text(j, i, "n/a", ha="center", va="center", fontsize=8, color="0.4")
                continue
            frac[i, j] = a["survived"] / a["runs"]
            ax.text(j, i, f"{a['survived']}/{a['runs']}", ha="center", va="center", fontsize=8)
    im = ax.imshow(frac, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(labels)), labels, rotation=20)
    ax.set_yticks(range(len(kinds)), kinds)
    ax.set_title("runs survived (exit status ok) of N")
    fig.colorbar(im, ax=ax, label="fraction survived")
    return fig


def excursion_figure(per_run: list[dict[str, Any]]) -> Figure:
    """Box plots of the per-run maximum excursion (m, log scale): one group per fault type, one
    box per label (``per_run``: records with ``fault``, ``label`` and ``excursion_m``)."""
    box: dict[str, dict[str, list[float]]] = {}
    for r in per_run:
        v = r.get("excursion_m")
        if isinstance(v, int | float) and math.isfinite(v):
            box.setdefault(r["fault"], {}).setdefault(r["label"], []).append(float(v))
    fig = plots.boxplot(
        box, ylabel="max position excursion [m]", title="excursion from the reference per run"
    )
    fig.set_size_inches(min(18.0, 2.0 + 1.1 * len(box)), 5.0)
    ax = fig.axes[0]
    ax.set_yscale("log")
    for t in ax.get_xticklabels():
        t.set_rotation(30)
        t.set_horizontalalignment("right")
    return fig


def _notes(table: dict[str, dict[str, dict[str, Any]]], cfg: FaultCampaignConfig) -> list[str]:
    notes = [
        f"{cfg.runs} randomized runs per fault type and label on '{cfg.scenario}' "
        f"({cfg.flight_time:g} s flights); the cascade labels fly their Talon square "
        f"({cfg.cascade_laps} lap(s), K_F / K_tau drift and noise of §3.4.2). Survived: exit "
        "status 'ok' (the runner's thresholds; for a reference jump raised by the jump).",
        "No thesis counterpart: the thesis reports no fault campaign.",
        f"The wind is {cfg.wind_factor[0]:g}-{cfg.wind_factor[1]:g} times the NMHE's force bound; "
        "a mass change lasts to the end of the flight, a reference jump too; the inertia "
        "mismatch and the drag act over the whole flight. A recipe is not told of any fault.",
    ]
    if "gp-nmpc" in cfg.labels:
        notes.insert(
            2,
            f"gp-nmpc flies {min(cfg.gp_runs or cfg.runs, cfg.runs)} runs per fault type with a "
            f"{cfg.gp_long_s:g} s sub-GP1 (the thesis: 15 s), so that the faults meet an active GP; "
            "its one-time hyperparameter fit costs about ten NMPC-NMHE flights.",
        )
    for kind, row in table.items():
        for lab, a in row.items():
            if not a["runs"]:
                continue
            lost = a["runs"] - a["survived"]
            if lost:
                st = ", ".join(f"{s} {c}" for s, c in a["statuses"].items() if s != "ok")
                at = {k: v for k, v in a["lost_command_at_bound_fraction"].items() if v >= 0.05}
                why = (
                    "; in the lost runs the command sat at its bound after the onset for "
                    + ", ".join(f"{k} {100 * v:.0f} %" for k, v in at.items())
                    + " of the time"
                    if at
                    else "; in the lost runs no command sat at its logged bound"
                )
                notes.append(
                    f"{kind}: {lab} lost {lost} of {a['runs']} runs ({st}); max excursion "
                    f"{a['max_excursion_m'] or math.nan:.2f} m{why}."
                )
            if a.get("authority_n") is not None:
                notes.append(
                    f"{kind}: {lab}: {a['beyond_authority']} of {a['runs']} runs needed a "
                    f"horizontal force above m g tan({cfg.tilt_max_deg:g} deg) = "
                    f"{a['authority_n']:.2f} N (at most {a['required_horizontal_force_n_max']:.2f} "
                    f"N): beyond the authority of any controller with that tilt limit; lost "
                    f"{a['beyond_authority_lost']} of those, {a['within_authority_lost']} of the "
                    "others."
                )
            if a.get("runs_with_frozen_detection"):
                sides = ", ".join(f"{k} {v}" for k, v in a["frozen_detections"].items())
                notes.append(
                    f"{kind}: {lab} detected frozen measurements in "
                    f"{a['runs_with_frozen_detection']} of {a['runs']} runs (onsets: {sides})."
                )
            if a["exceptions"]:
                notes.append(
                    f"{kind}: {lab} raised in {a['exceptions']} runs: {a['exception_messages']}."
                )
            if a["non_finite_commands"]:
                notes.append(
                    f"{kind}: {lab} commanded non-finite values in {a['non_finite_commands']} steps."
                )
    na = [f"{k}/{lab}" for k, row in table.items() for lab, a in row.items() if not a["runs"]]
    if na:
        notes.append("Not applicable (no OCP solver to fail): " + ", ".join(na) + ".")
    return notes
