"""Run a named experiment: its configuration resolved, its repeats and its ``--beside`` twin flown,
its report written (:mod:`aerolearn.experiments.report`).

A run holds the lock file ``.aerolearn.lock`` of its output directory for its whole length, so a
second run on the same directory is refused (naming the first one's process id) before it touches
anything there; finished repeats are checkpointed under ``DIR/checkpoints``.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from aerolearn.atomic import file_lock
from aerolearn.config import from_mapping, load_toml, merge, to_mapping
from aerolearn.errors import ConfigError
from aerolearn.experiments import aggregation, plots
from aerolearn.experiments.base import ExperimentResult, FailurePolicy, RunContext, failed_runs
from aerolearn.experiments.catalog import get
from aerolearn.experiments.report import write_report
from aerolearn.interfaces import ComputeTiming
from aerolearn.parallel import derive_seed, pmap
from aerolearn.scenarios import with_profile
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import compute_timing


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
            lab: aggregation.aggregate([r.runs[lab] for r in per_repeat if lab in r.runs])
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
