"""The graded flights of one episode (thesis §6.4.3) of the tuned NMPC
(:class:`~aerolearn.tuning.nmpc.TunedNmpc`, thesis §6.3).

Every flight flies in the world of :attr:`FlightModesConfig.profile` (:func:`tuning_world`):
on ``flight`` (the default) the physics plant gets the vehicle's mismatches and the controller
the sensing setup's estimate, and the flights are graded on that estimate (a robot's flight can
only be graded on its estimate); on ``ideal`` they fly the plant as the NMPC models it and are
graded on the true state.

An episode flies the three modes in turn (hover, move to a setpoint, sequential setpoints 0.6–1.2 m
apart) on a plant (the DNN plant through :func:`fly_model`, or the physics plant through
:func:`fly_physics`) and stops at the first mode graded negative (Algorithm 1). A flight itself
stops early when its grade is certain to be negative (:class:`~aerolearn.tuning.grading.RunningCheck`),
on a fly-away or on a crash.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from aerolearn.config import as_enum, require
from aerolearn.control.nmpc import PositionNmpc
from aerolearn.interfaces import Reference, RefSample
from aerolearn.models.layout import POS
from aerolearn.models.params import GRAVITY, VehicleParams, load_vehicle
from aerolearn.references.trajectories import (
    Hover,
    MoveToSetpoint,
    SequentialSetpoints,
    random_setpoints,
)
from aerolearn.sim.disturbances import Disturbance
from aerolearn.sim.profile import PlantProfile, World, resolve_world
from aerolearn.sim.runner import initial_state, simulate
from aerolearn.sim.sensors import Sensor, SensorConfig
from aerolearn.sim.settings import RunnerConfig
from aerolearn.tuning.grading import (
    FlightMode,
    GradingConfig,
    ModeGrade,
    RunningCheck,
    criteria,
    decayed_tolerances,
    grade_mode,
    table_tolerances,
    world_velocity,
    world_velocity_row,
)
from aerolearn.tuning.nmpc import WeightSet

#: the flight modes in the order Algorithm 1 flies them
MODES: tuple[FlightMode, ...] = (FlightMode.HOVER, FlightMode.MOVE, FlightMode.SEQUENTIAL)


class HorizonReference(enum.StrEnum):
    """What the NMPC of a graded flight sees of the reference over its horizon."""

    #: the reference of the current sample held over the whole horizon,
    #: ``x^r_k = x^r_{N_c} = x^r(t_j)`` (thesis ch. 6): the NMPC does not see a step coming, so
    #: the settling time (Table 6.1) measures how the weights settle after the step
    CONSTANT = "constant"
    #: the reference's own window ``x^r(t_j + k dt)`` (a preview: the NMPC starts towards the
    #: next setpoint about ``N dt`` early, which the grading scores as never settled)
    PREVIEW = "preview"


class HeldReference:
    """A reference whose horizon window holds its current sample: ``x^r_k = x^r(t0)`` for every
    ``k`` (:attr:`HorizonReference.CONSTANT`); :meth:`evaluate` is the wrapped reference's.

    Parameters
    ----------
    reference : the wrapped reference
    """

    def __init__(self, reference: Reference) -> None:
        self.reference = reference
        self.duration = reference.duration

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """The wrapped reference at times ``t`` (s)."""
        return self.reference.evaluate(t)

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """The reference at ``t0`` repeated ``n`` times (times ``t0 + k dt``, s)."""
        k = self.reference.evaluate(float(t0))
        rep = np.ones((n, 1))
        return RefSample(
            t=float(t0) + dt * np.arange(n),
            pos=rep * np.asarray(k.pos, float).reshape(1, 3),
            vel=rep * np.asarray(k.vel, float).reshape(1, 3),
            acc=rep * np.asarray(k.acc, float).reshape(1, 3),
            yaw=np.full(n, float(np.asarray(k.yaw).reshape(-1)[0])),
        )


@dataclass(frozen=True)
class FlightModesConfig:
    """The three flight modes.

    Attributes
    ----------
    hover_point : hover position, m; hover_duration : s
    move_goal : setpoint of the move (stepped at t = 0 from ``hover_point``), m; move_duration : s
    seq_points : number of sequential setpoints (including the start); seq_dwell : s per setpoint
    seq_seed : seed of the setpoints (0.6–1.2 m apart)
    hover_offset : initial position offset of the hover from its point, m (the hover is graded on
        how it recovers, not on holding an exact equilibrium)
    profile : the world every tuning flight flies in (:class:`~aerolearn.sim.profile.PlantProfile`):
        ``flight`` (the default: the vehicle's mismatches on the physics plant, and the sensing
        setup's estimate, which the controller sees and the grading reads) or ``ideal`` (the plant
        as the NMPC models it, graded on the true state: the tuning before the flight profile)
    meas_noise : standard deviations of the controller's measurement noise per 12-state channel
        group ``(position m, velocity m/s, attitude rad, rate rad/s)`` (None: the profile's, none
        on ``ideal``, the sensing setup's on ``flight``)
    noise_seed : seed of the measurement noise (the same for every weight set)
    horizon_reference : what the NMPC sees of the reference over its horizon
        (:class:`HorizonReference`): ``constant`` (the thesis: the current setpoint held over the
        horizon) or ``preview`` (the reference's own future, aerolearn before issue #22)
    fly_away_m : distance from the reference that ends a flight as a fly-away, m
    max_tilt_deg : roll/pitch that ends a flight as a crash, deg
    """

    hover_point: tuple[float, float, float] = (0.0, 0.0, 1.2)
    hover_duration: float = 5.0
    move_goal: tuple[float, float, float] = (0.8, 0.6, 1.5)
    move_duration: float = 6.0
    seq_points: int = 4
    seq_dwell: float = 5.0
    seq_seed: int = 0
    hover_offset: tuple[float, float, float] = (0.03, -0.03, -0.03)
    profile: PlantProfile = PlantProfile.FLIGHT
    meas_noise: tuple[float, float, float, float] | None = None
    noise_seed: int = 0
    horizon_reference: HorizonReference = HorizonReference.CONSTANT
    fly_away_m: float = 3.0
    max_tilt_deg: float = 80.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "profile", as_enum(PlantProfile, self.profile, "modes.profile"))
        object.__setattr__(
            self,
            "horizon_reference",
            as_enum(HorizonReference, self.horizon_reference, "modes.horizon_reference"),
        )
        require(
            self.meas_noise is None
            or (len(self.meas_noise) == 4 and all(v >= 0 for v in self.meas_noise)),
            "meas_noise",
            "four standard deviations >= 0 (position, velocity, attitude, rate)",
        )
        require(self.hover_duration > 0, "hover_duration", "must be positive (s)")
        require(self.move_duration > 0, "move_duration", "must be positive (s)")
        require(self.seq_points >= 2, "seq_points", "must be >= 2")
        require(self.seq_dwell > 0, "seq_dwell", "must be positive (s)")
        require(self.fly_away_m > 0, "fly_away_m", "must be positive (m)")


@dataclass(frozen=True)
class ModeFlight:
    """What is flown in one mode: the reference, its duration (s) and its segment starts (s)."""

    mode: FlightMode
    reference: Reference
    duration: float
    segment_times: tuple[float, ...] = (0.0,)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def x0(self) -> np.ndarray:
        """Initial 12-state: at rest at the reference's start plus the offset (m)."""
        k = self.reference.evaluate(0.0)
        x = initial_state(np.asarray(k.pos[0]) + np.asarray(self.offset), float(k.yaw[0]))
        return x


class CachedReference:
    """A reference whose horizon windows are computed once and then reused.

    Every episode of a session flies the same three references at the same sample times, so the
    NMPC asks for the same windows thousands of times; this returns the arrays computed the first
    time (read-only), which are exactly what the reference would compute again.

    Parameters
    ----------
    reference : the wrapped reference
    """

    def __init__(self, reference: Reference) -> None:
        self.reference = reference
        self.duration = reference.duration
        self._windows: dict[tuple[float, float, int], RefSample] = {}

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """The wrapped reference at times ``t`` (s)."""
        return self.reference.evaluate(t)

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """The wrapped reference's window at ``t0 + k dt``, ``k < n`` (cached)."""
        key = (float(t0), float(dt), int(n))
        hit = self._windows.get(key)
        if hit is None:
            hit = self.reference.window(t0, dt, n)
            for a in (hit.t, hit.pos, hit.vel, hit.acc, hit.yaw):
                a.flags.writeable = False
            self._windows[key] = hit
        return hit


def noise_std(cfg: FlightModesConfig) -> np.ndarray:
    """The (12,) measurement noise standard deviations that ``cfg.meas_noise`` gives (state
    units; zeros where it is unset: on ``flight`` the sensing setup's apply then, see
    :func:`tuning_world`)."""
    return np.repeat(np.asarray(cfg.meas_noise or (0.0,) * 4, float), 3)


def tuning_world(vehicle: VehicleParams | None, cfg: FlightModesConfig | None = None) -> World:
    """The world of ``cfg.profile`` for ``vehicle`` (None: the thesis's micro quadrotor) that the
    tuning flights fly in (:func:`aerolearn.sim.profile.resolve_world`).

    On ``ideal`` its measurement is ``cfg.meas_noise``'s white noise (none where unset) without
    latency, the measurement of the tuning flights before the profiles; on ``flight`` the vehicle
    class's sensing setup (rate, latency, coloured noise; ``cfg.meas_noise`` overrides its noise
    standard deviations) and its mismatches as disturbances.
    """
    c = cfg or FlightModesConfig()
    veh = vehicle if vehicle is not None else load_vehicle("quad-micro")
    if c.profile is PlantProfile.IDEAL:
        return resolve_world(veh, c.profile, noise_std=tuple(float(v) for v in noise_std(c)))
    std = None if c.meas_noise is None else tuple(float(v) for v in noise_std(c))
    return resolve_world(veh, c.profile, noise_std=std)


def mode_flight(mode: FlightMode, cfg: FlightModesConfig | None = None) -> ModeFlight:
    """The reference of a flight mode (held over the NMPC's horizon unless
    ``cfg.horizon_reference`` is ``preview``)."""
    c = cfg or FlightModesConfig()
    f = _mode_flight(mode, c)
    if c.horizon_reference is HorizonReference.CONSTANT:
        return ModeFlight(f.mode, HeldReference(f.reference), f.duration, f.segment_times, f.offset)
    return f


def _mode_flight(mode: FlightMode, c: FlightModesConfig) -> ModeFlight:
    ref: Reference
    if mode is FlightMode.HOVER:
        ref = Hover(point=c.hover_point, duration=c.hover_duration)
        return ModeFlight(mode, ref, c.hover_duration, offset=c.hover_offset)
    if mode is FlightMode.MOVE:
        ref = MoveToSetpoint(
            start=c.hover_point,
            goal=c.move_goal,
            duration=c.move_duration,
            t_start=0.0,
            move_time=0.0,
        )
        return ModeFlight(mode, ref, c.move_duration)
    pts = random_setpoints(c.seq_points, seed=c.seq_seed, start=c.hover_point)
    ref = SequentialSetpoints(points=pts, dwell=c.seq_dwell)
    dur = c.seq_points * c.seq_dwell
    return ModeFlight(mode, ref, dur, tuple(k * c.seq_dwell for k in range(c.seq_points)))


class ModelPlant(Protocol):
    """A discrete-time plant at the controller rate (the DNN plant)."""

    dt: float

    def reset(self, x0: np.ndarray, u0: np.ndarray) -> None:
        """Start at rest in 12-state ``x0`` with the command ``u0`` held in the past."""

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply the command ``u`` (rad, rad, rad, N) for one interval; return the next 12-state."""


@dataclass
class FlightTrace:
    """A graded flight's samples at the controller rate.

    Attributes
    ----------
    t : (n,) s; state : (n, 12) the graded 12-state: the true state on the ``ideal`` profile,
    the estimate the controller saw on ``flight`` (the DNN plant's state, learnt from estimates,
    on either); ref_pos, ref_vel : (n, 3) m, m/s; command : (n, 4) rad, rad, rad, N;
    status : "ok", "fly-away", "crash", "stopped-early"; extra : ``truth`` (the true state of a
    physics-plant flight graded on its estimate), ``plant`` (the world's meta)
    """

    t: np.ndarray
    state: np.ndarray
    ref_pos: np.ndarray
    ref_vel: np.ndarray
    command: np.ndarray
    status: str = "ok"
    extra: dict = field(default_factory=dict)


def fly_model(
    plant: ModelPlant,
    controller: PositionNmpc,
    flight: ModeFlight,
    tol: np.ndarray | None = None,
    cfg: FlightModesConfig | None = None,
    world: World | None = None,
) -> FlightTrace:
    """Fly ``controller`` on a discrete plant at its rate; stop early on a certain negative grade
    (``tol`` given), a fly-away or a crash.

    The controller sees the plant's state with the noise of ``world``'s measurement (default
    :func:`tuning_world` of ``cfg``; its coloured noise through
    :class:`~aerolearn.sim.sensors.Sensor`, seeded with ``cfg.noise_seed``). Its latency and rate
    are not added: the DNN plant learnt from the estimates of flights in that world (thesis
    §6.4.1), so its state is already the delayed estimate, sampled at the controller's rate, less
    the noise it averages out.
    """
    c = cfg or FlightModesConfig()
    w = world if world is not None else tuning_world(None, c)
    dt = plant.dt
    n = round(flight.duration / dt) + 1
    ref = flight.reference
    kin = ref.evaluate(np.arange(n) * dt)
    rpos, rvel = np.asarray(kin.pos, float), np.asarray(kin.vel, float)
    x = flight.x0()
    sensor = Sensor(
        SensorConfig(noise_std=w.sensors.noise_std, noise_tau_s=w.sensors.noise_tau_s),
        np.random.default_rng(c.noise_seed),
    )
    hover = np.array([0.0, 0.0, x[8], controller.config.mass * GRAVITY])
    plant.reset(x, hover)
    controller.reset()
    check = RunningCheck(tol, n, dt) if tol is not None else None
    states, cmds = np.full((n, 12), np.nan), np.full((n, 4), np.nan)
    status = "ok"
    tilt = math.radians(c.max_tilt_deg)
    k = 0
    for k in range(n):
        states[k] = x
        if not np.all(np.isfinite(x)):
            status = "crash"
            break
        if x[2] < 0.0 or max(abs(x[6]), abs(x[7])) > tilt:
            status = "crash"
            break
        if np.linalg.norm(x[POS] - rpos[k]) > c.fly_away_m:
            status = "fly-away"
            break
        if check is not None:
            v = world_velocity_row(x)
            if not check.update(x[POS] - rpos[k], v - rvel[k]):
                status = "stopped-early"
                break
        u = controller.step(k * dt, sensor.measure(k * dt, x), ref, None).command
        cmds[k] = u
        if k < n - 1:
            x = plant.step(u)
    m = k + 1
    return FlightTrace(
        np.arange(m) * dt, states[:m], rpos[:m], rvel[:m], cmds[:m], status, {"plant": w.meta()}
    )


def fly_physics(
    vehicle: VehicleParams,
    controller: PositionNmpc,
    flight: ModeFlight,
    disturbances: Sequence[Disturbance] = (),
    seed: int = 0,
    cfg: FlightModesConfig | None = None,
    world: World | None = None,
) -> FlightTrace:
    """Fly ``controller`` on the physics plant (:func:`aerolearn.sim.runner.simulate`) in
    ``world`` (default :func:`tuning_world` of ``vehicle`` and ``cfg``): its mismatches added to
    ``disturbances``, its measurement given to the controller. On ``flight`` the trace is the
    estimate (``log.meas``, what the robot's grading would read; the true state in
    ``extra["truth"]``), on ``ideal`` the true state."""
    c = cfg or FlightModesConfig()
    w = world if world is not None else tuning_world(vehicle, c)
    log = simulate(
        vehicle,
        controller,
        flight.reference,
        flight.duration,
        x0=flight.x0(),
        disturbances=(*disturbances, *w.disturbances),
        config=RunnerConfig(
            fly_away_m=c.fly_away_m, max_tilt_deg=c.max_tilt_deg, sensors=w.sensors
        ),
        seed=seed,
        meta={"plant": w.meta()},
    )
    st = log.meta["exit_status"]
    status = {"ok": "ok", "fly-away": "fly-away"}.get(st, "crash")
    extra: dict = {"plant": w.meta()}
    state = log.state
    if w.profile is PlantProfile.FLIGHT:
        state, extra["truth"] = log.meas, log.state
    return FlightTrace(log.t, state, log.ref_pos, log.ref_vel, log.command, status, extra)


def grade_trace(
    trace: FlightTrace,
    flight: ModeFlight,
    n_positive: int,
    grading: GradingConfig | None = None,
) -> ModeGrade:
    """Grade a flight (a flight that did not finish is graded ``-G_max`` with its reason)."""
    g = grading or GradingConfig()
    dt = float(trace.t[1] - trace.t[0]) if trace.t.size > 1 else 0.02
    if trace.status != "ok" or trace.t.size < 3:
        return grade_mode(flight.mode, np.full(13, np.inf), n_positive, g, trace.status or "crash")
    starts = tuple(sorted({min(round(s / dt), trace.t.size - 1) for s in flight.segment_times}))
    vals = criteria(
        dt,
        trace.state[:, POS],
        world_velocity(trace.state),
        trace.ref_pos,
        trace.ref_vel,
        starts,
        g.settle_band_m,
        g.ss_window_s,
        g.jerk_smooth_s,
    )
    return grade_mode(flight.mode, vals, n_positive, g)


@dataclass(frozen=True)
class EpisodeResult:
    """One weight set's episode.

    Attributes
    ----------
    weights : the weight set
    grade : mean of the three modes' grades if all are positive, else ``-G_max``
    modes : the flown modes' grades (stops at the first negative one)
    """

    weights: WeightSet
    grade: float
    modes: tuple[ModeGrade, ...]

    @property
    def positive(self) -> bool:
        """Whether every mode graded positively."""
        return self.grade > 0


def run_episode(
    weights: WeightSet,
    fly: Callable[[ModeFlight, np.ndarray], FlightTrace],
    n_positive: int,
    modes_cfg: FlightModesConfig | None = None,
    grading: GradingConfig | None = None,
) -> EpisodeResult:
    """Fly and grade the three modes with ``fly(flight, current_tolerances)``; stop at a negative."""
    g = grading or GradingConfig()
    out = []
    for mode in MODES:
        flight = mode_flight(mode, modes_cfg)
        tol = decayed_tolerances(table_tolerances(mode, g), n_positive, g.decay)
        mg = grade_trace(fly(flight, tol), flight, n_positive, g)
        out.append(mg)
        if mg.grade <= 0:
            return EpisodeResult(weights, -g.g_max, tuple(out))
    return EpisodeResult(weights, float(np.mean([m.grade for m in out])), tuple(out))


def episode_criteria(
    fly: Callable[[ModeFlight, np.ndarray | None], FlightTrace],
    modes_cfg: FlightModesConfig | None = None,
    grading: GradingConfig | None = None,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """The criteria of all three modes, each flown to its end (no early stop, and every mode
    flown whatever the one before graded): what a tolerance of any size would grade.

    ``fly(flight, None)`` flies one mode without a running check. A flight that did not finish
    (a fly-away or a crash) has every criterion ``inf``.

    Returns
    -------
    (3, 13) criteria in :data:`MODES` and :data:`~aerolearn.tuning.grading.CRITERIA` order
    (m, m/s, m/s^3, m, s), and each mode's flight status ("ok", "fly-away", "crash")
    """
    g = grading or GradingConfig()
    vals, status = np.empty((len(MODES), 13)), []
    for i, mode in enumerate(MODES):
        flight = mode_flight(mode, modes_cfg)
        trace = fly(flight, None)
        vals[i] = grade_trace(trace, flight, 0, g).criteria
        status.append(trace.status)
    return vals, tuple(status)
