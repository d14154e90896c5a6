"""Evaluators that grade weight sets on the DNN plant or the physics plant, and sessions on Ray."""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.config import as_enum
from aerolearn.models.params import VehicleParams, load_vehicle, vehicle_from_toml
from aerolearn.sim.disturbances import Disturbance
from aerolearn.tuning.episodes import (
    CachedReference,
    FlightModesConfig,
    ModeFlight,
    episode_criteria,
    fly_model,
    fly_physics,
    run_episode,
    tuning_world,
)
from aerolearn.tuning.exploration import (
    ExplorationConfig,
    SessionResult,
    SessionStore,
    run_session,
    run_tpe_session,
)
from aerolearn.tuning.grading import FlightMode, GradingConfig
from aerolearn.tuning.model import DnnModel, DnnPlant
from aerolearn.tuning.nmpc import TunedNmpc, TunedNmpcConfig, WeightSet


class Plant(enum.StrEnum):
    """The plant a session grades its weight sets on."""

    #: the learned DNN robot model (the thesis's simulation-based tuning)
    DNN = "dnn"
    #: the physics plant (it stands in for the robot)
    PHYSICS = "physics"


class Method(enum.StrEnum):
    """How a session proposes weight sets."""

    #: Algorithm 1 (active exploration; ``epsilon = 1`` is random search)
    ACTIVE = "active"
    #: Optuna's TPE, the Bayesian-optimization baseline
    TPE = "tpe"


def vehicle_of(name_or_path: str) -> VehicleParams:
    """A vehicle by name (``quad-micro``) or from a TOML file path."""
    if name_or_path.endswith(".toml") or Path(name_or_path).exists():
        return vehicle_from_toml(name_or_path)
    return load_vehicle(name_or_path)


def _info(res) -> dict[str, Any]:
    return {
        "modes": [
            {
                "mode": m.mode.value,
                "grade": m.grade,
                "reason": m.reason,
                "criteria": [float(c) for c in m.criteria],
            }
            for m in res.modes
        ]
    }


class DnnEvaluator:
    """Grades weight sets on the DNN plant (the NMPC built once, weights set at run time).

    Parameters
    ----------
    model_path : DNN checkpoint; vehicle : the vehicle (its mass sets ``u^r`` and the bounds)
    modes, grading, design : flight modes, grading and NMPC design (``modes.profile``: the world
        whose measurement noise the controller sees, :func:`~aerolearn.tuning.episodes.fly_model`)
    """

    def __init__(
        self,
        model_path: str | Path,
        vehicle: VehicleParams,
        modes: FlightModesConfig | None = None,
        grading: GradingConfig | None = None,
        design: TunedNmpcConfig | None = None,
    ) -> None:

        self.plant = DnnPlant(DnnModel.load(model_path))
        self.nmpc = TunedNmpc(vehicle, design)
        # the solve info's KKT residual and cost are never read here
        self.nmpc.controller.solver.late_stats = False
        self.modes, self.grading = modes or FlightModesConfig(), grading or GradingConfig()
        self.world = tuning_world(vehicle, self.modes)
        self._refs: dict[FlightMode, CachedReference] = {}

    def _cached(self, flight: ModeFlight) -> ModeFlight:
        ref = self._refs.setdefault(flight.mode, CachedReference(flight.reference))
        return replace(flight, reference=ref)

    def __call__(self, weights: np.ndarray, n_positive: int) -> tuple[float, dict[str, Any]]:
        """Grade the scaled weights (10,)."""
        w = WeightSet.from_vector(weights)
        ctrl = self.nmpc.apply(w)
        res = run_episode(
            w,
            lambda f, tol: fly_model(
                self.plant, ctrl, self._cached(f), tol, self.modes, self.world
            ),
            n_positive,
            self.modes,
            self.grading,
        )
        return res.grade, _info(res)

    def criteria(self, weights: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """The (3, 13) criteria of the scaled weights (10,), every mode flown to its end
        (:func:`~aerolearn.tuning.episodes.episode_criteria`), and the modes' flight statuses."""
        ctrl = self.nmpc.apply(WeightSet.from_vector(weights))
        return episode_criteria(
            lambda f, tol: fly_model(
                self.plant, ctrl, self._cached(f), tol, self.modes, self.world
            ),
            self.modes,
            self.grading,
        )


class PhysicsEvaluator:
    """Grades weight sets on the physics plant, optionally with unmodelled effects.

    Parameters
    ----------
    vehicle : the plant's vehicle; disturbances : e.g. BatterySag, CommandDelay, MotorLag (the
        world of ``modes.profile`` adds its own: :func:`~aerolearn.tuning.episodes.fly_physics`)
    modes, grading, design : flight modes, grading and NMPC design; seed : plant seed
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        disturbances: Sequence[Disturbance] = (),
        modes: FlightModesConfig | None = None,
        grading: GradingConfig | None = None,
        design: TunedNmpcConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.vehicle, self.disturbances, self.seed = vehicle, tuple(disturbances), seed
        self.nmpc = TunedNmpc(vehicle, design)
        self.modes, self.grading = modes or FlightModesConfig(), grading or GradingConfig()
        self.world = tuning_world(vehicle, self.modes)

    def __call__(self, weights: np.ndarray, n_positive: int) -> tuple[float, dict[str, Any]]:
        """Grade the scaled weights (10,)."""
        w = WeightSet.from_vector(weights)
        ctrl = self.nmpc.apply(w)
        res = run_episode(
            w,
            lambda f, tol: fly_physics(
                self.vehicle, ctrl, f, self.disturbances, self.seed, self.modes, self.world
            ),
            n_positive,
            self.modes,
            self.grading,
        )
        return res.grade, _info(res)

    def criteria(self, weights: np.ndarray) -> tuple[np.ndarray, tuple[str, ...]]:
        """The (3, 13) criteria of the scaled weights (10,), every mode flown to its end
        (:func:`~aerolearn.tuning.episodes.episode_criteria`), and the modes' flight statuses."""
        ctrl = self.nmpc.apply(WeightSet.from_vector(weights))
        return episode_criteria(
            lambda f, tol: fly_physics(
                self.vehicle, ctrl, f, self.disturbances, self.seed, self.modes, self.world
            ),
            self.modes,
            self.grading,
        )


@dataclass(frozen=True)
class SessionSpec:
    """One session to run as a (Ray) task.

    Attributes
    ----------
    name : session key; db : SQLite file; model_path : DNN checkpoint; vehicle : name or TOML
    exploration : Algorithm 1 settings (for ``method = "tpe"`` only its episodes, seed, heuristic
        and search space); method : :class:`Method`
    modes, grading : flight modes and grading
    plant : :class:`Plant` (the DNN plant, the thesis, or the physics plant standing in)
    """

    name: str
    db: str
    model_path: str
    vehicle: str = "quad-micro"
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    method: Method = Method.ACTIVE
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    plant: Plant = Plant.DNN

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", as_enum(Method, self.method, "method"))
        object.__setattr__(self, "plant", as_enum(Plant, self.plant, "plant"))


def _evaluator(spec: SessionSpec | DrawSpec) -> DnnEvaluator | PhysicsEvaluator:
    """The evaluator of ``spec``'s plant (the DNN plant of its model, or the physics plant)."""
    veh = vehicle_of(spec.vehicle)
    if spec.plant is Plant.PHYSICS:
        return PhysicsEvaluator(veh, (), spec.modes, spec.grading)
    return DnnEvaluator(spec.model_path, veh, spec.modes, spec.grading)


def session_task(spec: SessionSpec) -> SessionResult:
    """Run (or resume) one session on its plant (module-level: a Ray task)."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    ev = _evaluator(spec)
    store = SessionStore(spec.db)
    try:
        if spec.method is Method.TPE:
            e = spec.exploration
            return run_tpe_session(spec.name, e.episodes, e.seed, ev, store, e.heuristic, e.space)
        return run_session(spec.name, spec.exploration, ev, store)
    finally:
        store.close()


@dataclass(frozen=True)
class DrawSpec:
    """A chunk of calibration draws to fly as one (Ray) task.

    Attributes
    ----------
    weights : the draws' scaled weights, one (10,) row each
    model_path : DNN checkpoint (``plant = "dnn"``); vehicle : name or TOML
    modes, grading : flight modes and grading; plant : :class:`Plant`
    """

    weights: tuple[tuple[float, ...], ...]
    model_path: str
    vehicle: str = "quad-micro"
    modes: FlightModesConfig = field(default_factory=FlightModesConfig)
    grading: GradingConfig = field(default_factory=GradingConfig)
    plant: Plant = Plant.DNN


def draws_task(spec: DrawSpec) -> tuple[np.ndarray, list[tuple[str, ...]], list[float]]:
    """Fly each draw of ``spec`` through the three modes to their ends (module-level: a Ray task).

    Returns
    -------
    (n, 3, 13) criteria, each draw's three flight statuses, each draw's wall time (s)
    """
    import os
    import time

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    ev = _evaluator(spec)
    vals, status, wall = [], [], []
    for w in spec.weights:
        t0 = time.perf_counter()
        v, st = ev.criteria(np.asarray(w, float))
        wall.append(time.perf_counter() - t0)
        vals.append(v)
        status.append(st)
    return np.asarray(vals, float).reshape(len(vals), 3, 13), status, wall
