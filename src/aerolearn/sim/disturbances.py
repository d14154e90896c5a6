"""Composable, seeded disturbances of the plant: the conditions of the thesis's flights.

Each disturbance is a frozen dataclass. The plant calls :meth:`Disturbance.reset` once per run with
its own random generator (spawned from the run's seed, so adding a disturbance does not change the
random stream of another), reads the static effects (ground effect, command delay, motor lag) once,
and calls :meth:`Disturbance.apply` at the disturbance rate (default 200 Hz) to accumulate the
time-varying effects into an :class:`Effect`: the true mass, the true rotor coefficients, and an
extra world-frame force and body-frame torque. Effects are held constant between two updates.

Disturbances never see the controller; they see the time and the true 12-state. A disturbance's
fields are its configuration (frozen, hashable, TOML-able); a random realisation drawn by ``reset``
lives in a private ``_run`` table that takes no part in equality or serialisation.

A disturbance may also give its time-varying effect in CasADi (:meth:`Disturbance.symbolic_apply`,
with this run's numbers as :meth:`Disturbance.run_params` and its random series as
:meth:`Disturbance.run_tables`): the runner then evaluates it inside the compiled plant step, at
the same ticks and with the same operations as :meth:`Disturbance.apply`
(:mod:`aerolearn.sim.effects`). Every disturbance shipped here has that form; one without it
(:func:`has_compiled_form`) makes its flight evaluate all its disturbances in Python. The wind
disturbances (fans, outdoor wind) are in :mod:`aerolearn.sim.wind`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from aerolearn.config import require, require_finite
from aerolearn.models.dynamics import rotation_zyx
from aerolearn.models.params import VehicleParams

#: air density, kg/m^3
AIR_DENSITY = 1.225


@dataclass
class SymbolicEffect:
    """:class:`Effect` in CasADi symbols: what :meth:`Disturbance.symbolic_apply` updates.

    ``force`` and ``torque`` start as a symbolic zero (not the constant 0), so that the first
    addition is an addition, as ``eff.force[i] += ...`` is in Python.
    """

    mass: ca.SX
    KF: ca.SX
    Ktau: ca.SX
    force: list[ca.SX]
    torque: list[ca.SX]


@dataclass
class Effect:
    """Accumulated time-varying effects at one update (mutable scratch object)."""

    mass: float
    KF: float
    Ktau: float
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class StaticEffect:
    """Effects fixed for a whole run (merged over all disturbances).

    Attributes
    ----------
    ground_effect : the ground-effect model (at most one per run)
    command_delay_s : transport delay of the commands, s
    motor_time_constant_s : first-order rotor-speed lag, s
    drag : aerodynamic drag evaluated inside the compiled plant step (None: none)
    """

    ground_effect: GroundEffect | None = None
    command_delay_s: float = 0.0
    motor_time_constant_s: float = 0.0
    drag: RotorDrag | None = None


class Disturbance:
    """Base class of every disturbance (override what applies: reset, static, apply)."""

    def reset(self, rng: np.random.Generator, duration: float) -> None:
        """Draw this run's random realisation (``duration`` s is the run's length)."""

    def static(self) -> StaticEffect:
        """Effects fixed for the whole run."""
        return StaticEffect()

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        """Add this disturbance's effect at time ``t`` (s) and true state ``x`` (12,) to ``eff``."""

    def run_params(self) -> tuple[float, ...]:
        """This run's numbers that :meth:`symbolic_apply` reads as ``p`` (after :meth:`reset`).

        Every number of the effect goes through here (none is baked into the compiled code), so
        one compiled function serves every configuration of the same layout.
        """
        return ()

    def run_tables(self) -> tuple[tuple[float, np.ndarray], ...]:
        """This run's series ``(dt, rows (n, width))`` (after :meth:`reset`): at time ``t`` the
        compiled evaluation reads row ``min(int(t / dt), n - 1)`` of each, as :meth:`apply` does."""
        return ()

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        """:meth:`apply` in CasADi: the same operations in the same order on ``t`` (s), the state
        ``x`` (12,), this run's :meth:`run_params` ``p`` and the current row of each of
        :meth:`run_tables` (``rows``). Its structure may depend only on the number of parameters
        and the tables' widths (the key of the compiled function)."""

    def check_vehicle(self, vehicle: VehicleParams) -> None:
        """Raise a :class:`~aerolearn.errors.ConfigError` naming the field if this disturbance is
        physically impossible on ``vehicle`` (called by the runner before any flight)."""


def has_compiled_form(d: Disturbance) -> bool:
    """Whether ``d``'s :meth:`~Disturbance.apply` has its CasADi twin: the class that defines the
    ``apply`` it runs also defines ``symbolic_apply`` (a subclass that overrides ``apply`` alone
    has none, and is evaluated in Python)."""
    for cls in type(d).__mro__:
        if "apply" in cls.__dict__:
            return "symbolic_apply" in cls.__dict__
    return False


def is_time_varying(d: Disturbance) -> bool:
    """Whether ``d`` has a time-varying effect (its ``apply`` is not the base's no-op)."""
    return type(d).apply is not Disturbance.apply


def world_velocity_sx(x: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``R_EB @ [u, v, w]`` of a symbolic 12-state, written out row by row.

    NumPy's ``@`` on one state goes through BLAS, whose summation order (and fused multiply-adds)
    depend on the kernel, so the compiled fans' force can differ from :meth:`~aerolearn.sim.wind.FanGust.apply` in the
    last bit of the relative velocity (about 1e-16 m/s).
    """
    r = rotation_zyx(x[6], x[7], x[8])
    u, v, w = x[3], x[4], x[5]
    return (
        (r[0, 0] * u + r[0, 1] * v) + r[0, 2] * w,
        (r[1, 0] * u + r[1, 1] * v) + r[1, 2] * w,
        (r[2, 0] * u + r[2, 1] * v) + r[2, 2] * w,
    )


# --------------------------------------------------------------------------- mass
@dataclass(frozen=True)
class PayloadDrop(Disturbance):
    """Mass steps: at ``times[i]`` (s) the vehicle loses ``drops[i]`` (kg).

    Thesis §3.4.1.3 case 1: take-off at 1.442 kg, then 86 -> 114 -> 114 -> 143 g after one lap.
    """

    times: tuple[float, ...]
    drops: tuple[float, ...]

    def __post_init__(self) -> None:
        require(len(self.times) == len(self.drops), "PayloadDrop.times", "needs one time per drop")
        require_finite(self.times, "PayloadDrop.times", "times must be finite (s)")
        require_finite(self.drops, "PayloadDrop.drops", "drops must be finite (kg)")
        require(all(d > 0 for d in self.drops), "PayloadDrop.drops", "drops must be positive (kg)")
        require(list(self.times) == sorted(self.times), "PayloadDrop.times", "must be increasing")

    def check_vehicle(self, vehicle: VehicleParams) -> None:
        """The drops must leave the vehicle a positive mass (kg)."""
        left = vehicle.mass - sum(self.drops)
        require(
            left > 0,
            "PayloadDrop.drops",
            f"drops {list(self.drops)} kg total {sum(self.drops):g} kg, more than the "
            f"{vehicle.mass:g} kg of {vehicle.name} (it would be left with {left:.3g} kg)",
        )

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        for ti, d in zip(self.times, self.drops, strict=True):
            if t >= ti:
                eff.mass -= d

    def run_params(self) -> tuple[float, ...]:
        return (*(float(v) for v in self.times), *(float(v) for v in self.drops))

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        n = len(self.times)
        for i in range(n):
            eff.mass = ca.if_else(t >= p[i], eff.mass - p[n + i], eff.mass)


# --------------------------------------------------------------------------- ground effect
class GroundEffectModel(enum.Enum):
    """Published in-ground-effect thrust models."""

    #: Cheeseman & Bennett (1955), single rotor: T_IGE / T_OGE = 1 / (1 - (R / 4z)^2)
    CHEESEMAN_BENNETT = "cheeseman-bennett"
    #: Sanchez-Cuevas, Heredia & Ollero (2017), multirotor extension: the single-rotor term plus
    #: the interaction with every other rotor at distance d_ij and with the body at distance b_i,
    #: ``1 / (1 - (R/4z)^2 - sum_j R^2/2 z/(d_ij^2 + 4z^2)^1.5 - 2 K_b R^2 z/(b_i^2 + 4z^2)^1.5)``,
    #: averaged over the rotors (for a quadrotor exactly the published formula)
    MULTIROTOR = "multirotor"


def _lib(z):
    import casadi as ca

    return ca if isinstance(z, ca.SX | ca.MX | ca.DM) else np


def ground_effect_ratio(z, radius: float, z_min_ratio: float = 0.5):
    """Cheeseman–Bennett thrust ratio at height ``z`` (m) for rotor radius ``radius`` (m).

    The model is singular at z = R/4; heights below ``z_min_ratio * R`` are clamped to it (ratio
    1.333 at the default), the plateau seen in multirotor measurements. NumPy or CasADi ``z``.
    """
    zc = (
        _lib(z).fmax(z, z_min_ratio * radius)
        if _lib(z) is not np
        else np.maximum(z, z_min_ratio * radius)
    )
    return 1.0 / (1.0 - (radius / (4.0 * zc)) ** 2)


@dataclass(frozen=True)
class GroundEffect(Disturbance):
    """Rotor thrust raised near the ground (applied inside the plant's integrator, per step).

    Attributes
    ----------
    model : which published model
    z_min_ratio : heights below ``z_min_ratio * R`` are clamped (the models are singular near z = R/4)
    body_factor : K_b of the multirotor model; ``None`` (default) takes the vehicle's
        ``ground_effect_body_factor`` (2 in the published quadrotor experiments; 0.1 for the
        3D-printed tricopter, calibrated on the thesis's FLC flight, see docs/slflc.md)
    """

    model: GroundEffectModel = GroundEffectModel.MULTIROTOR
    z_min_ratio: float = 0.5
    body_factor: float | None = None

    def __post_init__(self) -> None:
        require(
            self.z_min_ratio > 0.25, "GroundEffect.z_min_ratio", "must exceed 0.25 (singularity)"
        )
        require(
            self.body_factor is None or self.body_factor >= 0,
            "GroundEffect.body_factor",
            "must be >= 0 or None (the vehicle's)",
        )

    def static(self) -> StaticEffect:
        return StaticEffect(ground_effect=self)

    def ratio(self, z, vehicle):
        """T_IGE / T_OGE at height ``z`` (m, NumPy or CasADi) for ``vehicle``'s rotors."""
        R = vehicle.rotor_radius
        kb = vehicle.ground_effect_body_factor if self.body_factor is None else self.body_factor
        lib = _lib(z)
        zc = (
            lib.fmax(z, self.z_min_ratio * R)
            if lib is not np
            else np.maximum(z, self.z_min_ratio * R)
        )
        loss = (R / (4.0 * zc)) ** 2
        if self.model is GroundEffectModel.MULTIROTOR:
            pos = vehicle.rotor_positions()
            n = len(pos)
            extra = 0.0
            for i in range(n):
                for j in range(n):
                    if i != j:
                        d2 = float(np.sum((pos[i] - pos[j]) ** 2))
                        extra = extra + (R**2 / 2) * zc / (d2 + 4 * zc**2) ** 1.5
                b2 = float(np.sum(pos[i] ** 2))
                extra = extra + 2 * kb * R**2 * zc / (b2 + 4 * zc**2) ** 1.5
            loss = loss + extra / n
        return 1.0 / (1.0 - loss)


# --------------------------------------------------------------------------- coefficients
@dataclass(frozen=True)
class CoefficientDrift(Disturbance):
    """K_F and K_tau square waves of relative amplitude ``amplitude`` (thesis §3.4.2.3: +-20 %)."""

    amplitude_kf: float = 0.2
    amplitude_ktau: float = 0.2
    period: float = 8.0
    phase_ktau: float = 0.25
    t_start: float = 0.0

    def __post_init__(self) -> None:
        require(0 <= self.amplitude_kf < 1, "CoefficientDrift.amplitude_kf", "must be in [0, 1)")
        require(
            0 <= self.amplitude_ktau < 1, "CoefficientDrift.amplitude_ktau", "must be in [0, 1)"
        )
        require(self.period > 0, "CoefficientDrift.period", "must be positive (s)")

    def square(self, t: float, phase: float) -> float:
        """+1 or -1: the square wave at ``t`` (0 before ``t_start``)."""
        if t < self.t_start:
            return 0.0
        return 1.0 if ((t - self.t_start) / self.period + phase) % 1.0 < 0.5 else -1.0

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        eff.KF *= 1.0 + self.amplitude_kf * self.square(t, 0.0)
        eff.Ktau *= 1.0 + self.amplitude_ktau * self.square(t, self.phase_ktau)

    def run_params(self) -> tuple[float, ...]:
        return tuple(
            float(v)
            for v in (
                self.amplitude_kf,
                self.amplitude_ktau,
                self.period,
                self.phase_ktau,
                self.t_start,
            )
        )

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        a_kf, a_ktau, period, phase, t_start = (p[j] for j in range(5))

        def square(ph: ca.SX | float) -> ca.SX:
            # Python's float % 1.0: C's fmod, moved into [0, 1) when negative
            m = ca.fmod((t - t_start) / period + ph, 1.0)
            m = ca.if_else(m < 0, m + 1.0, m)
            return ca.if_else(t < t_start, 0.0, ca.if_else(m < 0.5, 1.0, -1.0))

        eff.KF = eff.KF * (1.0 + a_kf * square(0.0))
        eff.Ktau = eff.Ktau * (1.0 + a_ktau * square(phase))


@dataclass(frozen=True)
class BatterySag(Disturbance):
    """Thrust lost as the battery drains: K_F falls linearly by ``loss`` over ``duration`` s."""

    loss: float = 0.1
    duration: float = 300.0

    def __post_init__(self) -> None:
        require(0 <= self.loss < 1, "BatterySag.loss", "must be in [0, 1)")
        require(self.duration > 0, "BatterySag.duration", "must be positive (s)")

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        eff.KF *= 1.0 - self.loss * min(t / self.duration, 1.0)

    def run_params(self) -> tuple[float, ...]:
        return (float(self.loss), float(self.duration))

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        eff.KF = eff.KF * (1.0 - p[0] * ca.fmin(t / p[1], 1.0))


@dataclass(frozen=True)
class CommandDelay(Disturbance):
    """Transport delay (s) between the controller and the vehicle."""

    delay_s: float = 0.02

    def __post_init__(self) -> None:
        require(0 <= self.delay_s <= 1.0, "CommandDelay.delay_s", "must be in [0, 1] s")

    def static(self) -> StaticEffect:
        return StaticEffect(command_delay_s=self.delay_s)


@dataclass(frozen=True)
class MotorLag(Disturbance):
    """First-order rotor speed lag with time constant ``time_constant_s`` (s)."""

    time_constant_s: float = 0.03

    def __post_init__(self) -> None:
        require(0 <= self.time_constant_s <= 1.0, "MotorLag.time_constant_s", "must be in [0, 1] s")

    def static(self) -> StaticEffect:
        return StaticEffect(motor_time_constant_s=self.time_constant_s)


@dataclass(frozen=True)
class RotorDrag(Disturbance):
    """Rotor drag and parasitic drag, evaluated in the compiled plant at every integration step.

    Rotor drag (blade flapping and induced drag) is linear in the rotors' airspeed in the body
    frame: ``a_B = -diag(d_x, d_y, d_z) v_B`` (m/s^2; world frame ``-R D R^T v``), the model of Faessler, Franchi and
    Scaramuzza (RA-L 2018). Parasitic (body) drag is quadratic: ``F = -rho C_d A |v| v / 2`` (N),
    with :data:`AIR_DENSITY`. ``v`` is the velocity relative to still air; wind enters through its
    own disturbance (:class:`~aerolearn.sim.wind.FanGust`, :class:`~aerolearn.sim.wind.OutdoorWind`) as a force.

    Attributes
    ----------
    coefficients : (d_x, d_y, d_z), 1/s (acceleration per m/s of body-frame airspeed)
    drag_area_m2 : C_d A of the airframe, m^2
    """

    coefficients: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_area_m2: float = 0.0

    def __post_init__(self) -> None:
        require(
            len(self.coefficients) == 3 and all(0 <= c < 10 for c in self.coefficients),
            "RotorDrag.coefficients",
            "three values in [0, 10) 1/s",
        )
        require(0 <= self.drag_area_m2 < 10, "RotorDrag.drag_area_m2", "must be in [0, 10) m^2")

    def static(self) -> StaticEffect:
        return StaticEffect(drag=self)


@dataclass(frozen=True)
class ThrustMapError(Disturbance):
    """The true thrust coefficient differs from the model's: ``K_F,true = (1 + error) K_F``."""

    error: float = 0.0

    def __post_init__(self) -> None:
        require(-0.5 < self.error < 0.5, "ThrustMapError.error", "must be in (-0.5, 0.5)")

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        eff.KF *= 1.0 + self.error

    def run_params(self) -> tuple[float, ...]:
        return (float(self.error),)

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        eff.KF = eff.KF * (1.0 + p[0])


@dataclass(frozen=True)
class ConstantForce(Disturbance):
    """A constant world-frame force (N) from ``t_start`` (s) on (tests, simple scenarios)."""

    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    t_start: float = 0.0

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        if t >= self.t_start:
            eff.force += np.asarray(self.force)

    def run_params(self) -> tuple[float, ...]:
        return (*(float(v) for v in self.force), float(self.t_start))

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        on = t >= p[3]
        eff.force = [ca.if_else(on, eff.force[i] + p[i], eff.force[i]) for i in range(3)]


def merge_static(disturbances: tuple[Disturbance, ...]) -> StaticEffect:
    """Combine the static effects of several disturbances (delays add, lags take the largest; at
    most one ground effect and one drag)."""
    ges = [d.static().ground_effect for d in disturbances if d.static().ground_effect is not None]
    require(len(ges) <= 1, "disturbances", "at most one GroundEffect")
    ge = ges[0] if ges else None
    delay = sum(d.static().command_delay_s for d in disturbances)
    lag = max((d.static().motor_time_constant_s for d in disturbances), default=0.0)
    drags = [d.static().drag for d in disturbances if d.static().drag is not None]
    require(len(drags) <= 1, "disturbances", "at most one RotorDrag")
    return StaticEffect(
        ground_effect=ge,
        command_delay_s=delay,
        motor_time_constant_s=lag,
        drag=drags[0] if drags else None,
    )
