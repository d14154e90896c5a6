"""The multi-rate runner: plant, low-level loop, controller and estimator each at its own rate.

Time advances in plant *ticks* (one low-level period, 2 ms by default). The controller, the
estimator and the disturbance updates are events on that grid (a rate that does not divide the tick
rate is rounded to the nearest whole number of ticks; the rate actually used is in the log's meta).
Between events the compiled plant advances in one call. The disturbance updates need no event
of their own where every disturbance of the flight has a compiled form
(:mod:`aerolearn.sim.effects`): the plant's C loop evaluates them at their ticks, and checks the
physical exits there, as the Python loop would (a sensor with a delay and no rate still makes the
loop visit them, since its measurement is the latest visited state). Commands may be delayed
(:class:`~aerolearn.sim.disturbances.CommandDelay`). A run never raises on a physical failure: it
stops and records an :class:`~aerolearn.sim.outcome.ExitStatus` (fly-away, crash, non-finite state) in ``log.meta``.

A run that flew to its end is ``ok`` only if it tracked: with the default
:class:`RunnerConfig` thresholds, a mean position error over the run above 1 m, a peak above
4 m (half the fly-away distance), or an altitude excursion ``max |z - z_ref|`` above 2 m makes it
``diverged``. The errors are those of the true position relative to the logged reference, at the
controller's rate; the figures are in ``log.meta["tracking"]``. The thresholds sit well above the
errors of every tracking flight in the thesis (its largest mean Euclidean error, NMPC in gusty
wind in chapter 5, is 0.55 m) and below a run that lost the reference (the PID at 25 m/s on the
1.5 m circle: 1.82 m mean). A reference that jumps (a step of several metres) counts its jump in
the peak: raise ``diverged_peak_m`` for such runs. Before the flight the reference is checked against the vehicle
(:func:`reference_feasibility`); an infeasible one is flown but warned about
(:class:`FeasibilityWarning`) and its figures are in ``log.meta["feasibility"]``.

Computation time is in the loop. A command computed from the measurement at tick ``k`` applies at
tick ``k + ceil(latency / tick)`` (a :class:`~aerolearn.sim.disturbances.CommandDelay` adds on
top), never before; until then the previous command stays applied. The latency is the flight's
declared one (``compute_latency_s``: a run label's from :data:`aerolearn.recipes.COMPUTE_LATENCY`)
with ``RunnerConfig.compute = ComputeTiming.DECLARED`` (the default, deterministic), or the step's
measured wall time with ``ComputeTiming.REALTIME``. Every step's wall time
(``time.perf_counter`` around ``controller.step``) is measured in both modes, less the
``offloop_wait_ms`` the step reports (time blocked on work done off the loop: the GP-NMPC's
background hyperparameter fit), and logged as ``ctrl/compute_ms``. A step whose latency exceeds
one controller period keeps the controller busy: the controller events that fall before it is done
are not run (the previous command stays applied, as in a single-threaded loop) but still log a
row (state, measurement, reference, the applied command, NaN controller info,
``ctrl/compute_skipped = 1``), so the log grid stays uniform. ``ctrl/compute_latency_ms`` is the
time from a step's measurement until its command applied (whole ticks, the CommandDelay not
included); a step is *late* when that exceeds one controller period. ``log.meta["compute"]`` says
how the flight was timed (mode, declared latency, period, late steps, skipped events).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.errors import ConfigError, ShapeError
from aerolearn.interfaces import (
    MAX_REFERENCE_SPEED_M_S,
    ComputeTiming,
    Controller,
    Estimator,
    Reference,
)
from aerolearn.log import TRUTH_NAMES, Log
from aerolearn.models.layout import POS
from aerolearn.models.params import GRAVITY, VehicleParams
from aerolearn.progress import progress_bar
from aerolearn.sim.disturbances import Disturbance, StaticEffect, merge_static
from aerolearn.sim.loop import Effects, Flight, Schedule, ticks_per_event
from aerolearn.sim.outcome import (
    ExitStatus,
    max_total_thrust,
    thrust_bound_problem,
    tracking_figures,
)
from aerolearn.sim.plant import PlantModel
from aerolearn.sim.sensors import Sensor
from aerolearn.sim.settings import RunnerConfig


class FeasibilityWarning(UserWarning):
    """The reference asks more than the vehicle can give (speed, acceleration, thrust or tilt)."""


class ThrustBoundWarning(UserWarning):
    """A controller's thrust bound exceeds what the vehicle's rotors deliver."""


_COMPUTE_OVERRIDE: contextvars.ContextVar[ComputeTiming | None] = contextvars.ContextVar(
    "aerolearn_compute_timing", default=None
)


@contextlib.contextmanager
def compute_timing(mode: ComputeTiming | None) -> Iterator[None]:
    """A context in which every flight flies with computation timing ``mode``, whatever its
    :class:`RunnerConfig` says (``aerolearn run --realtime``); None leaves each flight's own.

    A context variable: it holds in this thread (and in :func:`aerolearn.parallel.pmap`'s tasks,
    which carry it), not in processes started otherwise.
    """
    token = _COMPUTE_OVERRIDE.set(mode)
    try:
        yield
    finally:
        _COMPUTE_OVERRIDE.reset(token)


def compute_timing_override() -> ComputeTiming | None:
    """The mode set by an enclosing :func:`compute_timing` (None outside one)."""
    return _COMPUTE_OVERRIDE.get()


def flown_compute_timing(cfg: RunnerConfig) -> ComputeTiming:
    """The computation timing a flight with ``cfg`` flies: the enclosing :func:`compute_timing`'s
    mode, else ``cfg.compute``."""
    return _COMPUTE_OVERRIDE.get() or cfg.compute


def reference_feasibility(
    vehicle: VehicleParams,
    reference: Reference,
    duration: float,
    cfg: RunnerConfig | None = None,
    dt: float = 0.01,
) -> tuple[dict[str, float], list[str]]:
    """Check before a flight that ``reference`` can be flown by ``vehicle``.

    The reference is sampled every ``dt`` s over ``[0, duration]``. The thrust it requires is
    ``m |a + g e_z|`` (N), compared with ``thrust_margin`` times :func:`max_total_thrust`; its tilt
    is the angle of ``a + g e_z`` from the vertical (deg), compared with ``feasible_tilt_deg``; a
    downward acceleration beyond ``g`` would need negative thrust; the speed (m/s) is compared with
    ``feasible_speed``.

    Returns
    -------
    figures : max speed (m/s), max acceleration (m/s^2), max required thrust (N), the
        vehicle's max thrust (N), max tilt (deg), min vertical specific force ``a_z + g`` (m/s^2)
    problems : one plain sentence per violated limit (empty when feasible)
    """
    cfg = cfg or RunnerConfig()
    ts = np.linspace(0.0, duration, max(2, math.ceil(duration / dt) + 1))
    r = reference.evaluate(ts)
    f = np.asarray(r.acc, dtype=float) + np.array([0.0, 0.0, GRAVITY])
    fn = np.linalg.norm(f, axis=1)
    tilt = np.degrees(np.arctan2(np.linalg.norm(f[:, 0:2], axis=1), f[:, 2]))
    speed = np.linalg.norm(np.asarray(r.vel, dtype=float), axis=1)
    fig = {
        "max_speed_m_s": float(np.nanmax(speed)),
        "max_acceleration_m_s2": float(np.nanmax(np.linalg.norm(r.acc, axis=1))),
        "max_required_thrust_n": float(vehicle.mass * np.nanmax(fn)),
        "max_thrust_n": float(max_total_thrust(vehicle)),
        "max_tilt_deg": float(np.nanmax(tilt)),
        "min_vertical_specific_force_m_s2": float(np.nanmin(f[:, 2])),
    }
    problems: list[str] = []
    if not np.all(np.isfinite(r.pos)) or not np.all(np.isfinite(f)):
        problems.append("the reference has non-finite samples")
    if fig["max_speed_m_s"] > cfg.feasible_speed:
        problems.append(f"speed {fig['max_speed_m_s']:.2f} m/s exceeds {cfg.feasible_speed:g} m/s")
    if fig["max_required_thrust_n"] > cfg.thrust_margin * fig["max_thrust_n"]:
        problems.append(
            f"required thrust m|a+g| = {fig['max_required_thrust_n']:.2f} N exceeds "
            f"{cfg.thrust_margin:g} x the rotors' maximum {fig['max_thrust_n']:.2f} N "
            f"(max acceleration {fig['max_acceleration_m_s2']:.2f} m/s^2)"
        )
    if fig["max_tilt_deg"] > cfg.feasible_tilt_deg:
        problems.append(
            f"tilt of the required thrust {fig['max_tilt_deg']:.1f} deg exceeds "
            f"{cfg.feasible_tilt_deg:g} deg"
        )
    if fig["min_vertical_specific_force_m_s2"] < 0:
        problems.append(
            f"downward acceleration beyond g (a_z + g = "
            f"{fig['min_vertical_specific_force_m_s2']:.2f} m/s^2) needs negative thrust"
        )
    return fig, problems


def tracking_status(figures: Mapping[str, float], cfg: RunnerConfig) -> ExitStatus:
    """``DIVERGED`` if any of :func:`tracking_figures` is above its threshold, else ``OK``."""
    if (
        figures["mean_error_m"] > cfg.diverged_mean_m
        or figures["peak_error_m"] > cfg.diverged_peak_m
        or figures["altitude_excursion_m"] > cfg.diverged_altitude_m
    ):
        return ExitStatus.DIVERGED
    return ExitStatus.OK


def initial_state(position: Sequence[float], yaw: float = 0.0) -> np.ndarray:
    """A 12-state at rest at ``position`` (m) with heading ``yaw`` (rad)."""
    x = np.zeros(12)
    x[POS] = position
    x[8] = yaw
    return x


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
    return PlantModel.get(
        vehicle, cfg.plant, static.ground_effect, static.motor_time_constant_s, static.drag
    )


def _meta(
    vehicle: VehicleParams,
    controller: Controller,
    estimator: Estimator | None,
    flight: Flight,
    cfg: RunnerConfig,
    seed: int,
    duration: float,
    command_bounds: tuple[Sequence[float], Sequence[float]] | None,
    estimate_bounds: Mapping[str, tuple[float, float]] | None,
    meta: Mapping[str, Any] | None,
) -> dict[str, Any]:
    sch = flight.sch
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
        # the disturbance effects updated (and the exits checked) by the plant's C loop
        "effects_compiled": flight.effects.in_loop,
        "hover_thrust": vehicle.hover_thrust,
        "gravity": GRAVITY,
        "compute": compute_meta(flight),
    }
    if meta:
        meta_out.update(meta)
    return meta_out


def compute_meta(flight: Flight) -> dict[str, Any]:
    """How ``flight`` timed its controller: ``log.meta["compute"]`` (see the module docstring).

    ``mode`` (``declared``/``realtime``), ``declared_ms`` (the declared latency, ms),
    ``declared_ticks``, ``period_ms`` (controller period), ``tick_ms``, ``steps`` (steps run),
    ``late_steps`` (steps whose command applied more than one period after their measurement),
    ``skipped_events`` (events not run because the controller was busy), ``events`` (logged
    rows).
    """
    sch = flight.sch
    return {
        "mode": flight.compute.value,
        "declared_ms": flight.compute_latency_s * 1e3,
        "declared_ticks": flight.declared_ticks,
        "period_ms": sch.every_c * sch.tick * 1e3,
        "tick_ms": sch.tick * 1e3,
        "steps": flight.steps,
        "late_steps": flight.late_steps,
        "skipped_events": flight.skipped_events,
        "events": flight.rec.n,
    }


def start_flight(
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
    initial_command: Sequence[float] | None = None,
    compute_latency_s: float | None = None,
) -> Flight:
    """The seeded flight that :func:`simulate` flies, ready at ``t = 0`` (nothing run yet).

    Checks the inputs, builds the plant, the event grid, the sensor and the disturbances' random
    streams (``SeedSequence(seed)`` spawns one for the sensor, then one per disturbance), resets the
    controller and estimator and places the vehicle at ``x0`` (default: at rest at the reference's
    start). :func:`simulate` runs it with ``controller``; :mod:`aerolearn.envs` steps its
    :meth:`Flight.events` generator with an agent's commands (``controller`` then only gives the
    rate; its steps are not timed, so they apply after the declared latency in either mode).
    Parameters as :func:`simulate`. The controller's ``use_compute_timing(mode)``, where it has
    one, is called after its ``reset()`` with the flight's :class:`ComputeTiming`.
    """
    cfg = config or RunnerConfig()
    require(
        duration > 0 and math.isfinite(duration), "duration", "must be a positive number of seconds"
    )
    require(controller.rate_hz > 0, "controller.rate_hz", "must be positive")
    require(
        duration >= 1.0 / controller.rate_hz,
        "duration",
        f"{duration:.3g} s is shorter than one period of the controller {controller.name!r} "
        f"({1e3 / controller.rate_hz:.3g} ms): nothing would be flown"
        + (
            f" (the reference lasts {reference.duration:.3g} s)"
            if math.isfinite(getattr(reference, "duration", math.nan))
            else ""
        ),
    )
    disturbances = tuple(disturbances)
    for d in disturbances:
        if not isinstance(d, Disturbance):
            raise ConfigError(f"disturbances: {d!r} is not a Disturbance")
        d.check_vehicle(vehicle)
    static = merge_static(disturbances)
    model = build_plant(vehicle, cfg, static)

    ss = np.random.SeedSequence(seed)
    sensor_ss, *dist_ss = ss.spawn(1 + len(disturbances))
    sensor = Sensor(cfg.sensors, np.random.default_rng(sensor_ss), tick=cfg.plant.tick)
    for d, s in zip(disturbances, dist_ss, strict=True):
        d.reset(np.random.default_rng(s), duration)
    every_d = ticks_per_event(cfg.disturbance_rate_hz, cfg.plant.tick, "disturbance")
    effects = Effects(vehicle, disturbances, model, cfg, every_d)
    schedule = Schedule.of(
        cfg,
        controller,
        estimator,
        static,
        duration,
        disturbance_stops=not effects.in_loop or sensor.needs_every_visit,
    )
    controller.reset()
    mode = flown_compute_timing(cfg)
    hook = getattr(controller, "use_compute_timing", None)
    if callable(hook):
        hook(mode)
    if compute_latency_s is None:
        compute_latency_s = float(getattr(controller, "compute_latency_s", 0.0) or 0.0)
    require(
        math.isfinite(compute_latency_s) and compute_latency_s >= 0,
        "compute_latency_s",
        "must be a finite number of seconds >= 0",
    )
    if estimator:
        estimator.reset()
    ref0 = reference.evaluate(0.0)
    x = _as_state(x0) if x0 is not None else initial_state(ref0.pos[0], float(ref0.yaw[0]))
    return Flight(
        vehicle,
        controller,
        reference,
        estimator,
        effects,
        cfg,
        schedule,
        model,
        sensor,
        x,
        initial_command,
        duration,
        mode,
        compute_latency_s,
    )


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
    compute_latency_s: float | None = None,
) -> Log:
    """Fly ``controller`` (and ``estimator``) on the plant for ``duration`` s and return the log.

    Parameters
    ----------
    vehicle : the true vehicle (the plant's parameters)
    controller, estimator : objects satisfying the protocols of :mod:`aerolearn.interfaces`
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
    compute_latency_s : the controller's declared computation latency, s: with
        ``config.compute = DECLARED`` a command applies ``ceil(latency / tick)`` ticks after its
        measurement (see the module docstring); None: the controller's ``compute_latency_s``
        attribute, else 0 (a run label's comes from :data:`aerolearn.recipes.COMPUTE_LATENCY`
        through :func:`aerolearn.experiments.flight.fly_built`)
    """
    cfg = config or RunnerConfig()
    flight = start_flight(
        vehicle,
        controller,
        reference,
        duration,
        x0=x0,
        estimator=estimator,
        disturbances=disturbances,
        config=cfg,
        seed=seed,
        initial_command=initial_command,
        compute_latency_s=compute_latency_s,
    )
    feas, problems = reference_feasibility(vehicle, reference, duration, cfg)
    if not feas["max_speed_m_s"] < MAX_REFERENCE_SPEED_M_S:
        raise ConfigError(
            f"reference: its speed reaches {feas['max_speed_m_s']:.3g} m/s, which no multirotor "
            f"can fly (the speed of sound is {MAX_REFERENCE_SPEED_M_S:g} m/s); refused before "
            "the flight"
        )
    if problems:
        warnings.warn(
            f"reference infeasible for {vehicle.name}: " + "; ".join(problems),
            FeasibilityWarning,
            stacklevel=2,
        )
    wall0, cpu0, load0 = time.perf_counter(), time.thread_time(), _load_average()
    bar = progress_bar(
        total=round(duration), unit="s", desc=controller.name, disable=not progress, leave=False
    )
    flight.run(bar if progress else None)
    if progress:  # the last line shows where the flight ended (the loop updates whole seconds)
        bar.update(max(0, round(min(flight.exit_time, duration)) - bar.n))
    bar.close()
    rows = flight.rec.rows
    n = flight.rec.n
    tracking = tracking_figures(rows["state"][:n, 0:3], rows["ref_pos"][:n])
    if flight.status is ExitStatus.OK:
        flight.status = tracking_status(tracking, cfg)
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
    meta_out["tracking"] = tracking
    meta_out["feasibility"] = {**feas, "problems": problems}
    bound_problem = thrust_bound_problem(
        vehicle, meta_out["command_kind"], meta_out["command_upper"]
    )
    meta_out["command_bound_problems"] = [bound_problem] if bound_problem else []
    if bound_problem:
        warnings.warn(f"{controller.name}: {bound_problem}", ThrustBoundWarning, stacklevel=2)
    log = flight.rec.to_log(meta_out)
    log.meta["wall_time_s"] = wall = time.perf_counter() - wall0
    log.meta["machine"] = {
        # CPU time of the thread that flew (controller, estimator, plant) over the flight's wall
        # time: well below 1, the thread waited for a core that other processes held
        "cpu_share": (time.thread_time() - cpu0) / wall if wall > 0 else None,
        "load_average": [load0, _load_average()],  # 1-min load average at the start and the end
        "cpus": os.cpu_count(),
    }
    return log


def _load_average() -> float | None:
    """The machine's 1-minute load average (None where the platform has none)."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None
