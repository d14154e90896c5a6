"""Run a named experiment and write its report: ``metrics.json``, PNG figures, ``report.md``, logs.

``metrics.json`` has ``experiment``, ``seed``, ``quick``, ``repeats``, ``config`` (the full
configuration used), ``runs`` (run label -> metrics; with repeats, label -> aggregated metrics with
per-repeat values, mean and spread), ``extra`` (experiment-specific), ``thesis`` (the thesis's
numbers beside ours), ``failed_runs`` (run label -> why it failed under the experiment's
:class:`~aerolearn.experiments.base.FailurePolicy`; empty when every run passed: the exit status of
``aerolearn run`` is read from it), ``reliability`` (run label ->
:func:`~aerolearn.experiments.metrics.reliability`
of its log: each estimate's fraction of time at a bound, each solver's fallbacks and failures per
1,000 steps and p99 solve time against its period) and ``notes``. The notes say in plain words
when an estimate sat at a bound for more than 5 % of the flight, when a solver fell back, failed
or overran its period, when a run did not end ``ok`` or its reference was infeasible, and that a
``--quick`` run is not the thesis's flight.

Every file is written atomically (:mod:`aerolearn.atomic`), ``report.md`` last; a run holds the
lock file ``.aerolearn.lock`` of its output directory for its whole length, so a second run on the
same directory is refused (naming the first one's process id) before it touches anything there.
"""

from __future__ import annotations

import json
import math
import shlex
import shutil
import sys
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from aerolearn.atomic import file_lock, jsonable, write_text
from aerolearn.config import from_mapping, load_toml, merge, to_mapping
from aerolearn.errors import ConfigError
from aerolearn.experiments import metrics, plots, sensitivity
from aerolearn.experiments.base import (
    ExperimentResult,
    FailurePolicy,
    RunContext,
    failed_runs,
    get,
)
from aerolearn.interfaces import ComputeTiming
from aerolearn.ocp.problem import Backend
from aerolearn.parallel import derive_seed, pmap
from aerolearn.scenarios import with_profile
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import compute_timing

#: metric keys shown in the report's main table
_TABLE = (
    ("euclidean_error_mean_m", "Euclidean [cm]", 100.0),
    ("path_error_mean_m", "path [cm]", 100.0),
    ("z_error_mean_m", "z [cm]", 100.0),
)


def resolve_config(name: str, config_file: str | Path | None = None, quick: bool = False) -> Any:
    """The configuration of experiment ``name``: defaults, overlaid by ``config_file``, then quick."""
    exp = get(name)
    cfg = exp.default_config()
    if config_file is not None:
        data = merge(to_mapping(cfg), load_toml(config_file))
        cfg = from_mapping(type(cfg), data, where=str(config_file))
    if quick:
        cfg = exp.quick_config(cfg)
    return cfg


def _one_repeat(job: tuple[str, dict, int, bool, str]) -> ExperimentResult:
    name, cfg_map, seed, quick, compute = job
    exp = get(name)
    cfg = from_mapping(exp.config_cls, cfg_map)
    mode = ComputeTiming(compute)
    with compute_timing(mode if mode is ComputeTiming.REALTIME else None):
        res = exp.run(cfg, RunContext(seed=seed, quick=quick, progress=False, compute=mode))
    res.figures = {}
    return res


def run_experiment(
    name: str,
    config_file: str | Path | None = None,
    seed: int = 0,
    quick: bool = False,
    repeats: int = 1,
    out: str | Path | None = None,
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    resume: bool = False,
    compute: ComputeTiming = ComputeTiming.DECLARED,
    beside: PlantProfile | None = None,
) -> Path:
    """Run experiment ``name`` and write its report into ``out``; returns the report's path.

    ``beside`` (``aerolearn run --beside ideal``) flies the same experiment, seed, repeats and
    settings once more with every plant profile set to ``beside``
    (:func:`aerolearn.scenarios.with_profile`), writes that run's own report into
    ``out/beside-<profile>/``, and adds its numbers as a column of this report's thesis table
    (thesis | ours on this run's world | ours on ``beside``) and a results table of its own. An
    experiment that flies no plant, or whose configuration already flies ``beside``, is refused
    before anything flies.

    ``compute`` times the controller of every flight of the run (``REALTIME``: each step's
    measured wall time, ``aerolearn run --realtime``; ``DECLARED``: each label's declared
    latency), repeats included.

    Repeats and sweeps store each finished run under ``out/checkpoints`` as it arrives; with
    ``resume`` an interrupted run picks up from there (without, the directory is cleared first).
    It is removed once the report is written.

    The configuration is validated before anything flies. The run holds ``out/.aerolearn.lock``
    throughout: a second run on the same ``out`` raises
    :class:`~aerolearn.errors.OutputBusyError` (naming the holder's pid) and leaves the first
    run's checkpoints alone. Which runs failed is in ``metrics.json``'s ``failed_runs``.
    """
    if repeats < 1:
        raise ConfigError(f"repeats must be >= 1, got {repeats}")
    exp = get(name)
    cfg = resolve_config(name, config_file, quick)
    other_cfg = None if beside is None else beside_config(name, cfg, beside)
    out_dir = Path(out) if out else Path("runs") / name.replace("/", "-")
    out_dir.mkdir(parents=True, exist_ok=True)
    with (
        file_lock(
            out_dir / ".aerolearn.lock", blocking=False, holder=f"the output directory {out_dir}"
        ),
        compute_timing(compute if compute is ComputeTiming.REALTIME else None),
    ):
        return _run_locked(
            exp,
            name,
            cfg,
            out_dir,
            _Run(seed, quick, repeats, workers, address, progress, resume, compute),
            (beside, other_cfg) if beside is not None else None,
        )


@dataclass(frozen=True)
class _Run:
    """How :func:`run_experiment` flies: the arguments of the same names."""

    seed: int
    quick: bool
    repeats: int
    workers: int
    address: str | None
    progress: bool
    resume: bool
    compute: ComputeTiming


def beside_config(name: str, cfg: Any, profile: PlantProfile) -> Any:
    """The configuration ``cfg`` of experiment ``name`` with every plant profile set to
    ``profile``, for ``aerolearn run --beside``; raises :class:`~aerolearn.errors.ConfigError`
    (naming ``--beside``) when that changes nothing: the experiment flies no plant, or already
    flies ``profile`` everywhere."""
    other = with_profile(cfg, profile)
    if with_profile(cfg, PlantProfile.FLIGHT) == with_profile(cfg, PlantProfile.IDEAL):
        raise ConfigError(f"--beside: the experiment {name!r} flies no plant")
    if other == cfg:
        raise ConfigError(
            f"--beside {profile.value}: the configuration of {name!r} already flies "
            f"{profile.value!r}; fly it on the other profile, or use --profile"
        )
    return other


def _run_locked(
    exp: Any,
    name: str,
    cfg: Any,
    out_dir: Path,
    run: _Run,
    beside: tuple[PlantProfile, Any] | None = None,
) -> Path:
    """:func:`run_experiment` once it holds the output directory's lock (``beside``: the other
    profile and the configuration that flies it)."""
    result = _fly(exp, name, cfg, out_dir, run)
    if beside is not None:
        profile, other_cfg = beside
        sub = out_dir / f"beside-{profile.value}"
        other = _fly(exp, name, other_cfg, sub, run)
        _report(exp, name, other_cfg, other, sub, run)
        result = _with_beside(result, other, profile, sub.name, exp.failure_policy)
    return _report(exp, name, cfg, result, out_dir, run)


def _report(
    exp: Any, name: str, cfg: Any, result: ExperimentResult, out_dir: Path, run: _Run
) -> Path:
    """Write ``result``'s report into ``out_dir`` and drop its checkpoints; the report's path."""
    write_report(
        name,
        exp.describe(cfg),
        cfg,
        result,
        out_dir,
        seed=run.seed,
        quick=run.quick,
        repeats=run.repeats,
        policy=exp.failure_policy,
    )
    shutil.rmtree(out_dir / "checkpoints", ignore_errors=True)
    return out_dir / "report.md"


def _with_beside(
    result: ExperimentResult,
    other: ExperimentResult,
    profile: PlantProfile,
    sub: str,
    policy: FailurePolicy,
) -> ExperimentResult:
    """``result`` with ``other`` (the same experiment on ``profile``, reported in ``sub``) as its
    thesis table's extra column (matched by quantity) and its ``beside`` record."""
    ours_there = {r.quantity: r.ours for r in other.thesis}
    thesis = [replace(r, beside=ours_there.get(r.quantity, "–")) for r in result.thesis]
    record = {
        "profile": profile.value,
        "report": f"{sub}/report.md",
        "runs": other.runs,
        "failed_runs": failed_runs(other.runs, policy),
    }
    return replace(result, thesis=thesis, beside=record)


def _fly(exp: Any, name: str, cfg: Any, out_dir: Path, run: _Run) -> ExperimentResult:
    """Fly ``exp`` with ``cfg`` (and its repeats, aggregated); checkpoints under ``out_dir``."""
    ckpt = out_dir / "checkpoints"
    if ckpt.exists() and not run.resume:
        shutil.rmtree(ckpt)
    ctx = RunContext(
        seed=run.seed,
        quick=run.quick,
        out_dir=out_dir,
        workers=run.workers,
        address=run.address,
        progress=run.progress,
        checkpoint_dir=ckpt,
        resume=run.resume,
        compute=run.compute,
    )
    result = exp.run(cfg, ctx)
    per_repeat: list[ExperimentResult] = [result]
    if run.repeats > 1:
        jobs = [
            (
                name,
                to_mapping(cfg),
                derive_seed(run.seed, "repeat", i),
                run.quick,
                run.compute.value,
            )
            for i in range(1, run.repeats)
        ]
        per_repeat += pmap(
            _one_repeat,
            jobs,
            workers=run.workers,
            address=run.address,
            desc="repeats",
            progress=run.progress,
            checkpoint_dir=ckpt,
        )
        labels = list(result.runs)
        agg = {
            lab: metrics.aggregate([r.runs[lab] for r in per_repeat if lab in r.runs])
            for lab in labels
        }
        values = {
            lab: [r.runs[lab]["euclidean_error_mean_m"] for r in per_repeat]
            for lab in labels
            if all(
                isinstance(r.runs.get(lab, {}).get("euclidean_error_mean_m"), int | float)
                for r in per_repeat
            )
        }
        if values:
            result.figures["repeats_boxplot"] = plots.boxplot(
                {name: values},
                ylabel="mean Euclidean error [m]",
                title=f"{name}: {run.repeats} repeats",
            )
        result = replace(result, runs=agg)
    return result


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
    the controller's computation timing (:func:`aerolearn.experiments.metrics.compute_summary`:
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
            out[label] = metrics.reliability(result.logs[label])
    for label, lg in result.logs.items():
        if label not in out:
            out[label] = metrics.reliability(lg)
    return out


def _worst_at_bound(rel: Any) -> tuple[str, float] | None:
    flat = metrics.flat_reliability(rel)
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
        flat = metrics.flat_reliability(r)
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
        own = metrics.reliability_notes(label, r)
        notes += own
        timing = any("overran" in n or "deadline" in n for n in own)
        if timing and label in result.logs:
            load = metrics.machine_load_note(label, result.logs[label].meta)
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


def _cell(text: str) -> str:
    """A Markdown table cell: ``|`` (as in ``mean |z error|``) would end the cell."""
    return str(text).replace("|", "\\|")


def _fmt_scalar(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return "–" if v is None else str(v)
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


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
            label: r if "metrics" not in r else metrics.flat_reliability(r)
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
