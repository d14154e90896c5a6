"""The multi-rate runner: plant, low-level loop, controller and estimator each at its own rate.

Time advances in plant *ticks* (one low-level period, 2 ms by default). The controller, the
estimator and the disturbance updates are events on that grid (a rate that does not divide the tick
rate is rounded to the nearest whole number of ticks; the rate actually used is in the log's meta).
Between events the compiled plant advances in one call. Commands may be delayed
(:class:`~aerolearn.sim.disturbances.CommandDelay`). A run never raises on a physical failure: it
stops and records an :class:`ExitStatus` (fly-away, crash, non-finite state) in ``log.meta``.
"""

from __future__ import annotations

import enum
import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from aerolearn.config import require
from aerolearn.errors import ConfigError, ShapeError
from aerolearn.models.params import GRAVITY, VehicleParams
from aerolearn.references.base import Reference, RefSample
from aerolearn.sim.disturbances import Disturbance, Effect, StaticEffect, merge_static
from aerolearn.sim.interfaces import CommandKind, Controller, EstimateOutput, Estimator
from aerolearn.sim.log import TRUTH_NAMES, Log
from aerolearn.sim.plant import EXT_SIZE, PlantConfig, PlantModel
from aerolearn.sim.sensors import Sensor, SensorConfig


class ExitStatus(enum.Enum):
    """How a run ended."""

    OK = "ok"
    FLY_AWAY = "fly-away"
    CRASH = "crash"
    NON_FINITE = "non-finite"


@dataclass(frozen=True)
class RunnerConfig:
    """Settings of one simulated flight.

    Attributes
    ----------
    plant : integrator and low-level loop
    sensors : measurement model
    disturbance_rate_hz : how often time-varying disturbance effects are re-evaluated, Hz
    fly_away_m : distance from the reference beyond which the run stops as a fly-away, m
    max_tilt_deg : roll or pitch beyond which the run stops as a crash, deg
    max_impact_speed : ground impact speed beyond which the run stops as a crash, m/s
    """

    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    disturbance_rate_hz: float = 200.0
    fly_away_m: float = 8.0
    max_tilt_deg: float = 80.0
    max_impact_speed: float = 2.5

    def __post_init__(self) -> None:
        require(self.disturbance_rate_hz > 0, "runner.disturbance_rate_hz", "must be positive")
        require(self.fly_away_m > 0, "runner.fly_away_m", "must be positive")
        require(0 < self.max_tilt_deg <= 180, "runner.max_tilt_deg", "must be in (0, 180]")
        require(self.max_impact_speed > 0, "runner.max_impact_speed", "must be positive")


def initial_state(position: Sequence[float], yaw: float = 0.0) -> np.ndarray:
    """A 12-state at rest at ``position`` (m) with heading ``yaw`` (rad)."""
    x = np.zeros(12)
    x[0:3] = position
    x[8] = yaw
    return x


def _every(rate_hz: float, tick: float, what: str) -> int:
    n = round(1.0 / (rate_hz * tick))
    if n < 1:
        raise ConfigError(f"{what} rate {rate_hz} Hz exceeds the low-level rate {1 / tick:g} Hz")
    return n


def _as_state(x0: np.ndarray) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (12,) or not np.all(np.isfinite(x0)):
        raise ShapeError(f"x0 must be a finite 12-vector, got shape {x0.shape}")
    return x0


def build_plant(vehicle: VehicleParams, cfg: RunnerConfig, static: StaticEffect) -> PlantModel:
    """The compiled plant of one flight: ``vehicle`` with ``cfg.plant`` and the run's static effects.

    The one place where :func:`simulate` makes its plant.

    Parameters
    ----------
    vehicle : the true vehicle
    cfg : runner settings (integrator, low-level loop)
    static : effects fixed for the run (ground effect, motor time constant in s)
    """
    return PlantModel.get(vehicle, cfg.plant, static.ground_effect, static.motor_time_constant_s)


@dataclass(frozen=True)
class _Schedule:
    """The event grid of one flight, in plant ticks."""

    tick: float
    n_ticks: int
    every_c: int
    every_e: int  # 0 without an estimator
    every_d: int
    delay_ticks: int

    @classmethod
    def of(
        cls,
        cfg: RunnerConfig,
        controller: Controller,
        estimator: Estimator | None,
        static: StaticEffect,
        duration: float,
    ) -> _Schedule:
        tick = cfg.plant.tick
        return cls(
            tick=tick,
            n_ticks=round(duration / tick),
            every_c=_every(controller.rate_hz, tick, "controller"),
            every_e=_every(estimator.rate_hz, tick, "estimator") if estimator else 0,
            every_d=_every(cfg.disturbance_rate_hz, tick, "disturbance"),
            delay_ticks=round(static.command_delay_s / tick),
        )

    @property
    def n_log(self) -> int:
        return self.n_ticks // self.every_c + 1

    def next_event(self, k: int, pending: deque[tuple[int, np.ndarray, CommandKind]]) -> int:
        """The first tick after ``k`` at which something happens."""
        n = self.n_ticks
        return min(
            (k // self.every_c + 1) * self.every_c,
            (k // self.every_d + 1) * self.every_d,
            (k // self.every_e + 1) * self.every_e if self.every_e else n,
            pending[0][0] if pending else n,
            n,
        )


class _Effects:
    """The time-varying disturbance effects, re-evaluated at the disturbance events."""

    def __init__(self, vehicle: VehicleParams, disturbances: tuple[Disturbance, ...]):
        self.vehicle = vehicle
        self.disturbances = disturbances
        self.eff = Effect(vehicle.mass, vehicle.KF, vehicle.Ktau)
        self.vec = np.zeros(9)

    def update(self, t: float, x: np.ndarray) -> None:
        v = self.vehicle
        self.eff = eff = Effect(v.mass, v.KF, v.Ktau)
        for d in self.disturbances:
            d.apply(t, x, eff)
        self.vec[:] = (eff.mass, eff.KF, eff.Ktau, *eff.force, *eff.torque)

    def truth(self) -> tuple[float, ...]:
        """The logged true values, in the order of :data:`~aerolearn.sim.log.TRUTH_NAMES`."""
        e = self.eff
        return (e.mass, *e.force, e.KF, e.Ktau)


class _Recorder:
    """Preallocated log rows, one per controller event."""

    def __init__(self, n_log: int):
        self.n_log = n_log
        self.rows: dict[str, np.ndarray] = {
            "t": np.full(n_log, np.nan),
            "state": np.full((n_log, 12), np.nan),
            "meas": np.full((n_log, 12), np.nan),
            "ref_pos": np.full((n_log, 3), np.nan),
            "ref_vel": np.full((n_log, 3), np.nan),
            "ref_yaw": np.full(n_log, np.nan),
            "command": np.full((n_log, 4), np.nan),
            "actuators": np.full((n_log, 4), np.nan),
            "truth": np.full((n_log, len(TRUTH_NAMES)), np.nan),
        }
        self.est_rows: np.ndarray | None = None
        self.est_names: tuple[str, ...] = ()
        self.ctrl_cols: dict[str, np.ndarray] = {}
        self.est_cols: dict[str, np.ndarray] = {}
        self.n = 0

    @property
    def full(self) -> bool:
        return self.n >= self.n_log

    def first_estimate(self, estimate: EstimateOutput) -> None:
        if self.est_rows is None:
            self.est_names = tuple(estimate.names)
            self.est_rows = np.full((self.n_log, len(self.est_names)), np.nan)

    @staticmethod
    def _put(cols: dict[str, np.ndarray], info: Mapping[str, float], i: int, n_log: int) -> None:
        for key, val in info.items():
            if key not in cols:
                cols[key] = np.full(n_log, np.nan)
            cols[key][i] = val

    def record(
        self,
        t: float,
        x: np.ndarray,
        meas: np.ndarray,
        ref: RefSample,
        cmd: np.ndarray,
        actuators: np.ndarray,
        truth: tuple[float, ...],
        info: Mapping[str, float],
        estimate: EstimateOutput | None,
    ) -> None:
        i, r = self.n, self.rows
        r["t"][i] = t
        r["state"][i] = x
        r["meas"][i] = meas
        r["ref_pos"][i] = ref.pos[0]
        r["ref_vel"][i] = ref.vel[0]
        r["ref_yaw"][i] = ref.yaw[0]
        r["command"][i] = cmd
        r["actuators"][i] = actuators
        r["truth"][i] = truth
        self._put(self.ctrl_cols, info, i, self.n_log)
        if estimate is not None and self.est_rows is not None:
            self.est_rows[i] = estimate.params
            self._put(self.est_cols, estimate.info, i, self.n_log)
        self.n += 1

    def to_log(self, meta: dict[str, Any]) -> Log:
        n, r = self.n, self.rows
        return Log(
            **{k: v[:n] for k, v in r.items()},
            estimate=(self.est_rows[:n] if self.est_rows is not None else np.zeros((n, 0))),
            ctrl={k: v[:n] for k, v in self.ctrl_cols.items()},
            est={k: v[:n] for k, v in self.est_cols.items()},
            meta=meta,
        )


class _Flight:
    """One flight in progress: the plant's extended state and each event of the loop.

    The loop (:meth:`run`) visits only event ticks; at each it runs, in this order, the exit checks,
    the disturbance update, the sensor's history, the estimator event, the controller event
    (measurement, fly-away check, command, logging) and the release of due (delayed) commands, then
    advances the plant to the next event.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        controller: Controller,
        reference: Reference,
        estimator: Estimator | None,
        disturbances: tuple[Disturbance, ...],
        cfg: RunnerConfig,
        schedule: _Schedule,
        model: PlantModel,
        sensor: Sensor,
        x: np.ndarray,
        initial_command: Sequence[float] | None,
        duration: float,
    ):
        self.vehicle, self.controller, self.reference = vehicle, controller, reference
        self.estimator, self.cfg, self.sch, self.model, self.sensor = (
            estimator,
            cfg,
            schedule,
            model,
            sensor,
        )
        self.z = np.zeros(EXT_SIZE)
        self.z[0:12] = x
        hover = np.array([0.0, 0.0, x[8], vehicle.hover_thrust])
        self.applied = np.asarray(
            initial_command if initial_command is not None else hover, dtype=float
        )
        self.applied_kind = CommandKind.ATTITUDE_THRUST
        self.z[18:22] = 0.0
        self.pending: deque[tuple[int, np.ndarray, CommandKind]] = deque()
        self.effects = _Effects(vehicle, disturbances)
        self.rec = _Recorder(schedule.n_log)
        self.estimate: EstimateOutput | None = None
        self.status, self.exit_time = ExitStatus.OK, duration
        self.effects.update(0.0, x)

    # ---------------------------------------------------------------------- events
    def physical_exit(self) -> ExitStatus | None:
        """Non-finite state, a crash (impact speed or tilt), or None."""
        z, x, cfg = self.z, self.z[0:12], self.cfg
        if not np.all(np.isfinite(z)):
            return ExitStatus.NON_FINITE
        if z[22] > cfg.max_impact_speed or max(abs(x[6]), abs(x[7])) > math.radians(
            cfg.max_tilt_deg
        ):
            return ExitStatus.CRASH
        return None

    def estimator_event(self, t: float, x: np.ndarray) -> None:
        assert self.estimator is not None
        m_e = self.sensor.measure(t, x)
        self.estimate = self.estimator.update(t, m_e, self.applied.copy())
        self.rec.first_estimate(self.estimate)

    def controller_event(self, k: int, t: float, x: np.ndarray) -> ExitStatus | None:
        """Measure, check for a fly-away, ask the controller, queue its command and log the row."""
        meas = self.sensor.measure(t, x)
        ref = self.reference.evaluate(t)
        if np.linalg.norm(x[0:3] - ref.pos[0]) > self.cfg.fly_away_m:
            return ExitStatus.FLY_AWAY
        out = self.controller.step(t, meas, self.reference, self.estimate)
        cmd = np.asarray(out.command, dtype=float)
        if cmd.shape != (4,):
            raise ShapeError(
                f"controller {self.controller.name} returned a command of shape {cmd.shape}"
            )
        self.pending.append((k + self.sch.delay_ticks, cmd, out.kind))
        self.rec.record(
            t, x, meas, ref, cmd, self.z[18:22], self.effects.truth(), out.info, self.estimate
        )
        return None

    def release_due_commands(self, k: int) -> None:
        while self.pending and self.pending[0][0] <= k:
            _, self.applied, self.applied_kind = self.pending.popleft()

    def advance(self, k: int, nxt: int) -> None:
        self.z = self.model.advance(
            self.z,
            self.applied,
            self.effects.vec,
            nxt - k,
            self.applied_kind is CommandKind.ATTITUDE_THRUST,
        )

    # ---------------------------------------------------------------------- loop
    def run(self, bar: Any | None) -> None:
        sch = self.sch
        k = 0
        while True:
            if bar is not None and int(k * sch.tick) > bar.n:
                bar.update(int(k * sch.tick) - bar.n)
            t = k * sch.tick
            x = self.z[0:12]
            status = self.physical_exit()
            if status is not None:
                self.status, self.exit_time = status, t
                return
            if k % sch.every_d == 0:
                self.effects.update(t, x)
            self.sensor.record(t, x)
            if self.estimator and k % sch.every_e == 0:
                self.estimator_event(t, x)
            if k % sch.every_c == 0 and not self.rec.full:
                status = self.controller_event(k, t, x)
                if status is not None:
                    self.status, self.exit_time = status, t
                    return
            self.release_due_commands(k)
            if k >= sch.n_ticks:
                return
            nxt = sch.next_event(k, self.pending)
            self.advance(k, nxt)
            k = nxt


def _meta(
    vehicle: VehicleParams,
    controller: Controller,
    estimator: Estimator | None,
    flight: _Flight,
    cfg: RunnerConfig,
    seed: int,
    duration: float,
    command_bounds: tuple[Sequence[float], Sequence[float]] | None,
    estimate_bounds: Mapping[str, tuple[float, float]] | None,
    meta: Mapping[str, Any] | None,
) -> dict[str, Any]:
    sch = flight.sch
    lower, upper = command_bounds if command_bounds is not None else ([-np.inf] * 4, [np.inf] * 4)
    meta_out: dict[str, Any] = {
        "label": controller.name,
        "controller": controller.name,
        "estimator": estimator.name if estimator else None,
        "vehicle": vehicle.name,
        "seed": int(seed),
        "duration": float(duration),
        "controller_rate_hz": 1.0 / (sch.every_c * sch.tick),
        "estimator_rate_hz": 1.0 / (sch.every_e * sch.tick) if estimator else None,
        "plant_dt": cfg.plant.dt,
        "low_level_rate_hz": 1.0 / sch.tick,
        "command_kind": flight.applied_kind.value,
        "command_lower": [float(v) for v in lower],
        "command_upper": [float(v) for v in upper],
        "truth_names": list(TRUTH_NAMES),
        "estimate_names": list(flight.rec.est_names),
        "estimate_bounds": {
            k_: [float(a), float(b)] for k_, (a, b) in (estimate_bounds or {}).items()
        },
        "exit_status": flight.status.value,
        "exit_time": float(flight.exit_time),
        "plant_compiled": flight.model.compiled,
        "hover_thrust": vehicle.hover_thrust,
        "gravity": GRAVITY,
    }
    if meta:
        meta_out.update(meta)
    return meta_out


def simulate(
    vehicle: VehicleParams,
    controller: Controller,
    reference: Reference,
    duration: float,
    *,
    x0: np.ndarray | None = None,
    estimator: Estimator | None = None,
    disturbances: Sequence[Disturbance] = (),
    config: RunnerConfig | None = None,
    seed: int = 0,
    command_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
    estimate_bounds: Mapping[str, tuple[float, float]] | None = None,
    meta: Mapping[str, Any] | None = None,
    initial_command: Sequence[float] | None = None,
    progress: bool = False,
) -> Log:
    """Fly ``controller`` (and ``estimator``) on the plant for ``duration`` s and return the log.

    Parameters
    ----------
    vehicle : the true vehicle (the plant's parameters)
    controller, estimator : objects satisfying the protocols of :mod:`aerolearn.sim.interfaces`
    reference : what the controller tracks (logged beside the state)
    duration : flight time, s
    x0 : initial 12-state (default: at rest at the reference's start)
    disturbances : composable disturbances; each gets its own random stream from ``seed``
    config : runner settings
    seed : base seed; the same seed gives a bitwise-identical log
    command_bounds : (lower, upper) of the controller's command, stored in the meta for metrics
    estimate_bounds : bounds of each estimated parameter, stored in the meta for metrics/plots
    meta : extra metadata (experiment, label, ...)
    initial_command : command applied before the controller's first answer (default: hover)
    progress : show a progress bar over simulated time
    """
    cfg = config or RunnerConfig()
    require(
        duration > 0 and math.isfinite(duration), "duration", "must be a positive number of seconds"
    )
    require(controller.rate_hz > 0, "controller.rate_hz", "must be positive")
    disturbances = tuple(disturbances)
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise ConfigError(f"disturbances: {d!r} is not a Disturbance")
    static = merge_static(disturbances)
    model = build_plant(vehicle, cfg, static)
    schedule = _Schedule.of(cfg, controller, estimator, static, duration)

    ss = np.random.SeedSequence(seed)
    sensor_ss, *dist_ss = ss.spawn(1 + len(disturbances))
    sensor = Sensor(cfg.sensors, np.random.default_rng(sensor_ss))
    for d, s in zip(disturbances, dist_ss, strict=True):
        d.reset(np.random.default_rng(s), duration)
    controller.reset()
    if estimator:
        estimator.reset()

    ref0 = reference.evaluate(0.0)
    x = _as_state(x0) if x0 is not None else initial_state(ref0.pos[0], float(ref0.yaw[0]))
    wall0 = time.perf_counter()
    flight = _Flight(
        vehicle,
        controller,
        reference,
        estimator,
        disturbances,
        cfg,
        schedule,
        model,
        sensor,
        x,
        initial_command,
        duration,
    )
    bar = tqdm(
        total=round(duration), unit="s", desc=controller.name, disable=not progress, leave=False
    )
    flight.run(bar if progress else None)
    bar.close()
    meta_out = _meta(
        vehicle,
        controller,
        estimator,
        flight,
        cfg,
        seed,
        duration,
        command_bounds,
        estimate_bounds,
        meta,
    )
    log = flight.rec.to_log(meta_out)
    log.meta["wall_time_s"] = time.perf_counter() - wall0
    return log
