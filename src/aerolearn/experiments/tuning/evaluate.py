"""``tuning/evaluate``: the best ten tuned sets on hover and sequential setpoints over the DNN and
the physics plant (thesis §6.6)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.tuning.fine_tune import _sim_session
from aerolearn.experiments.tuning.sessions import _keep_db, _world_note
from aerolearn.experiments.tuning.train_model import resolve_model
from aerolearn.models.layout import POS
from aerolearn.tuning.episodes import (
    FlightModesConfig,
    fly_model,
    fly_physics,
    mode_flight,
    tuning_world,
)
from aerolearn.tuning.exploration import Episode, SearchSpace
from aerolearn.tuning.grading import FlightMode, GradingConfig
from aerolearn.tuning.model import DnnModel, DnnPlant
from aerolearn.tuning.nmpc import TunedNmpc, WeightSet
from aerolearn.tuning.tuner import vehicle_of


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
    return float(np.mean(np.linalg.norm(state[:, POS] - ref_pos, axis=1)))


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
                        tp.t, np.linalg.norm(tp.state[:, POS] - tp.ref_pos, axis=1), label="physics"
                    )
                    ax.plot(
                        td.t, np.linalg.norm(td.state[:, POS] - td.ref_pos, axis=1), label="DNN"
                    )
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
