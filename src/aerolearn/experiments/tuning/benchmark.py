"""``tuning/benchmark``: thesis Tables 6.2-6.5, active exploration vs random (eps = 1), the heuristic
on/off, and Optuna TPE at equal budgets."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.tuning.calibrate import read_kappa
from aerolearn.experiments.tuning.sessions import (
    BenchmarkConfig,
    Setting,
    _db,
    _keep_db,
    _spec,
    _world_note,
    summarize_sessions,
)
from aerolearn.experiments.tuning.train_model import resolve_model
from aerolearn.parallel import derive_seed, pmap
from aerolearn.tuning.episodes import tuning_world
from aerolearn.tuning.exploration import Budget, SessionResult, budget_prefix
from aerolearn.tuning.stats import bootstrap_ratio, distinct_positive
from aerolearn.tuning.tuner import Plant, SessionSpec, session_task, vehicle_of

_TRIAL_KEYS = ("trials_to_first_median", "trials_to_5th_median", "trials_to_10th_median")


_THESIS_64 = {100: ("1.4", "0.2"), 500: ("12.7", "1"), 1000: ("15.5", "1.3")}


_THESIS_63 = {100: ("7", "8"), 500: ("2", "4"), 1000: ("1", "1")}


_THESIS_62 = {100: "10", 500: "7", 1000: "7"}


@register
class Benchmark(Experiment):
    """``tuning/benchmark``: Tables 6.2–6.5 plus the TPE baseline on the DNN plant."""

    name = "tuning/benchmark"
    description = (
        "Ch. 6 Tables 6.2-6.5: active exploration vs random (eps=1), heuristic on/off, Optuna TPE."
    )
    config_cls = BenchmarkConfig

    def quick_config(self, cfg: BenchmarkConfig) -> BenchmarkConfig:
        return replace(cfg, episodes=(20,), sessions=2, scaling_sessions=2, scaling_episodes=5)

    def run(self, cfg: BenchmarkConfig, ctx: RunContext) -> ExperimentResult:
        calibrated: dict[str, Any] = {}
        source = cfg.calibration
        if source:
            kappa, calibrated = read_kappa(source)
            # the sessions' grading carries the calibration's kappa from here on
            cfg = replace(cfg, calibration="", grading=replace(cfg.grading, kappa=kappa))
        model = (
            resolve_model(cfg.model, ctx, cfg.vehicle, cfg.modes.profile)
            if cfg.plant is Plant.DNN
            else Path("-")
        )
        db = _db(ctx)
        budgets = sorted(set(cfg.episodes))
        flown = [budgets[-1]] if cfg.shared_budgets else budgets
        specs = [
            _spec(s, n, i, cfg, db, model, ctx.seed)
            for n in flown
            for s in cfg.settings
            for i in range(cfg.sessions)
        ]
        t0 = time.perf_counter()
        results = pmap(session_task, specs, ctx.workers, ctx.address, "sessions", ctx.progress)
        wall = time.perf_counter() - t0
        _keep_db(ctx)
        runs: dict[str, dict[str, Any]] = {}
        extra: dict[str, Any] = {
            "wall_s": wall,
            "workers": ctx.workers,
            "model": str(model),
            "plant": tuning_world(vehicle_of(cfg.vehicle), cfg.modes).meta(),
            "kappa": cfg.grading.kappa,
            "calibration": source,
        }
        per_session: dict[str, list[float]] = {}
        for n in budgets:
            for s in cfg.settings:
                src = budgets[-1] if cfg.shared_budgets else n
                budget = Budget.TRIALS if s is Setting.TPE else cfg.budget
                rs = [
                    SessionResult(r.name, budget_prefix(r.episodes, n, budget))
                    for sp, r in zip(specs, results, strict=True)
                    if sp.name.startswith(f"{s}_{src}_")
                ]
                summ = summarize_sessions(rs, n if budget is Budget.TRIALS else None)
                runs[f"{s}_{n}"] = summ
                per_session[f"{s}_{n}"] = [float(len(distinct_positive(r.episodes))) for r in rs]
                for k, v in summ.items():
                    extra[f"{s}_{n}.{k}"] = v
            a, r = per_session.get(f"active_{n}"), per_session.get(f"random_{n}")
            if a is not None and r is not None:
                ratio, lo, hi = bootstrap_ratio(a, r, seed=derive_seed(ctx.seed, "bootstrap", n))
                extra[f"ratio_active_random_{n}"] = ratio
                extra[f"ratio_active_random_{n}_ci_low"] = lo
                extra[f"ratio_active_random_{n}_ci_high"] = hi
        best = max((e for r in results for e in r.table), key=lambda e: e.grade, default=None)
        extra["best_weights"] = best.weights if best else None
        extra["best_grade"] = best.grade if best else None
        flight_s = sum(e.wall_s for r in results for e in r.episodes)
        notes = [
            f"{len(specs)} sessions, {flight_s:.0f} s of episode time summed over them, in "
            f"{wall:.0f} s of wall time with {ctx.workers} worker(s)"
            + (f" at {ctx.address}" if ctx.address else "")
            + " (a resumed run's wall time covers only what it flew).",
            "BO baseline: Optuna TPE (integer search space, cheap per trial, robust to the "
            "-G_max cliff of failed sets, which a GP-based BoTorch model would smooth over).",
            _world_note(cfg.modes, cfg.plant),
        ]
        if calibrated:
            notes.append(
                f"Difficulty: Table 6.1 times kappa = {cfg.grading.kappa:.4g}, read from the "
                f"calibration {source} ({calibrated.get('draws', math.nan):.0f} random "
                f"draws, p0 = {100 * calibrated.get('p0', math.nan):.3g} %, decay cap "
                f"{calibrated.get('cap_sets', math.nan):.1f} sets)."
            )
            if calibrated.get("model") and calibrated["model"] != str(model):
                notes.append(
                    f"The calibration flew the model {calibrated['model']}, the benchmark "
                    f"{model}: kappa was fixed on another plant."
                )
        elif cfg.grading.kappa != 1.0:
            notes.append(f"Difficulty: Table 6.1 times kappa = {cfg.grading.kappa:.4g}.")
        if cfg.shared_budgets and len(budgets) > 1:
            notes.append(
                f"Budgets {', '.join(map(str, budgets[:-1]))} are the first episodes of the "
                f"{budgets[-1]}-episode sessions: exactly the sessions those budgets fly with the "
                "same seeds, so the rows are the same sessions cut short, not independent batches "
                "(set shared_budgets = false for independent batches)."
            )
        if cfg.budget is Budget.FAILED:
            notes.append(
                "Budget counts only negatively graded trials (Algorithm 1's listing taken "
                "literally); TPE counts every trial."
            )
        if cfg.scaling_sessions:
            sc = _scaling(cfg, ctx, model)
            extra.update({f"scaling.{k}": v for k, v in sc.items()})
            if sc:
                notes.append(
                    f"Scaling: {cfg.scaling_sessions} sessions of {cfg.scaling_episodes} episodes "
                    f"took {sc['wall_1_worker_s']:.1f} s on 1 worker and "
                    f"{sc['wall_n_workers_s']:.1f} s on {sc['workers']:.0f} "
                    f"({sc['speedup']:.2f}x; wall time, Ray already started)."
                )
            else:
                notes.append("Scaling not measured: it needs --workers > 1 or --address.")
        return ExperimentResult(
            runs=runs,
            extra=extra,
            thesis=_benchmark_thesis_rows(runs, budgets, extra),
            notes=notes,
            figures={"positive_sets": _positive_sets_figure(specs, results, cfg, budgets)},
        )


def _positive_sets_figure(
    specs: list[SessionSpec], results: list[SessionResult], cfg: BenchmarkConfig, budgets: list[int]
) -> Any:
    """Positive sets found against episodes: mean (line) and range (band) over each setting's
    sessions of the largest budget, the budgets marked; the right axis gives the tolerance factor
    (6.8) they imply."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    top = 0.0
    for s in cfg.settings:
        rs = [
            r
            for sp, r in zip(specs, results, strict=True)
            if sp.name.startswith(f"{s}_{budgets[-1]}_")
        ]
        n = min(len(r.episodes) for r in rs)
        cum = np.array([np.cumsum([e.positive for e in r.episodes[:n]]) for r in rs], float)
        x = np.arange(1, n + 1)
        (line,) = ax.plot(x, cum.mean(axis=0), label=f"{s} (mean of {len(rs)})")
        ax.fill_between(x, cum.min(axis=0), cum.max(axis=0), color=line.get_color(), alpha=0.15)
        top = max(top, float(cum.max()))
    if cfg.budget is Budget.TRIALS:
        for n in budgets:
            ax.axvline(n, color="0.6", lw=0.8, ls="--")
        ax.set_xlabel("trial")
    else:  # a budget of failed trials ends each session at its own trial count
        ax.set_xlabel("trial (the budgets count failed trials only; not marked)")
    ax.set_ylabel("positively graded sets N_w")
    ax.set_ylim(0, max(1.0, 1.1 * top))
    ax.legend(loc="lower right")
    right = ax.secondary_yaxis(
        "right",
        functions=(
            lambda nw: np.exp(-np.asarray(nw, float) / cfg.grading.decay),
            lambda f: -cfg.grading.decay * np.log(np.clip(np.asarray(f, float), 1e-9, None)),
        ),
    )
    right.set_ylabel(f"tolerance factor exp(-N_w / {cfg.grading.decay:g}) (6.8)")
    ax.set_title("positive sets per session (band: min-max over sessions)")
    fig.tight_layout()
    return fig


def _scaling(cfg: BenchmarkConfig, ctx: RunContext, model: Path) -> dict[str, float]:
    """Wall time of ``cfg.scaling_sessions`` active sessions on 1 worker and on ``ctx.workers``.

    Both runs fly the same sessions into fresh scratch stores (nothing is resumed); the
    ``ctx.workers`` run goes second, on the Ray that the benchmark started. Empty if only one
    worker is available.
    """
    import tempfile

    if ctx.workers <= 1 and not ctx.address:
        return {}
    out: dict[str, float] = {"sessions": float(cfg.scaling_sessions), "workers": ctx.workers}
    with tempfile.TemporaryDirectory(prefix="aerolearn-scaling-") as tmp:
        for key, workers, address in (
            ("1_worker", 1, None),
            ("n_workers", ctx.workers, ctx.address),
        ):
            db = Path(tmp) / f"{key}.sqlite"
            specs = [
                _spec(
                    Setting.ACTIVE, cfg.scaling_episodes, i, cfg, db, model, ctx.seed, f"scale_{i}"
                )
                for i in range(cfg.scaling_sessions)
            ]
            t0 = time.perf_counter()
            res = pmap(session_task, specs, workers, address, f"scaling, {workers} worker(s)",
                       ctx.progress)  # fmt: skip
            out[f"wall_{key}_s"] = time.perf_counter() - t0
            out[f"episodes_per_s_{key}"] = sum(len(r.episodes) for r in res) / out[f"wall_{key}_s"]
    out["speedup"] = out["wall_1_worker_s"] / out["wall_n_workers_s"]
    return out


_THESIS_65 = {
    100: ("10.52 / 10.76", "7.18 / 7.18"),
    500: ("9.08 / 10.21", "8.64 / 9.21"),
    1000: ("9.01 / 10.29", "8.64 / 9.17"),
}


def _benchmark_thesis_rows(
    runs: dict[str, dict[str, Any]], budgets: list[int], extra: dict[str, Any] | None = None
) -> list[ThesisRow]:
    """Tables 6.2–6.5 of the thesis beside the benchmark's numbers (distinct positive sets; the
    positive episodes in brackets where they differ)."""
    rows: list[ThesisRow] = []
    ex = extra or {}
    for n in budgets:
        a, r = runs.get(f"active_{n}"), runs.get(f"random_{n}")
        if a and r and n in _THESIS_64:
            am, rm = a["positive_sets_distinct_mean"], r["positive_sets_distinct_mean"]
            ratio = am / rm if rm else math.inf
            ours = f"{am:.1f} / {rm:.1f} ({ratio:.2f}x"
            if f"ratio_active_random_{n}_ci_low" in ex:
                ours += (
                    f", 95 % bootstrap {ex[f'ratio_active_random_{n}_ci_low']:.2f}"
                    f"-{ex[f'ratio_active_random_{n}_ci_high']:.2f}"
                )
            ours += ")"
            if (a["positive_sets_mean"], r["positive_sets_mean"]) != (am, rm):
                ours += (
                    f"; positive episodes {a['positive_sets_mean']:.1f} / "
                    f"{r['positive_sets_mean']:.1f}"
                )
            rows += [
                ThesisRow(
                    f"T6.4 positive sets, {n} ep. (eps 0.5 / 1), mean (distinct sets)",
                    f"{_THESIS_64[n][0]} / {_THESIS_64[n][1]}",
                    ours,
                ),
                ThesisRow(
                    f"T6.3 failed sessions, {n} ep. (eps 0.5 / 1)",
                    f"{_THESIS_63[n][0]} / {_THESIS_63[n][1]}",
                    f"{a['empty_sessions']:.0f} / {r['empty_sessions']:.0f}",
                ),
                ThesisRow(
                    f"T6.5 grade mean / max, {n} ep., eps 0.5 | eps 1",
                    f"{_THESIS_65[n][0]} | {_THESIS_65[n][1]}",
                    f"{a['grade_mean']:.2f} / {a['grade_max']:.2f} | "
                    f"{r['grade_mean']:.2f} / {r['grade_max']:.2f}",
                ),
                ThesisRow(
                    f"trials to the 1st / 5th / 10th set, {n} ep., KM median, eps 0.5 | eps 1",
                    "-",
                    " / ".join(f"{a[k]:.0f}" for k in _TRIAL_KEYS)
                    + " | "
                    + " / ".join(f"{r[k]:.0f}" for k in _TRIAL_KEYS),
                ),
            ]
        nh = runs.get(f"no_heuristic_{n}")
        if nh and a and n in _THESIS_62:
            rows.append(
                ThesisRow(
                    f"T6.2 failed sessions, {n} ep. (no heuristic / heuristic)",
                    f"{_THESIS_62[n]} / {_THESIS_63[n][0]}",
                    f"{nh['failed_sessions']:.0f} / {a['failed_sessions']:.0f}",
                )
            )
        t = runs.get(f"tpe_{n}")
        if t:
            rows.append(
                ThesisRow(
                    f"TPE distinct positive sets, {n} ep., mean / max (empty sessions)",
                    "-",
                    f"{t['positive_sets_distinct_mean']:.1f} / "
                    f"{t['positive_sets_distinct_max']:.0f} ({t['empty_sessions']:.0f})",
                )
            )
    return rows
