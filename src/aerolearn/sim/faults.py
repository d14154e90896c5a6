"""Typed, seeded fault injectors: what a controller meets when the world is not as modelled.

A :class:`Fault` is a frozen description (kind, onset, duration, magnitude, sign, direction,
per-sample rate, channels, seed); :func:`inject` turns it into the pieces of one flight:

* **sensor side** (:class:`MeasurementFault`): NaN or inf measurements, dropped measurements
  (the previous one is delivered again), late measurements (an extra delay), 10 sigma outliers, a
  frozen sensor. The controller and the estimator each see the faulted measurement through
  :class:`FaultyController` and :class:`FaultyEstimator`; the runner's log keeps the true sensor
  output, so a figure shows what really happened.
* **controller side**: an injected solver failure. Every OCP solver the controller or estimator
  holds (anything with ``inject_failure``, see :meth:`aerolearn.ocp.solver.OcpSolver.inject_failure`)
  fails its next solve with ``SOLVER_ERROR`` at the fault's rate; the controller's own fallback
  path then acts. A controller without a solver (PID, FLC) has nothing to fail:
  :func:`applies` says so.
* **actuator side**: saturation. The total-thrust command is capped at ``magnitude`` times the
  hover thrust (an actuator command: each rotor speed at ``magnitude`` times the hover speed).
* **plant side** (disturbances of :mod:`aerolearn.sim.disturbances`): a sudden mass change
  (:class:`MassStep`), a wind force beyond the NMHE's force bound (:class:`ForcePulse`), an
  unmodelled drag (:class:`LinearDrag`), and an inertia mismatch (:func:`plant_vehicle`: the plant
  flies a vehicle whose inertia is scaled while every controller keeps the nominal one).
* **reference side** (:class:`JumpedReference`): a step of ``magnitude`` m in the horizontal
  direction ``azimuth_rad``.

:class:`FaultyController` also records, every step, ``fault_active`` (1 inside the fault's window)
and ``raw_nonfinite`` (non-finite entries of the wrapped controller's own command) in its info
record, so a campaign counts non-finite commands even where the saturation would have clipped
them. A fault is active on ``onset_s <= t < onset_s + duration_s``; the model-mismatch faults
(inertia, drag) act over the whole flight whatever their onset.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.interfaces import CommandKind, ControlOutput, EstimateOutput, Reference, RefSample
from aerolearn.models.dynamics import body_to_world_velocity
from aerolearn.models.params import VehicleParams
from aerolearn.sim.disturbances import Disturbance, Effect


class FaultKind(enum.Enum):
    """The fault types of a campaign (the value is the name used in tables and configs)."""

    #: no fault: the baseline of every label
    NONE = "none"
    #: measurements replaced by NaN (magnitude NaN) or +-inf (magnitude inf, sign) in ``channels``
    NAN_MEASUREMENT = "nan-measurement"
    #: a measurement is lost with probability ``rate``; the previous one is delivered again
    DROPPED_MEASUREMENT = "dropped-measurement"
    #: measurements arrive ``magnitude`` s late
    LATE_MEASUREMENT = "late-measurement"
    #: with probability ``rate`` a sample carries ``magnitude`` sigma (10) of random sign on
    #: every channel in ``channels`` (sigma: the flight's sensor noise, floored at
    #: :data:`OUTLIER_SIGMA_FLOOR`)
    OUTLIER = "outlier"
    #: every OCP solver fails its solve with probability ``rate``
    SOLVER_FAILURE = "solver-failure"
    #: thrust (or rotor speed) capped at ``magnitude`` times hover
    ACTUATOR_SATURATION = "actuator-saturation"
    #: the true mass jumps by ``sign * magnitude`` (relative, 0.4)
    MASS_CHANGE = "mass-change"
    #: a horizontal force of ``magnitude`` N (beyond the NMHE's bound) along ``azimuth_rad``
    WIND_BEYOND_BOUNDS = "wind-beyond-bounds"
    #: the channels in ``channels`` repeat their value at the onset
    FROZEN_SENSOR = "frozen-sensor"
    #: the reference steps by ``magnitude`` m (5) along ``azimuth_rad``
    REFERENCE_JUMP = "reference-jump"
    #: the plant's inertia is ``1 + sign * magnitude`` (0.2) times the model's, whole flight
    INERTIA_MISMATCH = "inertia-mismatch"
    #: a drag ``-magnitude * v`` (N s/m, world frame) no controller models, whole flight
    UNMODELLED_DRAG = "unmodelled-drag"


#: faults that act on the measurements
SENSOR_FAULTS = frozenset(
    {
        FaultKind.NAN_MEASUREMENT,
        FaultKind.DROPPED_MEASUREMENT,
        FaultKind.LATE_MEASUREMENT,
        FaultKind.OUTLIER,
        FaultKind.FROZEN_SENSOR,
    }
)

#: faults that change the plant against the controllers' model
MODEL_FAULTS = frozenset(
    {FaultKind.MASS_CHANGE, FaultKind.INERTIA_MISMATCH, FaultKind.UNMODELLED_DRAG}
)

#: an outlier's sigma where the flight's sensor noise of a channel is zero (state units)
OUTLIER_SIGMA_FLOOR = 0.01


@dataclass(frozen=True)
class Fault:
    """One fault of one flight.

    Attributes
    ----------
    kind : the fault type
    onset_s : start of the fault, s
    duration_s : how long it lasts, s (``inf``: to the end of the flight)
    magnitude : size, in the unit of the kind (see :class:`FaultKind`): NaN or inf (value
        injected), s (delay), sigma multiples (outlier), fraction of hover (saturation), relative
        change (mass, inertia), N (wind), m (jump), N s/m (drag); unused otherwise
    sign : +1 or -1 (inf measurements, mass and inertia change)
    azimuth_rad : horizontal direction of a wind force or a reference jump, rad
    rate : per-sample probability inside the window (drops, outliers, solver failures, NaN)
    channels : the state channels a sensor fault touches (0-11)
    seed : the injector's own random stream
    """

    kind: FaultKind
    onset_s: float = 0.0
    duration_s: float = math.inf
    magnitude: float = 0.0
    sign: float = 1.0
    azimuth_rad: float = 0.0
    rate: float = 1.0
    channels: tuple[int, ...] = tuple(range(12))
    seed: int = 0

    def __post_init__(self) -> None:
        require(isinstance(self.kind, FaultKind), "fault.kind", "a FaultKind")
        require(
            math.isfinite(self.onset_s) and self.onset_s >= 0, "fault.onset_s", "must be >= 0 s"
        )
        require(self.duration_s > 0, "fault.duration_s", "must be positive (s)")
        require(self.sign in (-1.0, 1.0), "fault.sign", "must be +1 or -1")
        require(0.0 <= self.rate <= 1.0, "fault.rate", "must be in [0, 1]")
        require(
            len(self.channels) > 0 and all(0 <= c < 12 for c in self.channels),
            "fault.channels",
            "needs state channels in 0..11",
        )
        k = self.kind
        if k is not FaultKind.NAN_MEASUREMENT:
            require(math.isfinite(self.magnitude), "fault.magnitude", "must be finite")
        else:
            require(
                math.isnan(self.magnitude) or math.isinf(self.magnitude),
                "fault.magnitude",
                "NaN or inf: the value injected",
            )
        if k is FaultKind.ACTUATOR_SATURATION:
            require(self.magnitude >= 0, "fault.magnitude", "a fraction of hover >= 0")
        if k in (FaultKind.MASS_CHANGE, FaultKind.INERTIA_MISMATCH):
            require(0 <= self.magnitude < 1, "fault.magnitude", "a relative change in [0, 1)")
        if k in (FaultKind.LATE_MEASUREMENT, FaultKind.UNMODELLED_DRAG, FaultKind.OUTLIER):
            require(self.magnitude >= 0, "fault.magnitude", "must be >= 0")

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` (s)."""
        if self.kind in (FaultKind.INERTIA_MISMATCH, FaultKind.UNMODELLED_DRAG):
            return True
        if self.kind is FaultKind.NONE:
            return False
        return self.onset_s <= t < self.onset_s + self.duration_s

    @property
    def direction(self) -> np.ndarray:
        """Unit horizontal vector of ``azimuth_rad`` (3,)."""
        return np.array([math.cos(self.azimuth_rad), math.sin(self.azimuth_rad), 0.0])


# ----------------------------------------------------------------------------------- sensor side
class MeasurementFault:
    """The sensor-side fault as one consumer (controller or estimator) sees it.

    Parameters
    ----------
    fault : the fault (a kind outside :data:`SENSOR_FAULTS` passes measurements through)
    sigma : the flight's measurement noise per channel (12,), for outliers
    stream : which consumer (its own random stream: ``0`` controller, ``1`` estimator)
    """

    def __init__(self, fault: Fault, sigma: Sequence[float] | None = None, stream: int = 0):
        self.fault = fault
        s = np.zeros(12) if sigma is None else np.asarray(sigma, dtype=float)
        self.sigma = np.where(s > 0, s, OUTLIER_SIGMA_FLOOR)
        self.stream = stream
        self.channels = np.array(sorted(set(fault.channels)), dtype=int)
        self.reset()

    def reset(self) -> None:
        """Start the fault's random stream again and forget held values."""
        self.rng = np.random.default_rng([self.fault.seed, self.stream])
        self._last: np.ndarray | None = None
        self._frozen: np.ndarray | None = None
        self._history: deque[tuple[float, np.ndarray]] = deque()

    def __call__(self, t: float, measurement: np.ndarray) -> np.ndarray:
        """The measurement delivered at ``t`` (s) instead of ``measurement`` (12,)."""
        f, z = self.fault, np.array(measurement, dtype=float)
        kind = f.kind
        if kind not in SENSOR_FAULTS:
            return z
        if kind is FaultKind.LATE_MEASUREMENT:
            self._history.append((t, z.copy()))
            while len(self._history) > 1 and self._history[1][0] <= t - f.magnitude + 1e-12:
                self._history.popleft()
        if not f.active(t):
            if kind is FaultKind.FROZEN_SENSOR:
                self._frozen = None
            self._last = z
            return z
        ch = self.channels
        if kind is FaultKind.NAN_MEASUREMENT:
            if self.rng.random() < f.rate:
                z[ch] = f.sign * f.magnitude
        elif kind is FaultKind.DROPPED_MEASUREMENT:
            if self.rng.random() < f.rate and self._last is not None:
                return self._last.copy()
        elif kind is FaultKind.LATE_MEASUREMENT:
            z = self._history[0][1].copy()
        elif kind is FaultKind.OUTLIER:
            if self.rng.random() < f.rate:
                signs = self.rng.choice((-1.0, 1.0), size=ch.size)
                z[ch] += signs * f.magnitude * self.sigma[ch]
        elif kind is FaultKind.FROZEN_SENSOR:
            if self._frozen is None:
                self._frozen = (self._last if self._last is not None else z).copy()
            z[ch] = self._frozen[ch]
        self._last = z
        return z


# ------------------------------------------------------------------------------ controller side
def solvers_of(obj: Any, depth: int = 3) -> list[Any]:
    """Every OCP solver (an object with ``inject_failure``) held by ``obj`` or its attributes."""
    found: list[Any] = []
    seen: set[int] = set()

    def visit(o: Any, d: int) -> None:
        if id(o) in seen or o is None:
            return
        seen.add(id(o))
        if callable(getattr(o, "inject_failure", None)) and not isinstance(o, type):
            found.append(o)
            return
        if d <= 0 or not hasattr(o, "__dict__"):
            return
        for v in vars(o).values():
            if hasattr(v, "__dict__") and not isinstance(v, type | np.ndarray):
                visit(v, d - 1)

    visit(obj, depth)
    return found


def applies(fault: FaultKind, controller: Any, estimator: Any = None) -> bool:
    """Whether ``fault`` can act on this controller (a solver failure needs a solver)."""
    if fault is FaultKind.SOLVER_FAILURE:
        return bool(solvers_of(controller) or solvers_of(estimator))
    return True


class FaultyController:
    """Wraps a controller: faulted measurements in, injected solver failures, saturated commands out.

    Parameters
    ----------
    inner : any :class:`~aerolearn.interfaces.Controller`
    fault : the flight's fault
    hover_thrust : the vehicle's hover thrust, N (saturation of an attitude-thrust command)
    hover_omega : the vehicle's hover rotor speed, rad/s (saturation of an actuator command)
    sigma : the flight's measurement noise (12,), for outliers
    n_rotors : rotor speeds at the head of an actuator command
    """

    def __init__(
        self,
        inner: Any,
        fault: Fault,
        hover_thrust: float,
        hover_omega: float,
        sigma: Sequence[float] | None = None,
        n_rotors: int = 4,
    ):
        self.inner = inner
        self.n_rotors = int(n_rotors)
        self.fault = fault
        self.name = inner.name
        self.rate_hz = float(inner.rate_hz)
        self.hover_thrust, self.hover_omega = float(hover_thrust), float(hover_omega)
        self.measure = MeasurementFault(fault, sigma, stream=0)
        self.solvers = solvers_of(inner)
        self.rng = np.random.default_rng([fault.seed, 2])
        for a in ("command_bounds", "lbu", "ubu"):
            if hasattr(inner, a):
                setattr(self, a, getattr(inner, a))

    def reset(self) -> None:
        """Reset the wrapped controller and the fault's streams."""
        self.inner.reset()
        self.measure.reset()
        self.rng = np.random.default_rng([self.fault.seed, 2])

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """The wrapped controller's step under the fault."""
        f = self.fault
        active = f.active(t)
        meas = self.measure(t, measurement)
        if f.kind is FaultKind.SOLVER_FAILURE and active and self.rng.random() < f.rate:
            for s in self.solvers:
                s.inject_failure(1)
        out = self.inner.step(t, meas, reference, estimate)
        raw = np.asarray(out.command, dtype=float)
        cmd = raw.copy()
        if f.kind is FaultKind.ACTUATOR_SATURATION and active and cmd.shape == (4,):
            if out.kind is CommandKind.ATTITUDE_THRUST:
                cmd[3] = min(cmd[3], f.magnitude * self.hover_thrust)
            else:
                n = self.n_rotors  # rotor speeds first (a tricopter's tilt mu is left alone)
                cmd[:n] = np.minimum(cmd[:n], f.magnitude * self.hover_omega)
        info = dict(out.info)
        info["fault_active"] = 1.0 if active else 0.0
        info["raw_nonfinite"] = float(np.sum(~np.isfinite(raw)))
        return ControlOutput(command=cmd, kind=out.kind, info=info)


class FaultyEstimator:
    """Wraps an estimator: faulted measurements in, injected solver failures."""

    def __init__(self, inner: Any, fault: Fault, sigma: Sequence[float] | None = None):
        self.inner = inner
        self.fault = fault
        self.name = inner.name
        self.rate_hz = float(inner.rate_hz)
        self.measure = MeasurementFault(fault, sigma, stream=1)
        self.solvers = solvers_of(inner)
        self.rng = np.random.default_rng([fault.seed, 3])
        for a in ("bounds",):
            if hasattr(inner, a):
                setattr(self, a, getattr(inner, a))

    def reset(self) -> None:
        """Reset the wrapped estimator and the fault's streams."""
        self.inner.reset()
        self.measure.reset()
        self.rng = np.random.default_rng([self.fault.seed, 3])

    def update(self, t: float, measurement: np.ndarray, command: np.ndarray) -> EstimateOutput:
        """The wrapped estimator's update under the fault."""
        f = self.fault
        if f.kind is FaultKind.SOLVER_FAILURE and f.active(t) and self.rng.random() < f.rate:
            for s in self.solvers:
                s.inject_failure(1)
        return self.inner.update(t, self.measure(t, measurement), command)


# ---------------------------------------------------------------------------- reference side
@dataclass(frozen=True)
class JumpedReference:
    """``base`` with a step of ``fault.magnitude`` m along ``fault.direction`` while it is active.

    Velocity, acceleration and yaw are the base's: a jump is a discontinuity of the position only.
    """

    base: Any
    fault: Fault

    @property
    def duration(self) -> float:
        """The base's duration, s."""
        return float(self.base.duration)

    def _shift(self, r: RefSample) -> RefSample:
        f = self.fault
        t = np.atleast_1d(np.asarray(r.t, dtype=float))
        on = (t >= f.onset_s) & (t < f.onset_s + f.duration_s)
        pos = np.array(r.pos, dtype=float)
        pos[on] += f.magnitude * f.direction
        return replace(r, pos=pos)

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """The base's sample at ``t`` (s), shifted inside the window."""
        return self._shift(self.base.evaluate(t))

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """The base's horizon, shifted where it is inside the window."""
        return self._shift(self.base.window(t0, dt, n))


# -------------------------------------------------------------------------------- plant side
@dataclass(frozen=True)
class MassStep(Disturbance):
    """The true mass times ``factor`` on ``[t_on, t_off)`` (s)."""

    t_on: float
    t_off: float
    factor: float

    def __post_init__(self) -> None:
        require(self.factor > 0, "MassStep.factor", "must be positive")
        require(self.t_off > self.t_on, "MassStep.t_off", "must be after t_on")

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        if self.t_on <= t < self.t_off:
            eff.mass *= self.factor


@dataclass(frozen=True)
class ForcePulse(Disturbance):
    """A constant world-frame force (N) on ``[t_on, t_off)`` (s)."""

    force: tuple[float, float, float]
    t_on: float
    t_off: float

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        if self.t_on <= t < self.t_off:
            eff.force += np.asarray(self.force, dtype=float)


@dataclass(frozen=True)
class LinearDrag(Disturbance):
    """A drag ``F = -coefficient * v_world`` (N, ``coefficient`` in N s/m) on every axis."""

    coefficient: float

    def __post_init__(self) -> None:
        require(self.coefficient >= 0, "LinearDrag.coefficient", "must be >= 0 (N s/m)")

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        eff.force -= self.coefficient * body_to_world_velocity(x)


def plant_vehicle(vehicle: VehicleParams, fault: Fault) -> VehicleParams:
    """The vehicle the plant flies: ``vehicle`` with its inertia scaled for an inertia mismatch."""
    if fault.kind is not FaultKind.INERTIA_MISMATCH:
        return vehicle
    k = 1.0 + fault.sign * fault.magnitude
    return replace(
        vehicle, Ixx=vehicle.Ixx * k, Iyy=vehicle.Iyy * k, Izz=vehicle.Izz * k, Ixz=vehicle.Ixz * k
    )


def fault_disturbances(fault: Fault, end_s: float) -> tuple[Disturbance, ...]:
    """The plant-side disturbances of ``fault`` (empty for other kinds); ``end_s``: flight end, s."""
    t_off = min(fault.onset_s + fault.duration_s, end_s + 1.0)
    if fault.kind is FaultKind.MASS_CHANGE:
        return (MassStep(fault.onset_s, t_off, 1.0 + fault.sign * fault.magnitude),)
    if fault.kind is FaultKind.WIND_BEYOND_BOUNDS:
        fx, fy, fz = (float(v) for v in fault.magnitude * fault.direction)
        return (ForcePulse((fx, fy, fz), fault.onset_s, t_off),)
    if fault.kind is FaultKind.UNMODELLED_DRAG:
        return (LinearDrag(fault.magnitude),)
    return ()


@dataclass
class FaultedFlight:
    """The pieces of one faulted flight (see :func:`inject`)."""

    plant: VehicleParams
    controller: Any
    estimator: Any
    reference: Any
    disturbances: tuple[Disturbance, ...]
    low_level_scale: float = 1.0
    notes: list[str] = field(default_factory=list)


def inject(
    fault: Fault,
    vehicle: VehicleParams,
    controller: Any,
    estimator: Any,
    reference: Any,
    disturbances: Sequence[Disturbance],
    end_s: float,
    sigma: Sequence[float] | None = None,
) -> FaultedFlight:
    """Wrap the pieces of a flight of ``vehicle`` (the controllers' model) with ``fault``.

    Returns the plant's vehicle, the wrapped controller and estimator, the reference (jumped for
    a reference jump), the disturbances with the fault's own, and ``low_level_scale``: the factor
    of the low-level loop's ``rate_authority`` that keeps its torque scale at the *nominal*
    inertia under an inertia mismatch (the plant's loop is otherwise tuned on the true inertia).
    """
    plant = plant_vehicle(vehicle, fault)
    ctrl = FaultyController(
        controller, fault, vehicle.hover_thrust, vehicle.hover_omega(), sigma, vehicle.n_rotors
    )
    est = FaultyEstimator(estimator, fault, sigma) if estimator is not None else None
    ref = JumpedReference(reference, fault) if fault.kind is FaultKind.REFERENCE_JUMP else reference
    dist = (*tuple(disturbances), *fault_disturbances(fault, end_s))
    return FaultedFlight(plant, ctrl, est, ref, dist, low_level_scale(fault))


def low_level_scale(fault: Fault) -> float:
    """The factor of the low-level loop's ``rate_authority`` that keeps its torque scale at the
    *nominal* inertia under an inertia mismatch (the plant's loop is otherwise tuned on the true
    inertia, which no autopilot knows); 1 for every other fault."""
    if fault.kind is FaultKind.INERTIA_MISMATCH:
        return 1.0 / (1.0 + fault.sign * fault.magnitude)
    return 1.0


__all__ = [
    "MODEL_FAULTS",
    "SENSOR_FAULTS",
    "Fault",
    "FaultKind",
    "FaultedFlight",
    "FaultyController",
    "FaultyEstimator",
    "ForcePulse",
    "JumpedReference",
    "LinearDrag",
    "MassStep",
    "MeasurementFault",
    "applies",
    "fault_disturbances",
    "inject",
    "low_level_scale",
    "plant_vehicle",
    "solvers_of",
]
