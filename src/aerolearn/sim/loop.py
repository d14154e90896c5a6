"""The flight loop: the event grid, the disturbance effects and one flight in progress.

:func:`aerolearn.sim.runner.start_flight` builds a :class:`Flight`; its :meth:`Flight.events`
generator is the loop. The module :mod:`aerolearn.sim.runner` describes what happens at each
event, and how the computation time of a controller step delays its command
(:func:`latency_ticks`, :meth:`Flight.command`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Generator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from aerolearn.errors import ConfigError, ShapeError
from aerolearn.interfaces import (
    OFFLOOP_WAIT_KEY,
    CommandKind,
    ComputeTiming,
    Controller,
    ControlOutput,
    EstimateOutput,
    Estimator,
    Reference,
    RefSample,
)
from aerolearn.models.layout import POS, STATE
from aerolearn.models.params import VehicleParams
from aerolearn.sim.disturbances import Disturbance, Effect, StaticEffect
from aerolearn.sim.effects import CompiledEffect, run_inputs, time_varying
from aerolearn.sim.outcome import ExitStatus
from aerolearn.sim.plant import EXT_SIZE, ChunkEvents, PlantModel
from aerolearn.sim.recorder import Recorder
from aerolearn.sim.sensors import Sensor
from aerolearn.sim.settings import RunnerConfig


def latency_ticks(latency_s: float, tick: float) -> int:
    """``ceil(latency_s / tick)``: whole plant ticks until a command computed in ``latency_s``
    seconds applies (a latency within 1e-9 ticks of a whole number is that number)."""
    if not latency_s > 0:
        return 0
    return max(0, math.ceil(latency_s / tick - 1e-9))


def ticks_per_event(rate_hz: float, tick: float, what: str) -> int:
    """Whole ticks between two events at ``rate_hz`` (Hz; ``tick`` s): the nearest whole number,
    at least one (a faster ``what`` rate is a :class:`~aerolearn.errors.ConfigError`)."""
    n = round(1.0 / (rate_hz * tick))
    if n < 1:
        raise ConfigError(f"{what} rate {rate_hz} Hz exceeds the low-level rate {1 / tick:g} Hz")
    return n


@dataclass(frozen=True)
class Schedule:
    """The event grid of one flight, in plant ticks."""

    tick: float
    n_ticks: int
    every_c: int
    every_e: int  # 0 without an estimator
    every_d: int
    delay_ticks: int
    every_s: int = 0  # sensor sample instants (0: no rate, the sensor samples on request)
    #: whether the loop stops at the disturbance ticks (False: the plant's C loop handles them)
    disturbance_stops: bool = True

    @classmethod
    def of(
        cls,
        cfg: RunnerConfig,
        controller: Controller,
        estimator: Estimator | None,
        static: StaticEffect,
        duration: float,
        disturbance_stops: bool = True,
    ) -> Schedule:
        tick = cfg.plant.tick
        return cls(
            tick=tick,
            n_ticks=round(duration / tick),
            every_c=ticks_per_event(controller.rate_hz, tick, "controller"),
            every_e=ticks_per_event(estimator.rate_hz, tick, "estimator") if estimator else 0,
            every_d=ticks_per_event(cfg.disturbance_rate_hz, tick, "disturbance"),
            delay_ticks=round(static.command_delay_s / tick),
            every_s=(
                max(1, round(1.0 / (cfg.sensors.rate_hz * tick))) if cfg.sensors.rate_hz else 0
            ),
            disturbance_stops=disturbance_stops,
        )

    @property
    def n_log(self) -> int:
        return self.n_ticks // self.every_c + 1

    def next_event(self, k: int, pending: deque[tuple[int, np.ndarray, CommandKind]]) -> int:
        """The first tick after ``k`` at which something happens."""
        n = self.n_ticks
        return min(
            (k // self.every_c + 1) * self.every_c,
            (k // self.every_d + 1) * self.every_d if self.disturbance_stops else n,
            (k // self.every_e + 1) * self.every_e if self.every_e else n,
            (k // self.every_s + 1) * self.every_s if self.every_s else n,
            pending[0][0] if pending else n,
            n,
        )


class Effects:
    """The time-varying disturbance effects, re-evaluated at the disturbance ticks.

    ``vec`` is the plant's effect vector ``[m, KF, Ktau, force (3), torque (3)]``. With a
    compiled plant and every time-varying disturbance compiled (``in_loop``), the plant's C loop
    updates it at the disturbance ticks (``events``); otherwise :meth:`update` evaluates the
    disturbances in Python at each of them.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        disturbances: tuple[Disturbance, ...],
        model: PlantModel,
        cfg: RunnerConfig,
        every_d: int,
    ):
        self.vehicle = vehicle
        self.disturbances = disturbances
        self._eff = Effect(vehicle.mass, vehicle.KF, vehicle.Ktau)
        self.vec = np.zeros(9)
        varying = time_varying(disturbances)
        effect = CompiledEffect.get(disturbances) if model.compiled and varying else None
        self.in_loop = model.compiled and (effect is not None or not varying)
        self.events: ChunkEvents | None = None
        if model.compiled:
            params, tables = run_inputs(disturbances) if effect is not None else (None, [])
            self.events = ChunkEvents(
                every_d,
                cfg.plant.tick,
                cfg.max_impact_speed,
                math.radians(cfg.max_tilt_deg),
                effect,
                (vehicle.mass, vehicle.KF, vehicle.Ktau),
                params,
                tables,
            )

    @property
    def eff(self) -> Effect:
        """The current effects as an :class:`Effect` (a copy where the C loop keeps them)."""
        if not self.in_loop:
            return self._eff
        v = self.vec
        return Effect(float(v[0]), float(v[1]), float(v[2]), v[3:6].copy(), v[6:9].copy())

    def start(self, x: np.ndarray, z: np.ndarray, model: PlantModel) -> None:
        """The effects at ``t = 0`` (state ``x``; ``z`` the plant's extended state)."""
        if self.in_loop and self.events is not None and self.events.has_effect:
            model.effect_at(z, self.vec, 0, self.events)
        else:
            self.update(0.0, x)

    def update(self, t: float, x: np.ndarray) -> None:
        """Evaluate the disturbances in Python at time ``t`` (s) and true state ``x`` (12,) into
        ``vec`` (the disturbance event of a flight whose effects are not ``in_loop``)."""
        v, eff, vec = self.vehicle, self._eff, self.vec
        # the one Effect is reset in place (a new one per event cost more than most disturbances)
        eff.mass, eff.KF, eff.Ktau = v.mass, v.KF, v.Ktau
        eff.force[:] = 0.0
        eff.torque[:] = 0.0
        for d in self.disturbances:
            d.apply(t, x, eff)
        vec[0], vec[1], vec[2] = eff.mass, eff.KF, eff.Ktau
        vec[3:6] = eff.force
        vec[6:9] = eff.torque

    def truth(self) -> tuple[float, ...]:
        """The logged true values, in the order of :data:`~aerolearn.log.TRUTH_NAMES`."""
        v = self.vec
        return (v[0], v[3], v[4], v[5], v[1], v[2])


@dataclass(frozen=True)
class ControllerEvent:
    """What a controller sees at one of its events (yielded by :meth:`Flight.events`).

    Attributes
    ----------
    k : plant tick of the event
    t : time, s
    measurement : the measured 12-state (see :mod:`aerolearn.interfaces`)
    ref : the reference at ``t``
    """

    k: int
    t: float
    measurement: np.ndarray
    ref: RefSample


class Flight:
    """One flight in progress: the plant's extended state and each event of the loop.

    The loop (:meth:`events`, driven by :meth:`run`) visits only event ticks; at each it runs, in
    this order, the exit checks, the disturbance update, the sensor's history, the estimator event,
    the controller event (measurement, fly-away check, command, logging; or, while the controller
    is still busy with an earlier step, a logged row without a step) and the release of due
    (computed and delayed) commands, then advances the plant to the next event.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        controller: Controller,
        reference: Reference,
        estimator: Estimator | None,
        effects: Effects,
        cfg: RunnerConfig,
        schedule: Schedule,
        model: PlantModel,
        sensor: Sensor,
        x: np.ndarray,
        initial_command: Sequence[float] | None,
        duration: float,
        compute: ComputeTiming = ComputeTiming.DECLARED,
        compute_latency_s: float = 0.0,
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
        self.z[STATE] = x
        hover = np.array([0.0, 0.0, x[8], vehicle.hover_thrust])
        self.applied = np.asarray(
            initial_command if initial_command is not None else hover, dtype=float
        )
        self.applied_kind = CommandKind.ATTITUDE_THRUST
        # the rotors start at the initial command's speeds (a lagged motor would otherwise spin up
        # from rest under a vehicle already in the air)
        self.z[18:22] = model.steady_actuators(self.applied, attitude_mode=True)
        self.pending: deque[tuple[int, np.ndarray, CommandKind]] = deque()
        self.effects = effects
        self.rec = Recorder(schedule.n_log)
        self.estimate: EstimateOutput | None = None
        self.status, self.exit_time = ExitStatus.OK, duration
        self.effects.start(x, self.z, model)
        self.compute, self.compute_latency_s = compute, float(compute_latency_s)
        self.declared_ticks = latency_ticks(self.compute_latency_s, schedule.tick)
        #: tick from which the controller is free again (its last step's command has applied)
        self.busy_until = 0
        #: wall time of the step being answered, s (set by :meth:`run`; None: not timed)
        self.step_wall_s: float | None = None
        self.late_steps = self.skipped_events = self.steps = 0

    # ---------------------------------------------------------------------- events
    def physical_exit(self) -> ExitStatus | None:
        """Non-finite state, a crash (impact speed or tilt), or None."""
        z, x, cfg = self.z, self.z[STATE], self.cfg
        if not np.all(np.isfinite(z)):
            return ExitStatus.NON_FINITE
        if z[22] > cfg.max_impact_speed or max(abs(x[6]), abs(x[7])) > math.radians(
            cfg.max_tilt_deg
        ):
            return ExitStatus.CRASH
        return None

    def estimator_event(self, t: float, x: np.ndarray) -> None:
        """The estimator event at ``t`` (s): a measurement of ``x``, the estimator's update with
        the applied command, and the estimate's log columns at its first answer."""
        assert self.estimator is not None
        m_e = self.sensor.measure(t, x)
        self.estimate = self.estimator.update(t, m_e, self.applied.copy())
        self.rec.first_estimate(self.estimate)

    def observe(self, t: float, x: np.ndarray) -> tuple[np.ndarray, RefSample] | ExitStatus:
        """The controller event's first half: measure, evaluate the reference, check for a fly-away.

        Returns ``(measurement, reference sample)``, or ``FLY_AWAY`` when the true position is
        more than ``fly_away_m`` from the reference.
        """
        meas = self.sensor.measure(t, x)
        ref = self.reference.evaluate(t)
        if np.linalg.norm(x[POS] - ref.pos[0]) > self.cfg.fly_away_m:
            return ExitStatus.FLY_AWAY
        return meas, ref

    def command(
        self,
        k: int,
        t: float,
        x: np.ndarray,
        meas: np.ndarray,
        ref: RefSample,
        out: ControlOutput,
    ) -> None:
        """The controller event's second half: queue the command ``out`` and log the row.

        The command applies ``ceil(latency / tick)`` ticks after ``k`` (plus the command delay):
        the declared latency, or in ``REALTIME`` the step's measured wall time less its
        ``offloop_wait_ms``; the controller is busy until then.
        """
        cmd = np.asarray(out.command, dtype=float)
        if cmd.shape != (4,):
            raise ShapeError(
                f"controller {self.controller.name} returned a command of shape {cmd.shape}"
            )
        compute_s = math.nan
        if self.step_wall_s is not None:
            wait_ms = float(out.info.get(OFFLOOP_WAIT_KEY, 0.0))
            wait_s = wait_ms / 1e3 if math.isfinite(wait_ms) and wait_ms > 0 else 0.0
            compute_s = max(0.0, self.step_wall_s - wait_s)
        if self.compute is ComputeTiming.REALTIME and math.isfinite(compute_s):
            ticks = latency_ticks(compute_s, self.sch.tick)
        else:
            ticks = self.declared_ticks
        self.busy_until = k + ticks
        self.steps += 1
        if ticks > self.sch.every_c:
            self.late_steps += 1
        self.pending.append((k + ticks + self.sch.delay_ticks, cmd, out.kind))
        self.rec.record(
            t, x, meas, ref, cmd, self.z[18:22], self.effects.truth(), out.info, self.estimate
        )
        self.rec.timing(compute_s * 1e3, ticks * self.sch.tick * 1e3, skipped=False)

    def busy(self, k: int, t: float, x: np.ndarray, meas: np.ndarray, ref: RefSample) -> None:
        """A controller event while the controller still computes an earlier step: no step runs,
        the applied command stays, and the row logs it (NaN controller info)."""
        self.release_due_commands(k)
        self.skipped_events += 1
        self.rec.record(
            t,
            x,
            meas,
            ref,
            self.applied.copy(),
            self.z[18:22],
            self.effects.truth(),
            {},
            self.estimate,
        )
        self.rec.timing(math.nan, math.nan, skipped=True)

    def release_due_commands(self, k: int) -> None:
        """Apply the queued commands whose tick (computation latency and command delay) is ``k``
        or earlier."""
        while self.pending and self.pending[0][0] <= k:
            _, self.applied, self.applied_kind = self.pending.popleft()

    def advance(self, k: int, nxt: int) -> int:
        """Advance the plant from tick ``k`` towards ``nxt``; returns the tick reached (before
        ``nxt`` where the C loop found a physical exit at a disturbance tick)."""
        attitude = self.applied_kind is CommandKind.ATTITUDE_THRUST
        events = self.effects.events
        if events is None:
            self.z = self.model.advance(self.z, self.applied, self.effects.vec, nxt - k, attitude)
            return nxt
        if self.applied.dtype != np.float64 or not self.applied.flags.c_contiguous:
            self.applied = np.ascontiguousarray(self.applied, dtype=float)
        z = (
            self.z.copy()
        )  # a new array per chunk, as before: views of the last one stay as they were
        done = self.model.advance_chunk(
            z, self.applied, self.effects.vec, k, nxt - k, attitude, events
        )
        self.z = z
        return k + done

    # ---------------------------------------------------------------------- loop
    def events(self, bar: Any | None = None) -> Generator[ControllerEvent, ControlOutput, None]:
        """The loop as a generator, one step per controller event.

        It yields a :class:`ControllerEvent` (tick, time, measurement, reference sample) at each
        controller event and expects the :class:`ControlOutput` for it back (``send``); it returns
        when the flight ends (``status`` and ``exit_time`` then say how). :meth:`run` drives it with
        ``self.controller``; :mod:`aerolearn.envs` drives it with an agent's actions.
        """
        sch = self.sch
        k = 0
        while True:
            if bar is not None and int(k * sch.tick) > bar.n:
                bar.update(int(k * sch.tick) - bar.n)
            t = k * sch.tick
            x = self.z[STATE]
            status = self.physical_exit()
            if status is not None:
                self.status, self.exit_time = status, t
                return
            if k % sch.every_d == 0 and not self.effects.in_loop:
                self.effects.update(t, x)
            self.sensor.record(t, x)
            if self.estimator and k % sch.every_e == 0:
                self.estimator_event(t, x)
            if k % sch.every_c == 0 and not self.rec.full:
                seen = self.observe(t, x)
                if isinstance(seen, ExitStatus):
                    self.status, self.exit_time = seen, t
                    return
                meas, ref = seen
                if k < self.busy_until:
                    self.busy(k, t, x, meas, ref)
                else:
                    self.step_wall_s = None
                    out = yield ControllerEvent(k, t, meas, ref)
                    self.command(k, t, x, meas, ref, out)
            self.release_due_commands(k)
            if k >= sch.n_ticks:
                return
            nxt = sch.next_event(k, self.pending)
            k = self.advance(k, nxt)

    def run(self, bar: Any | None) -> None:
        """Fly to the end with ``self.controller`` answering every controller event."""
        loop = self.events(bar)
        ev = next(loop, None)
        while ev is not None:
            t0 = time.perf_counter()
            out = self.controller.step(ev.t, ev.measurement, self.reference, self.estimate)
            self.step_wall_s = time.perf_counter() - t0
            try:
                ev = loop.send(out)
            except StopIteration:
                ev = None
