"""Write a run's report: ``metrics.json``, PNG figures, ``report.md``, logs.

``metrics.json`` has ``experiment``, ``seed``, ``quick``, ``repeats``, ``config`` (the full
configuration used), ``runs`` (run label -> metrics; with repeats, label -> aggregated metrics with
per-repeat values, mean and spread), ``extra`` (experiment-specific), ``thesis`` (the thesis's
numbers beside ours), ``failed_runs`` (run label -> why it failed under the experiment's
:class:`~aerolearn.experiments.base.FailurePolicy`; empty when every run passed: the exit status of
``aerolearn run`` is read from it), ``reliability`` (run label ->
:func:`~aerolearn.experiments.solver_stats.reliability`
of its log: each estimate's fraction of time at a bound, each solver's fallbacks and failures per
1,000 steps and p99 solve time against its period) and ``notes``. The notes say in plain words
when an estimate sat at a bound for more than 5 % of the flight, when a solver fell back, failed
or overran its period, when a run did not end ``ok`` or its reference was infeasible, and that a
``--quick`` run is not the thesis's flight.

Every file is written atomically (:mod:`aerolearn.atomic`), ``report.md`` last (the run itself:
:func:`aerolearn.experiments.run.run_experiment`; the tables:
:mod:`aerolearn.experiments.report_tables`).
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from aerolearn.atomic import jsonable, write_text
from aerolearn.config import to_mapping
from aerolearn.experiments import plots, sensitivity, solver_stats
from aerolearn.experiments.base import ExperimentResult, FailurePolicy, failed_runs
from aerolearn.experiments.report_tables import (
    _cell,
    _error_notes,
    _is_tracking,
    _reliability,
    _reliability_table,
    _scalar_table,
    _tracking_table,
)
from aerolearn.ocp.problem import Backend


def _standard_figures(result: ExperimentResult) -> dict[str, Any]:
    logs = result.logs
    if not logs:
        return {}
    figs = {
        "trajectory": plots.trajectory(logs),
        "errors": plots.errors(logs),
        "commands": plots.commands(logs),
    }
    if any(lg.estimate.shape[1] for lg in logs.values()):
        figs["estimates"] = plots.estimates(logs)
    if any(("kkt" in lg.ctrl or "solve_time_ms" in lg.ctrl) for lg in logs.values()):
        figs["solver"] = plots.solver_stats(logs)
    return figs


def _run_notes(result: ExperimentResult, rel: dict[str, Any], quick: bool) -> list[str]:
    """The notes the report adds of its own: quick mode, exit statuses, saturation, solvers."""
    notes: list[str] = []
    if quick:
        notes.append(
            "This is a --quick run: a shortened flight for tests, not the thesis's flight; its "
            "numbers are not comparable with the thesis's."
        )
    for label, lg in result.logs.items():
        status = lg.meta.get("exit_status")
        if status not in (None, "ok"):
            tr = lg.meta.get("tracking") or {}
            extra = (
                f" (mean error {tr['mean_error_m']:.2f} m, peak {tr['peak_error_m']:.2f} m, "
                f"altitude excursion {tr['altitude_excursion_m']:.2f} m)"
                if tr and all(isinstance(tr.get(k), int | float) for k in tr)
                else ""
            )
            notes.append(
                f"{label}: the run ended '{status}' at {lg.meta.get('exit_time', 0):.2f} s"
                f"{extra}, not 'ok'."
            )
        for problem in lg.meta.get("command_bound_problems") or []:
            notes.append(f"{label}: {problem}.")
        problems = (lg.meta.get("feasibility") or {}).get("problems") or []
        if problems:
            notes.append(
                f"{label}: the reference is infeasible for the vehicle: "
                + "; ".join(problems)
                + "."
            )
    flown = {lab: lg.meta["backend"] for lab, lg in result.logs.items() if lg.meta.get("backend")}
    if flown:
        notes.append(
            "OCP backend that flew: " + ", ".join(f"{lab} {b}" for lab, b in flown.items()) + "."
        )
    for label, lg in result.logs.items():
        notes += [f"{label}: {n}" for n in lg.meta.get("recipe_notes") or []]
    for label, r in rel.items():
        own = solver_stats.reliability_notes(label, r)
        notes += own
        timing = any("overran" in n or "deadline" in n for n in own)
        if timing and label in result.logs:
            load = solver_stats.machine_load_note(label, result.logs[label].meta)
            if load is not None:
                notes.append(load)
        if label in result.logs:
            lg = result.logs[label]
            names = list(lg.meta.get("estimate_names") or [])
            bounds = lg.meta.get("estimate_bounds") or {}
            missing = [n for n in names if n not in bounds]
            if lg.estimate.shape[1] and missing:
                notes.append(
                    f"{label}: no bounds recorded for the estimate(s) {', '.join(missing)}: "
                    "their time at a bound cannot be shown."
                )
    return notes


#: OCP backends that take one SQP iteration per control step (real-time iteration)
RTI_BACKENDS = (Backend.ACADOS.value, Backend.CASADI_RTI.value)


def _solver_caption(logs: dict[str, Any]) -> str:
    """What the solver figure's panels show, for the backends that flew."""
    flown = {lab: str(lg.meta.get("backend")) for lab, lg in logs.items() if lg.meta.get("backend")}
    rti = [lab for lab, b in flown.items() if b in RTI_BACKENDS]
    text = (
        "*solver.png*: the upper panel is each step's KKT residual (the largest stationarity, "
        "equality or inequality residual, log scale), the lower panel each step's wall-clock "
        "solve time."
    )
    if rti:
        text += (
            f" {', '.join(rti)} solved by real-time iteration (one SQP iteration per step): "
            "its residual is that of the linearisation the step started from, i.e. how far the "
            "previous plan was from optimal for the new state, not the accuracy of the command "
            "it sent; it rises after every disturbance or reference change and is no failure. "
            "Failures and fallbacks are counted in the reliability table."
        )
    if any(b not in RTI_BACKENDS for b in flown.values()):
        text += " An iterative solver's (IPOPT's) residual is the one it converged to."
    return text


def plant_of(result: ExperimentResult) -> dict[str, Any] | None:
    """The ``plant`` entry of ``metrics.json``: the world the runs flew in (profile, mismatches).

    ``result.extra["plant"]`` where the experiment sets it, else the logs' common
    ``meta["plant"]`` (the first where they differ, with ``"varies": true``); None for an
    experiment that flies no plant.
    """
    given = result.extra.get("plant")
    if isinstance(given, Mapping):
        return dict(given)
    seen = [
        lg.meta["plant"] for lg in result.logs.values() if isinstance(lg.meta.get("plant"), Mapping)
    ]
    if not seen:
        return None
    first = dict(seen[0])
    if any(p != seen[0] for p in seen[1:]):
        first["varies"] = True
    return first


def plant_sentence(plant: Mapping[str, Any] | None) -> str:
    """The report's first line about its world: which profile, and what differs from the model."""
    if plant is None:
        return "**Simulated world:** none (this experiment flies no multirotor plant)."
    prof = plant.get("profile")
    names = [str(m.get("name")) for m in plant.get("mismatches") or []]
    if prof == "ideal":
        given = [
            f"{m.get('name')} {m.get('value')} {m.get('unit') or ''}".rstrip()
            for m in plant.get("mismatches") or []
        ]
        tail = (
            ", plus the scenario's " + ", ".join(given)
            if given
            else "; only the scenario's disturbances and measurement noise differ"
        )
        return (
            "**Simulated world: `ideal`** (the plant the controllers model" + tail + "). "
            "`--profile flight` flies the mismatches of a real flight."
        )
    setup = plant.get("sensing") or "?"
    return (
        f"**Simulated world: `{prof}`** ({plant.get('vehicle_class')}, {setup} sensing): "
        + ", ".join(names)
        + ". Values and sources: `aerolearn show profile`; `--profile ideal` flies without them."
        + (" The runs did not all fly the same world." if plant.get("varies") else "")
    )


def _beside_lines(beside: Mapping[str, Any]) -> list[str]:
    """The report's section on the same experiment flown on the other profile."""
    prof, runs = beside["profile"], beside["runs"]
    lines = [
        f"## The same flights on `{prof}`",
        "",
        f"The same experiment, seed, repeats and settings, with every plant profile `{prof}` "
        f"(`--beside {prof}`); its own report: [{beside['report']}]({beside['report']}).",
        "",
    ]
    lines += _tracking_table(runs) if _is_tracking(runs) else _scalar_table(runs)
    failed = beside.get("failed_runs") or {}
    if failed:
        lines += [
            f"**{len(failed)} of {len(runs)} runs on `{prof}` did not pass:** "
            + "; ".join(f"{_cell(lab)} ({_cell(why)})" for lab, why in failed.items()),
            "",
        ]
    return lines


def write_report(
    name: str,
    description: str,
    cfg: Any,
    result: ExperimentResult,
    out_dir: Path,
    seed: int,
    quick: bool,
    repeats: int = 1,
    policy: FailurePolicy = FailurePolicy.EVERY_RUN_OK,
) -> None:
    """Write ``metrics.json``, figures, logs and ``report.md`` for ``result`` into ``out_dir``.

    ``policy`` decides which runs are listed in ``failed_runs`` (see
    :func:`~aerolearn.experiments.base.failed_runs`). Each file is replaced atomically.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rel = _reliability(result)
    failed = failed_runs(result.runs, policy)
    notes = [*result.notes, *_run_notes(result, rel, quick), *_error_notes(result.runs)]
    figures = {**_standard_figures(result), **result.figures}
    fig_files = []
    for stem, fig in figures.items():
        fig_files.append(plots.save(fig, out_dir / f"{stem}.png").name)
    for label, lg in result.logs.items():
        lg.save(out_dir / "logs" / f"{label}.npz")
    plant = plant_of(result)
    doc = {
        "experiment": name,
        "plant": plant,
        "seed": seed,
        "quick": quick,
        "repeats": repeats,
        "config": to_mapping(cfg),
        "runs": result.runs,
        "failed_runs": failed,
        "extra": result.extra,
        "thesis": [
            {"quantity": r.quantity, "thesis": r.thesis, "ours": r.ours}
            | ({} if r.beside is None else {"beside": r.beside})
            for r in result.thesis
        ],
        "reliability": {
            label: r if "metrics" not in r else solver_stats.flat_reliability(r)
            for label, r in rel.items()
        },
        "notes": notes,
    }
    if result.beside is not None:
        doc["beside"] = result.beside
    write_text(out_dir / "metrics.json", json.dumps(jsonable(doc), indent=2, sort_keys=True) + "\n")

    lines = [f"# {name}", "", description, "", plant_sentence(plant), ""]
    cmd = (
        " ".join(shlex.quote(a) for a in sys.argv)
        if sys.argv and "aerolearn" in sys.argv[0]
        else ""
    )
    if cmd:
        lines += [f"Command: `{cmd}`", ""]
    lines += [f"Seed {seed}, quick mode {'on' if quick else 'off'}, repeats {repeats}.", ""]
    lines += ["## Results", ""]
    if _is_tracking(result.runs):
        lines += _tracking_table(result.runs)
    else:
        lines += _scalar_table(result.runs)
    if failed:
        lines += [
            f"**{len(failed)} of {len(result.runs)} runs did not pass** "
            f"({policy.value}): "
            + "; ".join(f"{_cell(lab)} ({_cell(why)})" for lab, why in failed.items()),
            "",
        ]
    rel_lines = _reliability_table(rel)
    if rel_lines:
        lines += ["## Saturation and solvers", "", *rel_lines]
    if result.thesis:
        lines += ["## The thesis beside ours", ""]
        if quick:
            lines += [
                "**Quick mode: ours is a shortened flight, not the thesis's flight; the numbers "
                "below are not comparable.**",
                "",
            ]
        if result.beside is None:
            lines += ["| quantity | thesis | ours |", "|---|---|---|"]
            lines += [
                f"| {_cell(r.quantity)} | {_cell(r.thesis)} | {_cell(r.ours)} |"
                for r in result.thesis
            ]
        else:
            here = (plant or {}).get("profile", "this run")
            lines += [
                f"| quantity | thesis | ours on `{here}` | ours on `{result.beside['profile']}` |",
                "|---|---|---|---|",
            ]
            lines += [
                f"| {_cell(r.quantity)} | {_cell(r.thesis)} | {_cell(r.ours)} | "
                f"{_cell(r.beside or '–')} |"
                for r in result.thesis
            ]
        lines.append("")
    if result.beside is not None:
        lines += _beside_lines(result.beside)
    if isinstance(result.extra.get("survival_table"), list):
        lines += [
            "## Survival (runs ok of N; bold: below 9 of 10)",
            "",
            *[str(s) for s in result.extra["survival_table"]],
            "",
        ]
    if isinstance(result.extra.get("sensitivity"), dict):
        lines += [
            "## What the headline rests on",
            "",
            *sensitivity.table_lines(result.extra["sensitivity"]),
        ]
    if result.extra:
        lines += [
            "## Experiment-specific metrics",
            "",
            "```json",
            json.dumps(jsonable(result.extra), indent=2),
            "```",
            "",
        ]
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    if fig_files:
        lines += ["## Figures", ""]
        for f in fig_files:
            lines.append(f"![{f[:-4]}]({f})")
            if f == "solver.png":
                lines += ["", _solver_caption(result.logs), ""]
        lines.append("")
    write_text(out_dir / "report.md", "\n".join(lines))
