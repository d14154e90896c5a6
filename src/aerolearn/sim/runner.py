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

from aerolearn.config import require
from aerolearn.errors import ConfigError, ShapeError
from aerolearn.models.params import GRAVITY, VehicleParams
from aerolearn.progress import progress_bar
from aerolearn.references.base import Reference
from aerolearn.sim.disturbances import Disturbance, Effect, merge_static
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
        (default: the controller's ``command_bounds`` attribute if it has one, else unbounded)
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
    model = PlantModel.get(vehicle, cfg.plant, static.ground_effect, static.motor_time_constant_s)
    tick = cfg.plant.tick
    n_ticks = round(duration / tick)
    every_c = _every(controller.rate_hz, tick, "controller")
    every_e = _every(estimator.rate_hz, tick, "estimator") if estimator else 0
    every_d = _every(cfg.disturbance_rate_hz, tick, "disturbance")
    delay_ticks = round(static.command_delay_s / tick)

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
    z = np.zeros(EXT_SIZE)
    z[0:12] = x
    hover = np.array([0.0, 0.0, x[8], vehicle.hover_thrust])
    applied = np.asarray(initial_command if initial_command is not None else hover, dtype=float)
    applied_kind = CommandKind.ATTITUDE_THRUST
    z[18:22] = 0.0

    n_log = n_ticks // every_c + 1
    rows: dict[str, np.ndarray] = {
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
    est_rows: np.ndarray | None = None
    ctrl_cols: dict[str, np.ndarray] = {}
    est_cols: dict[str, np.ndarray] = {}
    estimate: EstimateOutput | None = None
    est_names: tuple[str, ...] = ()
    pending: deque[tuple[int, np.ndarray, CommandKind]] = deque()
    eff = Effect(vehicle.mass, vehicle.KF, vehicle.Ktau)
    eff_vec = np.zeros(9)
    status, exit_time = ExitStatus.OK, duration
    i_log = 0
    k = 0
    wall0 = time.perf_counter()

    def update_effect(t: float, xs: np.ndarray) -> None:
        nonlocal eff
        eff = Effect(vehicle.mass, vehicle.KF, vehicle.Ktau)
        for d in disturbances:
            d.apply(t, xs, eff)
        eff_vec[:] = (eff.mass, eff.KF, eff.Ktau, *eff.force, *eff.torque)

    update_effect(0.0, x)
    bar = progress_bar(
        total=round(duration), unit="s", desc=controller.name, disable=not progress, leave=False
    )
    while True:
        if progress and int(k * tick) > bar.n:
            bar.update(int(k * tick) - bar.n)
        t = k * tick
        x = z[0:12]
        # ------------------------------------------------------------------ exit checks
        if not np.all(np.isfinite(z)):
            status, exit_time = ExitStatus.NON_FINITE, t
            break
        if z[22] > cfg.max_impact_speed or max(abs(x[6]), abs(x[7])) > math.radians(
            cfg.max_tilt_deg
        ):
            status, exit_time = ExitStatus.CRASH, t
            break
        if k % every_d == 0:
            update_effect(t, x)
        sensor.record(t, x)
        if estimator and k % every_e == 0:
            m_e = sensor.measure(t, x)
            estimate = estimator.update(t, m_e, applied.copy())
            if est_rows is None:
                est_names = tuple(estimate.names)
                est_rows = np.full((n_log, len(est_names)), np.nan)
        if k % every_c == 0 and i_log < n_log:
            meas = sensor.measure(t, x)
            ref = reference.evaluate(t)
            if np.linalg.norm(x[0:3] - ref.pos[0]) > cfg.fly_away_m:
                status, exit_time = ExitStatus.FLY_AWAY, t
                break
            out = controller.step(t, meas, reference, estimate)
            cmd = np.asarray(out.command, dtype=float)
            if cmd.shape != (4,):
                raise ShapeError(
                    f"controller {controller.name} returned a command of shape {cmd.shape}"
                )
            pending.append((k + delay_ticks, cmd, out.kind))
            rows["t"][i_log] = t
            rows["state"][i_log] = x
            rows["meas"][i_log] = meas
            rows["ref_pos"][i_log] = ref.pos[0]
            rows["ref_vel"][i_log] = ref.vel[0]
            rows["ref_yaw"][i_log] = ref.yaw[0]
            rows["command"][i_log] = cmd
            rows["actuators"][i_log] = z[18:22]
            rows["truth"][i_log] = (eff.mass, *eff.force, eff.KF, eff.Ktau)
            for key, val in out.info.items():
                if key not in ctrl_cols:
                    ctrl_cols[key] = np.full(n_log, np.nan)
                ctrl_cols[key][i_log] = val
            if estimate is not None and est_rows is not None:
                est_rows[i_log] = estimate.params
                for key, val in estimate.info.items():
                    if key not in est_cols:
                        est_cols[key] = np.full(n_log, np.nan)
                    est_cols[key][i_log] = val
            i_log += 1
        while pending and pending[0][0] <= k:
            _, applied, applied_kind = pending.popleft()
        if k >= n_ticks:
            break
        # ------------------------------------------------------------------ next event
        nxt = min(
            (k // every_c + 1) * every_c,
            (k // every_d + 1) * every_d,
            (k // every_e + 1) * every_e if estimator else n_ticks,
            pending[0][0] if pending else n_ticks,
            n_ticks,
        )
        z = model.advance(z, applied, eff_vec, nxt - k, applied_kind is CommandKind.ATTITUDE_THRUST)
        k = nxt

    bar.close()
    n = i_log
    if command_bounds is None:  # a controller that knows its bounds (PidController) gives them
        command_bounds = getattr(controller, "command_bounds", None)
    lower, upper = command_bounds if command_bounds is not None else ([-np.inf] * 4, [np.inf] * 4)
    meta_out: dict[str, Any] = {
        "label": controller.name,
        "controller": controller.name,
        "estimator": estimator.name if estimator else None,
        "vehicle": vehicle.name,
        "seed": int(seed),
        "duration": float(duration),
        "controller_rate_hz": 1.0 / (every_c * tick),
        "estimator_rate_hz": 1.0 / (every_e * tick) if estimator else None,
        "plant_dt": cfg.plant.dt,
        "low_level_rate_hz": 1.0 / tick,
        "command_kind": applied_kind.value,
        "command_lower": [float(v) for v in lower],
        "command_upper": [float(v) for v in upper],
        "truth_names": list(TRUTH_NAMES),
        "estimate_names": list(est_names),
        "estimate_bounds": {
            k_: [float(a), float(b)] for k_, (a, b) in (estimate_bounds or {}).items()
        },
        "exit_status": status.value,
        "exit_time": float(exit_time),
        "plant_compiled": model.compiled,
        "hover_thrust": vehicle.hover_thrust,
        "gravity": GRAVITY,
    }
    if meta:
        meta_out.update(meta)
    log = Log(
        t=rows["t"][:n],
        state=rows["state"][:n],
        meas=rows["meas"][:n],
        ref_pos=rows["ref_pos"][:n],
        ref_vel=rows["ref_vel"][:n],
        ref_yaw=rows["ref_yaw"][:n],
        command=rows["command"][:n],
        actuators=rows["actuators"][:n],
        truth=rows["truth"][:n],
        estimate=(est_rows[:n] if est_rows is not None else np.zeros((n, 0))),
        ctrl={k_: v[:n] for k_, v in ctrl_cols.items()},
        est={k_: v[:n] for k_, v in est_cols.items()},
        meta=meta_out,
    )
    log.meta["wall_time_s"] = time.perf_counter() - wall0
    return log
