"""Chapter 6 experiments: the DNN robot model, the tuning benchmark, fine-tuning and evaluation.

* ``tuning/train-model``: physics-plant flights at 50 Hz -> dataset -> the five-lane DNN;
* ``tuning/calibrate``: random draws flown through the three modes at ``N_w = 0``; the pass rate
  ``p0(kappa)`` of Table 6.1 times a uniform factor and the ``kappa`` the benchmark then reads;
* ``tuning/benchmark``: Tables 6.2–6.5 (heuristic on/off, eps 0.5 vs 1, episode budgets, 10
  sessions each) plus Optuna TPE at equal budgets, every session on the DNN plant;
* ``tuning/fine-tune``: positive sets re-graded on the physics plant with battery sag, command
  delay and motor lag, then 30 episodes with eps = 0, lambda = 10 % there;
* ``tuning/evaluate``: the best ten sets on hover and sequential setpoints, DNN and physics plant.

Every flight flies in the world of the plant profile (:mod:`aerolearn.sim.profile`; ``--profile``):
``profile`` of ``tuning/train-model`` for the DNN's training flights, ``modes.profile``
(:class:`~aerolearn.tuning.episodes.FlightModesConfig`) for the graded episodes and for the
training flights of a model the experiment trains itself. On ``flight`` (the default) the physics
plant has the vehicle's mismatches, the controller sees the sensing setup's estimate, the DNN is
trained on that estimate and the physics-plant episodes are graded on it; on ``ideal`` everything
flies as before the profiles. ``metrics.json`` records the world as ``extra["plant"]``.

Sessions are stored in SQLite under the run's checkpoint directory as they go (``--resume`` picks
an interrupted run up) and copied beside the report at the end (``--resume`` of a finished run
starts from that copy, so a report can be rewritten without flying again); sessions run in
parallel on Ray (``--workers``, ``--address``).
"""

from __future__ import annotations

import enum
import json
import math
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import write_bytes
from aerolearn.config import as_enum, from_mapping, require
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
)
from aerolearn.parallel import derive_seed, pmap
from aerolearn.sim.disturbances import BatterySag, CommandDelay, MotorLag
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning import calibration as cal
from aerolearn.tuning.data import training_world
from aerolearn.tuning.episodes import (
    FlightModesConfig,
    fly_model,
    fly_physics,
    mode_flight,
    tuning_world,
)
from aerolearn.tuning.exploration import (
    Budget,
    Episode,
    ExplorationConfig,
    SearchSpace,
    SessionResult,
    SessionStore,
    budget_prefix,
    propose,
    run_session,
)
from aerolearn.tuning.grading import FlightMode, GradingConfig
from aerolearn.tuning.model import DnnModel, DnnPlant
from aerolearn.tuning.nmpc import TunedNmpc, WeightSet
from aerolearn.tuning.stats import (
    binomial_interval,
    bootstrap_ratio,
    distinct_positive,
    kaplan_meier_median,
    trials_to,
)
from aerolearn.tuning.training import TrainModelConfig, quick_train_config, train_dnn
from aerolearn.tuning.tuner import (
    DrawSpec,
    Method,
    PhysicsEvaluator,
    Plant,
    SessionSpec,
    draws_task,
    session_task,
    vehicle_of,
)

#: where ``tuning/train-model`` writes its checkpoint by default
DEFAULT_MODEL = Path("runs") / "tuning-train-model" / "model.pt"


@register
class TrainModel(Experiment):
    """``tuning/train-model``: the DNN robot model of thesis §6.4.1."""

    name = "tuning/train-model"
    description = (
        "Ch. 6: physics-plant flight data at 50 Hz and the five-lane DNN robot model (Fig. 6.1)."
    )
    config_cls = TrainModelConfig

    def quick_config(self, cfg: TrainModelConfig) -> TrainModelConfig:
        return quick_train_config(cfg)

    def run(self, cfg: TrainModelConfig, ctx: RunContext) -> ExperimentResult:
        import matplotlib.pyplot as plt

        t0 = time.perf_counter()
        model = train_dnn(cfg, ctx.out_dir, derive_seed(ctx.seed, "data"), ctx.progress)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.semilogy(model.history["train_loss"], label="train")
        ax.semilogy(model.history["val_loss"], label="validation")
        ax.set_xlabel("epoch")
        ax.set_ylabel("standardized MSE")
        ax.legend()
        m = dict(model.metrics)
        m["wall_s"] = time.perf_counter() - t0
        extra = {**m, "dataset_hash": model.dataset_hash, "model": str(ctx.out_dir / "model.pt")}
        if not (cfg.csv or cfg.logs):
            extra["plant"] = _training_plant(cfg)
        return ExperimentResult(
            runs={"dnn": m},
            figures={"learning_curves": fig},
            extra=extra,
            thesis=[
                ThesisRow("training samples", "510,000 (real robot)", f"{m['train_samples']:.0f}"),
                ThesisRow("epochs", "6500", f"{m['epochs']:.0f} (early stopping)"),
                ThesisRow(
                    "open-loop position error after 2 s",
                    "not reported",
                    f"{100 * m['open_loop_pos_err_2s']:.1f} cm (p90 "
                    f"{100 * m['open_loop_pos_err_2s_p90']:.1f} cm)",
                ),
            ],
            notes=[
                _data_note(cfg, ctx.out_dir),
                "Targets are state increments; positions enter relative to the current one.",
            ],
        )


def _training_plant(cfg: TrainModelConfig) -> dict[str, Any]:
    """The world of the training flights (``extra["plant"]``)."""

    return training_world(vehicle_of(cfg.vehicle), cfg.profile).meta()


def _data_note(cfg: TrainModelConfig, out_dir: Path) -> str:
    if cfg.logs:
        extra = out_dir / "dataset-notes.txt"
        how = extra.read_text().strip().replace("\n", "; ") if extra.is_file() else ""
        return f"Data: the flight logs {', '.join(cfg.logs)} at 50 Hz ({how})."
    if cfg.csv:
        return f"Data: the user table {cfg.csv} (50 Hz)."
    seen = (
        "the sensing setup's estimate the NMPC saw (not the true state)"
        if cfg.profile is PlantProfile.FLIGHT
        else "the exact state"
    )
    return (
        "Data: the ch. 6 NMPC (pre-tuned set or random sets of (6.4)) on the physics "
        f"plant of the '{cfg.profile.value}' profile over random setpoints with Gaussian command "
        f"excitation, 50 Hz; the dataset holds {seen}."
    )


def resolve_model(
    path: str,
    ctx: RunContext,
    vehicle: str = "quad-micro",
    profile: PlantProfile = PlantProfile.FLIGHT,
) -> Path:
    """The DNN checkpoint to use: ``path``, else the default train-model output, else train one
    (its training flights in the world of ``profile``)."""
    if path:
        return Path(path)
    if DEFAULT_MODEL.exists():
        return DEFAULT_MODEL
    cfg = TrainModelConfig(vehicle=vehicle, profile=profile)
    if ctx.quick:
        cfg = TrainModel().quick_config(cfg)
    train_dnn(cfg, ctx.out_dir / "dnn", derive_seed(ctx.seed, "data"), ctx.progress)
    return ctx.out_dir / "dnn" / "model.pt"


def _db(ctx: RunContext) -> Path:
    """The run's session store. A ``--resume`` of a finished run (its checkpoints removed) starts
    from the ``sessions.sqlite`` kept beside the report, so no finished session is flown again."""
    root = ctx.checkpoint_dir or ctx.out_dir
    root.mkdir(parents=True, exist_ok=True)
    db = root / "sessions.sqlite"
    kept = ctx.out_dir / "sessions.sqlite"
    if ctx.resume and not db.exists() and kept.exists() and kept.resolve() != db.resolve():
        shutil.copy2(kept, db)
    return db


def _keep_db(ctx: RunContext) -> None:
    src = _db(ctx)
    if src.exists() and src.parent != ctx.out_dir:
        shutil.copy2(src, ctx.out_dir / "sessions.sqlite")


class Setting(enum.StrEnum):
    """A benchmark setting (the columns of Tables 6.2–6.5 and the BO baseline)."""

    #: Algorithm 1, eps 0.5, lambda 20 %, x/y heuristic (the thesis's choice)
    ACTIVE = "active"
    #: eps 1 with the heuristic: the thesis's random search
    RANDOM = "random"
    #: eps 0.5 without the x/y heuristic (Table 6.2)
    NO_HEURISTIC = "no_heuristic"
    #: Optuna TPE with the heuristic
    TPE = "tpe"


#: each setting's epsilon
SETTING_EPSILON = {
    Setting.ACTIVE: 0.5,
    Setting.RANDOM: 1.0,
    Setting.NO_HEURISTIC: 0.5,
    Setting.TPE: 0.5,
}


@dataclass(frozen=True)
class BenchmarkConfig:
    """Tables 6.2–6.5 and the BO baseline.

    Attributes
    ----------
    episodes : episode budgets (thesis 100, 500, 1000)
    sessions : sessions per setting (thesis 10)
    settings : :class:`Setting` values: ``active`` (eps 0.5, heuristic), ``random`` (eps 1,
        heuristic), ``no_heuristic`` (eps 0.5 without the x/y heuristic), ``tpe`` (Optuna TPE,
        heuristic)
    lam : neighbourhood radius (thesis 0.2)
    model : DNN checkpoint (default: ``runs/tuning-train-model/model.pt`` or train one)
    vehicle : vehicle name or TOML
    modes, grading : flight modes and grading
    plant : :class:`~aerolearn.tuning.tuner.Plant`: ``dnn`` (the thesis: sessions on the DNN
        plant) or ``physics``
    budget : what an episode budget counts: every trial (default) or, as Algorithm 1's listing
        reads literally, only the negatively graded ones (:class:`Budget`; not for TPE)
    shared_budgets : fly each setting's sessions once, at the largest budget, and take the
        smaller budgets as their first episodes (:func:`~aerolearn.tuning.exploration.budget_prefix`:
        exactly the sessions a smaller budget would fly with the same seeds); otherwise every
        budget flies its own sessions with their own seeds (the thesis's batches)
    scaling_sessions, scaling_episodes : after the benchmark, this many extra active sessions of
        this many episodes are flown on 1 worker and again on ``--workers`` (or ``--address``),
        into a scratch store, and the report gives the speed-up (0: not measured)
    space : the search space (6.4) of every setting (:class:`SearchSpace`; ``[space]`` in TOML)
    calibration : a ``tuning/calibrate`` run (its output directory or ``metrics.json``) whose
        ``kappa`` scales Table 6.1 for every session (:func:`read_kappa`; ``grading.kappa`` must
        then stay 1): the difficulty comes from random draws alone, never from a benchmark
    """

    episodes: tuple[int, ...] = (100, 500, 1000)
    sessions: int = 10
    settings: tuple[Setting, ...] = tuple(Setting)
    lam: float = 0.2
    model: str = ""
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    plant: Plant = Plant.DNN
    budget: Budget = Budget.TRIALS
    shared_budgets: bool = True
    scaling_sessions: int = 4
    scaling_episodes: int = 50
    space: SearchSpace = field(default_factory=SearchSpace)
    calibration: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", as_enum(Plant, self.plant, "plant"))
        require(
            not self.calibration or self.grading.kappa == 1.0,
            "grading.kappa",
            "must stay 1 when calibration gives kappa",
        )
        settings = tuple(as_enum(Setting, v, f"settings[{i}]") for i, v in enumerate(self.settings))
        object.__setattr__(self, "settings", settings)
        require(self.scaling_sessions >= 0, "scaling_sessions", "must be >= 0 (0: not measured)")
        require(self.scaling_episodes >= 1, "scaling_episodes", "must be >= 1")
        require(all(e >= 1 for e in self.episodes), "episodes", "must be >= 1")
        require(self.sessions >= 1, "sessions", "must be >= 1")
        require(len(set(settings)) == len(settings), "settings", "lists a setting twice")


def _spec(
    setting: str,
    episodes: int,
    i: int,
    cfg: BenchmarkConfig,
    db: Path,
    model: Path,
    seed: int,
    name: str = "",
) -> SessionSpec:
    setting = Setting(setting)
    eps = SETTING_EPSILON[setting]
    keys = (setting, i) if cfg.shared_budgets else (setting, episodes, i)
    ex = ExplorationConfig(
        episodes=episodes,
        epsilon=eps,
        lam=cfg.lam,
        heuristic=setting is not Setting.NO_HEURISTIC,
        seed=derive_seed(seed, *keys),
        budget=cfg.budget,
        space=cfg.space,
    )
    return SessionSpec(
        name or f"{setting}_{episodes}_{i}",
        str(db),
        str(model),
        cfg.vehicle,
        ex,
        Method.TPE if setting is Setting.TPE else Method.ACTIVE,
        cfg.modes,
        cfg.grading,
        cfg.plant,
    )


#: the distinct positive sets whose trial counts the benchmark reports (Kaplan–Meier medians)
TRIALS_TO = (1, 5, 10)


def summarize_sessions(results: list[SessionResult], budget: int | None = None) -> dict[str, float]:
    """Across sessions: positive episodes and distinct positive sets (mean/max), empty sessions,
    Kaplan–Meier medians of the trials to the 1st, 5th and 10th distinct positive set (``inf``:
    not reached by half of the sessions; each session censored at its own trials, or at
    ``budget``), pooled grades of the distinct sets, episodes/s."""
    pos = [len(r.table) for r in results]
    sets = [distinct_positive(r.episodes) for r in results]
    n_sets = [len(d) for d in sets]
    grades = [e.grade for d in sets for e in d]
    wall = [sum(e.wall_s for e in r.episodes) for r in results]
    n_ep = sum(len(r.episodes) for r in results)
    out = {
        "sessions": float(len(results)),
        "positive_sets_mean": float(np.mean(pos)),
        "positive_sets_max": float(np.max(pos)),
        "positive_sets_distinct_mean": float(np.mean(n_sets)),
        "positive_sets_distinct_max": float(np.max(n_sets)),
        "failed_sessions": float(sum(p == 0 for p in pos)),
        "empty_sessions": float(sum(p == 0 for p in n_sets)),
        "grade_mean": float(np.mean(grades)) if grades else math.nan,
        "grade_max": float(np.max(grades)) if grades else math.nan,
        "session_wall_s_mean": float(np.mean(wall)),
        "episodes_per_s": float(n_ep / sum(wall)) if sum(wall) > 0 else math.nan,
    }
    for k in TRIALS_TO:
        med = kaplan_meier_median(
            [trials_to(r.episodes, k) for r in results],
            [float(budget if budget is not None else len(r.episodes)) for r in results],
        )
        key = "trials_to_first_median" if k == 1 else f"trials_to_{k}th_median"
        out[key] = float(med)
    return out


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


def _world_note(modes: FlightModesConfig, plant: Plant | None = None) -> str:
    """Which world the episodes flew in (a report note)."""
    if modes.profile is PlantProfile.IDEAL:
        return (
            "World: the 'ideal' plant profile (the plant as the NMPC models it, graded on the "
            "true state)."
        )
    on = {
        Plant.DNN: "the DNN plant (trained on the estimates), the controller seeing the sensing "
        "setup's noise",
        Plant.PHYSICS: "the physics plant with the vehicle's mismatches, graded on the estimate",
        None: "the physics plant with the vehicle's mismatches and the DNN plant, graded on the "
        "estimate",
    }[plant]
    return f"World: the 'flight' plant profile (extra.plant): episodes on {on}."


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


@dataclass(frozen=True)
class CalibrateConfig:
    """The difficulty of the benchmark, fixed on random draws alone (issue #22).

    Attributes
    ----------
    draws : random draws K (``eps = 1``, the benchmark's random search; their seeds are derived
        from ``("calibrate", k)``, disjoint from every benchmark session's)
    target_p0 : the pass rate the rule aims at (:func:`~aerolearn.tuning.calibration.choose_kappa`:
        ``ceil(target_p0 K)`` draws pass; default 0.3 %, the middle of the band)
    p0_band : the band ``p0(kappa)`` must lie in (the thesis: one set per 500 random trials,
        0.1-0.5 %)
    min_cap_sets : the least decay cap (6.8), ``-decay ln(r_min / kappa)``, the chosen kappa must
        leave, sets
    heuristic : draw as the benchmark's random search does, with the x/y heuristic
    chunk : draws per task (``--workers`` fly the chunks in parallel)
    model, vehicle, modes, plant, space : the benchmark's (the same model file and world)
    grading : its grading (``kappa`` must be 1: it is what this experiment fixes)
    """

    draws: int = 2000
    target_p0: float = 0.003
    p0_band: tuple[float, float] = (0.001, 0.005)
    min_cap_sets: float = 15.0
    heuristic: bool = True
    chunk: int = 50
    model: str = ""
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    plant: Plant = Plant.DNN
    space: SearchSpace = field(default_factory=SearchSpace)

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", as_enum(Plant, self.plant, "plant"))
        require(self.draws >= 1, "draws", "must be >= 1")
        require(0 < self.target_p0 < 1, "target_p0", "must be in (0, 1)")
        lo, hi = self.p0_band
        require(0 <= lo < hi <= 1, "p0_band", "must be 0 <= low < high <= 1")
        require(self.min_cap_sets >= 0, "min_cap_sets", "must be >= 0 (sets)")
        require(self.chunk >= 1, "chunk", "must be >= 1")
        require(self.grading.kappa == 1.0, "grading.kappa", "must be 1 (calibrate fixes it)")


def calibration_draws(cfg: CalibrateConfig, seed: int) -> np.ndarray:
    """The ``cfg.draws`` random integer sets (K, 10) of the calibration: random search's draws
    (:func:`~aerolearn.tuning.exploration.propose` with ``eps = 1``) of a session seeded with
    ``derive_seed(seed, "calibrate")``."""
    ex = ExplorationConfig(
        episodes=cfg.draws,
        epsilon=1.0,
        heuristic=cfg.heuristic,
        seed=derive_seed(seed, "calibrate"),
        space=cfg.space,
    )
    return np.array([propose(ex, k, None)[0] for k in range(cfg.draws)], dtype=int)


def read_kappa(path: str | Path) -> tuple[float, dict[str, Any]]:
    """``kappa`` from a ``tuning/calibrate`` run (its output directory or ``metrics.json``), and
    that run's ``extra``.

    Raises
    ------
    ValueError : not a calibration, or its kappa is not finite (no draw passed)
    """
    p = Path(path)
    p = p / "metrics.json" if p.is_dir() else p
    doc = json.loads(p.read_text())
    if doc.get("experiment") != Calibrate.name:
        raise ValueError(
            f"calibration: {p} is a {doc.get('experiment')!r} run, not {Calibrate.name}"
        )
    k = doc.get("extra", {}).get("kappa")
    if not isinstance(k, int | float) or not math.isfinite(k) or k <= 0:
        raise ValueError(f"calibration: {p} has no finite kappa (no random draw passed)")
    return float(k), doc["extra"]


def _chunks(n: int, size: int) -> list[range]:
    return [range(a, min(n, a + size)) for a in range(0, n, size)]


@register
class Calibrate(Experiment):
    """``tuning/calibrate``: the pass rate of random draws against a uniform tolerance factor."""

    name = "tuning/calibrate"
    description = (
        "Ch. 6 (issue #22): K random sets flown through the three modes at N_w = 0; p0(kappa) of "
        "Table 6.1 times kappa, and the kappa that puts p0 in 0.1-0.5 %."
    )
    config_cls = CalibrateConfig

    def quick_config(self, cfg: CalibrateConfig) -> CalibrateConfig:
        # 12 draws cannot resolve 0.3 %: the quick run aims at a quarter of them passing
        return replace(cfg, draws=12, chunk=6, target_p0=0.25)

    def run(self, cfg: CalibrateConfig, ctx: RunContext) -> ExperimentResult:
        model = (
            resolve_model(cfg.model, ctx, cfg.vehicle, cfg.modes.profile)
            if cfg.plant is Plant.DNN
            else Path("-")
        )
        ints = calibration_draws(cfg, ctx.seed)
        weights = np.array([cfg.space.weights(n) for n in ints])
        chunks = _chunks(cfg.draws, cfg.chunk)
        specs = [
            DrawSpec(
                tuple(tuple(float(v) for v in weights[i]) for i in c),
                str(model),
                cfg.vehicle,
                cfg.modes,
                cfg.grading,
                cfg.plant,
            )
            for c in chunks
        ]
        t0 = time.perf_counter()
        done = _cached_chunks(specs, ctx)
        wall = time.perf_counter() - t0
        values = np.concatenate([d[0] for d in done]) if done else np.zeros((0, 3, 13))
        status = [st for d in done for st in d[1]]
        draw_wall = np.array([w for d in done for w in d[2]])
        import io

        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            ints=ints,
            weights=weights,
            values=values,
            status=np.array(status, dtype=str).reshape(len(status), 3),
            wall_s=draw_wall,
            labels=np.array(cal.LABELS),
        )
        write_bytes(ctx.out_dir / "draws.npz", buf.getvalue())

        ratios = cal.worst_ratios(values)
        k_star = cal.choose_kappa(ratios, cfg.target_p0)
        n = len(ratios)
        finite = math.isfinite(k_star)
        p0 = float(cal.pass_rate(ratios, k_star)) if finite else 0.0
        lo, hi = binomial_interval(round(p0 * n), n)
        cap = cal.cap_sets(ratios, k_star, cfg.grading.decay) if finite else -math.inf
        p1 = float(cal.pass_rate(ratios, 1.0))
        lo1, hi1 = binomial_interval(round(p1 * n), n)
        rej = cal.rejections(values, k_star if finite else 1.0)
        sole = cal.sole_rejections(values, k_star if finite else 1.0)
        worst = int(np.argmax(rej))
        in_band = cfg.p0_band[0] <= p0 <= cfg.p0_band[1]
        cap_ok = cap >= cfg.min_cap_sets
        extra: dict[str, Any] = {
            "kappa": k_star,
            "p0": p0,
            "p0_ci_low": lo,
            "p0_ci_high": hi,
            "cap_sets": cap,
            "draws": float(n),
            "target_p0": cfg.target_p0,
            "p0_in_band": float(in_band),
            "cap_ok": float(cap_ok),
            "p0_table_6_1": p1,
            "p0_table_6_1_ci_low": lo1,
            "p0_table_6_1_ci_high": hi1,
            "cap_sets_table_6_1": cal.cap_sets(ratios, 1.0, cfg.grading.decay),
            "r_min": float(np.min(ratios)) if n else math.nan,
            "unfinished_draws": float(sum(any(x != "ok" for x in st) for st in status)),
            "p0_curve": {
                f"{k:g}": float(cal.pass_rate(ratios, k))
                for k in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.25, 1.5, 2.0)
            },
            "most_rejecting_table_6_1": cal.LABELS[int(np.argmax(cal.rejections(values, 1.0)))],
            "most_rejecting": cal.LABELS[worst],
            "most_rejecting_fraction": float(rej.flat[worst]),
            "rejections": {lab: float(v) for lab, v in zip(cal.LABELS, rej.flat, strict=True)},
            "sole_rejections": {
                lab: float(v) for lab, v in zip(cal.LABELS, sole.flat, strict=True)
            },
            "wall_s": wall,
            "workers": ctx.workers,
            "draw_wall_s_mean": float(np.mean(draw_wall)) if draw_wall.size else math.nan,
            "model": str(model),
            "plant": tuning_world(vehicle_of(cfg.vehicle), cfg.modes).meta(),
        }
        notes = [
            f"{n} random draws (eps = 1, {'with' if cfg.heuristic else 'without'} the x/y "
            f"heuristic) flown through the three modes to their ends at N_w = 0, "
            f"{wall:.0f} s of wall time on {ctx.workers} worker(s), "
            f"{extra['draw_wall_s_mean']:.2f} s per draw; all 39 criteria per draw in draws.npz.",
            f"Rule (fixed before any benchmark): kappa = the {max(1, math.ceil(cfg.target_p0 * n - 1e-9))}"
            f"-th smallest worst ratio (criterion / Table 6.1 tolerance, the worst of 39), "
            "halfway to the next one.",
            f"kappa = {k_star:.4g}: p0 = {100 * p0:.3g} % (95 % exact interval "
            f"{100 * lo:.3g}-{100 * hi:.3g} %), "
            + ("inside" if in_band else "OUTSIDE")
            + f" the band {100 * cfg.p0_band[0]:g}-{100 * cfg.p0_band[1]:g} %; decay cap "
            f"-{cfg.grading.decay:g} ln(r_min / kappa) = {cap:.1f} sets, "
            + ("at or above" if cap_ok else "BELOW")
            + f" {cfg.min_cap_sets:g}.",
            f"At kappa = 1 (Table 6.1 as printed) p0 = {100 * p1:.3g} % "
            f"({100 * lo1:.3g}-{100 * hi1:.3g} %).",
            f"The criterion that rejects most draws at kappa: {cal.LABELS[worst]} "
            f"({100 * rej.flat[worst]:.1f} % of the draws).",
            _world_note(cfg.modes, cfg.plant),
        ]
        if not (in_band and cap_ok):
            notes.append(
                "No kappa of this rule satisfies both the band and the cap on these draws: the "
                "issue then asks for another knob (measurement noise or latency)."
            )
        return ExperimentResult(
            runs={"calibration": {k: v for k, v in extra.items() if isinstance(v, float)}},
            extra=extra,
            figures={"p0_kappa": _p0_figure(ratios, k_star, cfg)},
            thesis=[
                ThesisRow(
                    "random draws passing at N_w = 0",
                    "about 0.2 % (1.0 set per 500 trials)",
                    f"{100 * p1:.2f} % at kappa 1; {100 * p0:.2f} % at kappa {k_star:.3g}",
                )
            ],
            notes=notes,
        )


def _cached_chunks(specs: list[Any], ctx: RunContext) -> list[Any]:
    """Fly the chunks (in parallel on ``ctx.workers``), each kept under the checkpoint directory
    as it finishes when there is one, so a resumed run flies only the missing ones."""
    root = ctx.checkpoint_dir / "calibrate" if ctx.checkpoint_dir else None
    return pmap(draws_task, specs, ctx.workers, ctx.address, "draws", ctx.progress, root)


def _p0_figure(ratios: np.ndarray, kappa: float, cfg: CalibrateConfig) -> Any:
    """p0(kappa) of the draws (log scale), the band, the chosen kappa, and the decay cap."""
    import matplotlib.pyplot as plt

    fin = ratios[np.isfinite(ratios)]
    top = max(1.5, float(np.quantile(fin, 0.5)) if fin.size else 1.5)
    low = 0.8 * float(np.min(fin)) if fin.size else 0.05
    grid = np.geomspace(min(low, 0.5 * top), top, 400)
    p = np.asarray(cal.pass_rate(ratios, grid))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.step(grid, 100 * np.maximum(p, 1e-9), where="post", label=f"p0 of {len(ratios)} draws")
    ax.axhspan(100 * cfg.p0_band[0], 100 * cfg.p0_band[1], color="C2", alpha=0.2, label="band")
    if math.isfinite(kappa):
        ax.axvline(kappa, color="C3", ls="--", label=f"kappa = {kappa:.3g}")
    ax.axvline(1.0, color="0.5", lw=0.8, ls=":", label="Table 6.1 (kappa = 1)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(100 * 0.5 / max(1, len(ratios)), 100)
    ax.set_xlabel("tolerance factor kappa on Table 6.1")
    ax.set_ylabel("random draws passing, p0 [%]")
    if fin.size:
        ax2 = ax.twinx()
        cap = -cfg.grading.decay * np.log(float(np.min(fin)) / grid)
        ax2.plot(grid, cap, color="C1", lw=0.8, label="decay cap")
        ax2.axhline(cfg.min_cap_sets, color="C1", lw=0.6, ls=":")
        ax2.set_ylabel("decay cap -50 ln(r_min / kappa) [sets]", color="C1")
        ax2.set_ylim(0, max(2 * cfg.min_cap_sets, 10.0))
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("pass rate of random search against the tolerance factor")
    fig.tight_layout()
    return fig


@dataclass(frozen=True)
class FineTuneConfig:
    """Fine-tuning on the physics plant with unmodelled effects (thesis §6.5.2).

    Attributes
    ----------
    sim_episodes : episodes of the simulation (DNN) session whose positive sets are re-graded
    episodes : fine-tuning episodes (thesis 30); epsilon, lam : thesis 0 and 0.1
    battery_loss : thrust lost over ``battery_s`` s (BatterySag); delay_s : CommandDelay, s;
    motor_tau_s : MotorLag time constant, s (defaults: 10 % thrust over 300 s, 10 ms, 10 ms;
        20 ms delay with a 30 ms lag fail every DNN-tuned set measured, on the move's z jerk);
        on the ``flight`` profile (``modes.profile``) they come on top of the world's own
        mismatches (the delays add, the larger lag wins)
    model, vehicle, modes, grading : as in the benchmark
    from_db, from_session : take the simulation session from this SQLite file (e.g. a
        benchmark's ``sessions.sqlite``) instead of running one
    from_episodes : the first this many episodes of that session (0: all; the default 500 is the
        thesis's 500-episode session cut out of the default benchmark's 1000-episode one)
    space : the search space of the simulation session run here and of the fine-tuning; a session
        read ``from_db`` brings its own (the one it was stored with), which then wins
    """

    sim_episodes: int = 500
    episodes: int = 30
    epsilon: float = 0.0
    lam: float = 0.1
    battery_loss: float = 0.1
    battery_s: float = 300.0
    delay_s: float = 0.01
    motor_tau_s: float = 0.01
    model: str = ""
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    from_db: str = ""
    from_session: str = "active_1000_0"
    from_episodes: int = 500
    space: SearchSpace = field(default_factory=SearchSpace)


def _dnn_session(
    name: str,
    episodes: int,
    model: Path,
    ctx: RunContext,
    vehicle: str,
    modes: FlightModesConfig,
    grading: GradingConfig,
    space: SearchSpace | None = None,
) -> SessionResult:
    ex = ExplorationConfig(
        episodes=episodes,
        epsilon=0.5,
        seed=derive_seed(ctx.seed, name),
        space=space or SearchSpace(),
    )
    return session_task(
        SessionSpec(name, str(_db(ctx)), str(model), vehicle, ex, Method.ACTIVE, modes, grading)
    )


def _session_config(db: str, name: str) -> str:
    store = SessionStore(db)
    try:
        row = store.db.execute("SELECT config FROM sessions WHERE name=?", (name,)).fetchone()
    finally:
        store.close()
    return row[0] if row else "{}"


def session_space(cfg: Any) -> SearchSpace:
    """The search space of ``cfg``'s simulation session: the stored one when read ``from_db``."""
    if not cfg.from_db:
        return cfg.space
    stored = json.loads(_session_config(cfg.from_db, cfg.from_session)).get("space")
    return from_mapping(SearchSpace, stored or {}, "space")


def _sim_session(cfg: Any, model: Path, ctx: RunContext) -> SessionResult:
    """The simulation session: read from ``cfg.from_db`` or run one on the DNN plant."""
    if cfg.from_db:
        store = SessionStore(cfg.from_db)
        try:
            eps = store.episodes(cfg.from_session)
        finally:
            store.close()
        if not eps:
            store = SessionStore(cfg.from_db)
            try:
                names = [r[0] for r in store.db.execute("SELECT name FROM sessions ORDER BY name")]
            finally:
                store.close()
            raise ValueError(
                f"{cfg.from_db}: no session {cfg.from_session!r} (it has: {', '.join(names)})"
            )
        if cfg.from_episodes:
            budget = Budget(json.loads(_session_config(cfg.from_db, cfg.from_session)).get(
                "budget", Budget.TRIALS))  # fmt: skip
            eps = (
                budget_prefix(eps, cfg.from_episodes, budget)
                if len(eps) > cfg.from_episodes
                else eps
            )
        return SessionResult(cfg.from_session, eps)
    return _dnn_session(
        "sim", cfg.sim_episodes, model, ctx, cfg.vehicle, cfg.modes, cfg.grading, cfg.space
    )


@register
class FineTune(Experiment):
    """``tuning/fine-tune``: re-grade on the physics plant with unmodelled effects, then tune there."""

    name = "tuning/fine-tune"
    description = "Ch. 6.5.2: DNN-tuned sets re-graded and fine-tuned (eps=0, lambda=10%) on the physics plant with battery sag, delay, motor lag."
    config_cls = FineTuneConfig

    def quick_config(self, cfg: FineTuneConfig) -> FineTuneConfig:
        return replace(cfg, sim_episodes=40, episodes=4)

    def run(self, cfg: FineTuneConfig, ctx: RunContext) -> ExperimentResult:
        model = resolve_model(cfg.model, ctx, cfg.vehicle, cfg.modes.profile)
        sim = _sim_session(cfg, model, ctx)
        veh = vehicle_of(cfg.vehicle)
        dist = (
            BatterySag(loss=cfg.battery_loss, duration=cfg.battery_s),
            CommandDelay(delay_s=cfg.delay_s),
            MotorLag(time_constant_s=cfg.motor_tau_s),
        )
        ev = PhysicsEvaluator(veh, dist, cfg.modes, cfg.grading, seed=derive_seed(ctx.seed, "phys"))
        regraded: list[tuple[list[int], float]] = []
        for e in sim.table:
            g, _ = ev(np.asarray(e.weights), len(regraded))
            if g > 0:
                regraded.append((e.ints, g))
        store = SessionStore(_db(ctx))
        try:
            ex = ExplorationConfig(
                episodes=cfg.episodes,
                epsilon=cfg.epsilon,
                lam=cfg.lam,
                seed=derive_seed(ctx.seed, "fine"),
                space=session_space(cfg),
            )
            fine = run_session("fine", ex, ev, store, initial_table=regraded)
        finally:
            store.close()
        _keep_db(ctx)
        before = [g for _, g in regraded]
        after = before + [e.grade for e in fine.table]

        def st(v: list[float]) -> tuple[float, float]:
            return (float(np.mean(v)), float(np.max(v))) if v else (math.nan, math.nan)

        b, a = st(before), st(after)
        extra = {
            "sim_positive_sets": float(len(sim.table)),
            "physics_positive_sets": float(len(regraded)),
            "grade_mean_before": b[0],
            "grade_max_before": b[1],
            "grade_mean_after": a[0],
            "grade_max_after": a[1],
            "fine_new_positive_sets": float(len(fine.table)),
            "sim_grade_mean": float(np.mean([e.grade for e in sim.table]))
            if sim.table
            else math.nan,
            "plant": ev.world.meta(),
        }
        return ExperimentResult(
            runs={"sim": sim.summary(), "fine": fine.summary()},
            extra=extra,
            thesis=[
                ThesisRow(
                    "sets positive on the robot / in simulation",
                    "17 / 19",
                    f"{len(regraded)} / {len(sim.table)}",
                ),
                ThesisRow(
                    "grade mean / max before fine-tuning",
                    "9.34 / 12.36",
                    f"{b[0]:.2f} / {b[1]:.2f}",
                ),
                ThesisRow(
                    "grade mean / max after fine-tuning", "9.68 / 13.33", f"{a[0]:.2f} / {a[1]:.2f}"
                ),
            ],
            notes=[
                "Physics plant with BatterySag, CommandDelay and MotorLag stands in for the robot.",
                _world_note(cfg.modes),
            ],
        )


@dataclass(frozen=True)
class EvaluateConfig:
    """The best ten sets on hover and sequential setpoints (Figs. 6.3–6.5).

    Attributes
    ----------
    sim_episodes : episodes of the DNN session providing the sets; best : how many sets
    model, vehicle, modes, grading : as in the benchmark
    from_db, from_session : take the simulation session from this SQLite file instead of running one
    from_episodes : the first this many episodes of that session (0: all)
    space : the search space of the simulation session when one is run here
    """

    sim_episodes: int = 500
    best: int = 10
    model: str = ""
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    from_db: str = ""
    from_session: str = "active_1000_0"
    from_episodes: int = 500
    space: SearchSpace = field(default_factory=SearchSpace)


def euclidean_mean(state: np.ndarray, ref_pos: np.ndarray) -> float:
    """Mean Euclidean position error of a flight, m."""
    return float(np.mean(np.linalg.norm(state[:, 0:3] - ref_pos, axis=1)))


@register
class Evaluate(Experiment):
    """``tuning/evaluate``: best sets flown on hover and sequential setpoints, DNN vs physics."""

    name = "tuning/evaluate"
    description = "Ch. 6.6: the best ten tuned sets on hover and sequential setpoints over the DNN and the physics plant."
    config_cls = EvaluateConfig

    def quick_config(self, cfg: EvaluateConfig) -> EvaluateConfig:
        return replace(cfg, sim_episodes=40, best=2)

    def run(self, cfg: EvaluateConfig, ctx: RunContext) -> ExperimentResult:
        import matplotlib.pyplot as plt

        model = resolve_model(cfg.model, ctx, cfg.vehicle, cfg.modes.profile)
        sim = _sim_session(cfg, model, ctx)
        _keep_db(ctx)
        veh = vehicle_of(cfg.vehicle)
        tn = TunedNmpc(veh)
        plant = DnnPlant(DnnModel.load(model))
        world = tuning_world(veh, cfg.modes)
        sets: list[Episode] = sim.table[: cfg.best]
        runs: dict[str, dict[str, Any]] = {}
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for rank, e in enumerate(sets):
            w = WeightSet.from_vector(e.weights)
            row: dict[str, Any] = {"grade": e.grade, "weights": e.weights}
            for mode in (FlightMode.HOVER, FlightMode.SEQUENTIAL):
                f = mode_flight(mode, cfg.modes)
                ctrl = tn.apply(w)
                tp = fly_physics(veh, ctrl, f, cfg=cfg.modes, world=world)
                td = fly_model(plant, tn.apply(w), f, None, cfg.modes, world)
                row[f"{mode.value}.physics_euclid_m"] = euclidean_mean(tp.state, tp.ref_pos)
                row[f"{mode.value}.dnn_euclid_m"] = euclidean_mean(td.state, td.ref_pos)
                if rank == 0:
                    ax = axes[0 if mode is FlightMode.HOVER else 1]
                    ax.plot(
                        tp.t, np.linalg.norm(tp.state[:, :3] - tp.ref_pos, axis=1), label="physics"
                    )
                    ax.plot(td.t, np.linalg.norm(td.state[:, :3] - td.ref_pos, axis=1), label="DNN")
                    ax.set_title(f"best set, {mode.value}")
                    ax.set_xlabel("t [s]")
                    ax.set_ylabel("Euclidean error [m]")
                    ax.legend()
            runs[f"set_{rank + 1}"] = row
        extra: dict[str, Any] = {"sets": float(len(sets)), "plant": world.meta()}
        notes: list[str] = [_world_note(cfg.modes)]
        figures: dict[str, Any] = {"best_set_errors": fig}
        if not sets:
            # nothing was graded positively: a figure with empty axes would show nothing
            plt.close(fig)
            figures = {}
            notes.append(
                "No weight set was graded positively in the session, so there is no set to "
                "evaluate and no figure (a --quick session is short; run more episodes)."
            )
        if sets:
            extra["best_hover_physics_euclid_m"] = runs["set_1"]["hover.physics_euclid_m"]
            extra["best_hover_dnn_euclid_m"] = runs["set_1"]["hover.dnn_euclid_m"]
            extra["best_seq_physics_euclid_m"] = runs["set_1"][
                "sequential-setpoints.physics_euclid_m"
            ]
            extra["weights_toml"] = json.dumps(sets[0].weights)
        return ExperimentResult(
            runs=runs,
            figures=figures,
            extra=extra,
            notes=notes,
            thesis=[
                ThesisRow(
                    "best set, hover mean Euclidean error",
                    "3-4 cm (real robot)",
                    f"{100 * extra.get('best_hover_physics_euclid_m', math.nan):.1f} cm "
                    "(physics plant)",
                )
            ],
        )
