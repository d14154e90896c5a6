"""Pieces shared by chapter 6's tuning experiments: the sessions' SQLite store, the benchmark's
settings and one session's spec, the sessions' summary."""

from __future__ import annotations

import enum
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aerolearn.config import as_enum, require
from aerolearn.experiments.base import RunContext
from aerolearn.parallel import derive_seed
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning.episodes import FlightModesConfig
from aerolearn.tuning.exploration import Budget, ExplorationConfig, SearchSpace, SessionResult
from aerolearn.tuning.grading import GradingConfig
from aerolearn.tuning.stats import distinct_positive, kaplan_meier_median, trials_to
from aerolearn.tuning.tuner import Method, Plant, SessionSpec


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
