"""``tuning/fine-tune``: DNN-tuned sets re-graded and fine-tuned (eps = 0, lambda = 10 %) on the
physics plant with battery sag, command delay and motor lag (thesis §6.5.2)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.config import from_mapping
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.tuning.sessions import _db, _keep_db, _world_note
from aerolearn.experiments.tuning.train_model import resolve_model
from aerolearn.parallel import derive_seed
from aerolearn.sim.disturbances import BatterySag, CommandDelay, MotorLag
from aerolearn.tuning.episodes import FlightModesConfig
from aerolearn.tuning.exploration import (
    Budget,
    ExplorationConfig,
    SearchSpace,
    SessionResult,
    SessionStore,
    budget_prefix,
    run_session,
)
from aerolearn.tuning.grading import GradingConfig
from aerolearn.tuning.tuner import Method, PhysicsEvaluator, SessionSpec, session_task, vehicle_of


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
