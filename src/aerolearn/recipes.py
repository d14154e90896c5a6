"""Run labels as typed recipes: one registry of controllers (and their estimators).

A *run label* (``pid``, ``flc``, ``flc-i``, ``sl-flc``, ``nmpc``, ``nmpc-nmhe``, or a user's
``package.module:Class``) names one :class:`Recipe`. A recipe turns the flown vehicle and the
scenario's known facts (:class:`FlightSetting`) plus the experiment's typed overrides
(:class:`LabelSettings`) into a :class:`Built`: the controller, its estimator, and the bounds the
metrics check. The same label is the same recipe wherever it flies.

Rules that depend on the vehicle or the scenario live here and only here:

* NMPC thrust bounds come from the flown vehicle (:func:`nmpc_thrust_bounds`): the upper one is
  (3.6)'s ``1.7 bound_mass g`` with ``bound_mass = 1.9 kg * m / 1.442 kg`` (the thesis's maximum
  take-off mass for its tricopter, :func:`mass_scale`), no higher than the rotors' total thrust
  ``VehicleParams.max_thrust`` (capped, with a :class:`ThrustBoundWarning` and a note); the lower
  one is (3.6)'s factor 0.5 times the weight of the *lightest* mass the scenario reaches (after
  every payload drop), so that it stays below the hover thrust of any mass down to half of it
  (the thesis's ``0.5 * 1.9 kg * g`` is above the hover thrust of a vehicle that lost 40 %).
* NMHE mass bounds (``learning.mass_bounds`` unset) are the thesis's (3.7) 1.35-2.0 kg scaled by
  the take-off mass (:data:`THESIS_NMHE_MASS`, :func:`mass_scale`) and widened to cover 95-105 % of the
  scenario's known mass range (the mass after every payload drop, the apparent mass in ground
  effect). Bounds an experiment sets explicitly are
  kept; when they do not cover that range the run warns and its report names the bound.
* The NMHE force bound (``learning.force_bound`` unset) is (3.7)'s 4 N scaled the same way, and
  so is the NMHE's arrival prior of the mass (1.85 kg for the thesis's tricopter).

* Every label declares its computation latency (:data:`COMPUTE_LATENCY`, one table with its
  sources): the time from a measurement until the command computed from it reaches the plant in
  the simulator's default ``ComputeTiming.DECLARED`` (:mod:`aerolearn.sim.runner`). A user's
  ``package.module:Class`` declares 0 unless its class has a ``compute_latency_s`` attribute (s).
  ``aerolearn show labels`` prints the table.

Controllers know no experiment: the recipes import controllers, never the other way round.
"""

from __future__ import annotations

import enum
import functools
import importlib
import inspect
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import metadata
from typing import Any, Protocol

import numpy as np

from aerolearn.config import require, require_number, require_positive, require_vector
from aerolearn.control import gp_nmpc
from aerolearn.control.cascade import CascadeNmpc, CascadeNmpcConfig
from aerolearn.control.delay import AlignedInputs
from aerolearn.control.flc import FlcMode
from aerolearn.control.flc_aerial import (
    AerialFlc,
    AerialFlcConfig,
    ThesisCase,
    thesis_aerial_config,
)
from aerolearn.control.gp_nmpc import W_N_CH5, W_U_CH5, W_X_CH5
from aerolearn.control.hold import FrozenHold
from aerolearn.control.nmpc import InputReference, PositionNmpc, PositionNmpcConfig
from aerolearn.control.pid import PidConfig, PidController
from aerolearn.errors import ConfigError
from aerolearn.estimation.cascade_nmhe import CascadeNmhe, CascadeNmheConfig
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.interfaces import Controller, ControlOutput, EstimateOutput, Estimator, Reference
from aerolearn.learning.gp import KernelKind, MixtureConfig
from aerolearn.models.params import GRAVITY, VehicleParams
from aerolearn.models.trim import hover_trim
from aerolearn.ocp import acados_available
from aerolearn.ocp.problem import Backend
from aerolearn.sim.disturbances import CommandDelay, MotorLag
from aerolearn.sim.profile import World
from aerolearn.sim.runner import ThrustBoundWarning

#: take-off mass of the thesis's 3D-printed tricopter, kg: the vehicle-dependent settings of (3.6)
#: and (3.7) scale with ``m / THESIS_MASS``
THESIS_MASS = 1.442

#: maximum take-off mass of the thesis's tricopter, kg (thrust bounds (3.6))
THESIS_BOUND_MASS = 1.9

#: (3.7)'s NMHE mass bounds and arrival prior, kg
THESIS_NMHE_MASS = (1.35, 2.0, 1.85)

#: (3.7)'s NMHE force bound, N
THESIS_NMHE_FORCE = 4.0


@functools.cache
def default_backend() -> tuple[Backend, str | None]:
    """acados wherever it loads, else casadi-rti with the reason (checked once per process)."""
    ok, why = acados_available()
    if ok:
        return Backend.ACADOS, None
    return Backend.CASADI_RTI, f"acados unavailable ({why}): flown with casadi-rti"


def mass_scale(vehicle: VehicleParams) -> float:
    """``m / 1.442``: the flown vehicle's take-off mass over the thesis tricopter's."""
    return vehicle.mass / THESIS_MASS


#: FLC-I integral gain over ``k1 k2`` where a configuration gives none (the thesis gives no aerial
#: FLC-I gains; its second-order benchmark's 40 / (25 * 10), Routh-Hurwitz margin 84 %)
FLCI_GAIN_RATIO = 40.0 / 250.0

#: entry-point group through which installed packages add run labels
ENTRY_POINT_GROUP = "aerolearn.controllers"


class BoundsWarning(UserWarning):
    """A recipe's bound does not cover what the scenario is known to do."""


def nmpc_thrust_bounds(
    setting: FlightSetting, fz_min: float = 0.5, fz_max: float = 1.7
) -> tuple[float, float, float, str | None]:
    """``(low_bound_mass kg, bound_mass kg, thrust_cap N, note)`` of the NMPC recipes' thrust
    bounds for ``setting`` (module docstring): the lower bound is ``fz_min * low_bound_mass * g``,
    the upper ``min(fz_max * bound_mass * g, thrust_cap)``; ``note`` says where (3.6)'s upper
    bound exceeds the rotors' total thrust (None otherwise)."""
    vehicle = setting.vehicle
    bound_mass = THESIS_BOUND_MASS * mass_scale(vehicle)
    cap = float(vehicle.max_thrust)
    hi = fz_max * bound_mass * GRAVITY
    note = None
    if hi > cap:
        note = (
            f"the configured bound {hi:.1f} N exceeds the rotors' {cap:.1f} N "
            f"(n K_F omega_max^2 of {vehicle.name}): the NMPC's thrust is capped at {cap:.1f} N"
        )
    return float(setting.masses[0]), bound_mass, cap, note


@dataclass(frozen=True)
class Built:
    """A controller (and estimator) ready to fly, with the bounds metrics check.

    Attributes
    ----------
    controller : implements :class:`aerolearn.interfaces.Controller`
    estimator : implements :class:`aerolearn.interfaces.Estimator`, or None
    command_bounds : (lower, upper) command bounds, command units, or None
    estimate_bounds : parameter name -> (lower, upper) bound of the estimator, parameter units
    notes : plain-words remarks about choices the recipe made for this vehicle and scenario
    backend : the OCP backend that flies (None: no OCP)
    compute_latency_s : declared computation latency of one controller step, s (the time from a
        measurement until its command reaches the plant; :data:`COMPUTE_LATENCY`)
    compute_latency_source : where that number comes from, in plain words
    """

    controller: Controller
    estimator: Estimator | None = None
    command_bounds: tuple[list[float], list[float]] | None = None
    estimate_bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    backend: str | None = None
    compute_latency_s: float = 0.0
    compute_latency_source: str = "not declared: 0"


@dataclass(frozen=True)
class ComputeLatency:
    """A run label's declared computation latency.

    Attributes
    ----------
    seconds : the latency of one controller step, s
    source : where the number comes from, in plain words
    """

    seconds: float
    source: str

    @property
    def ms(self) -> float:
        """The latency, ms."""
        return 1e3 * self.seconds


#: where the measured medians below were taken (``model name`` in /proc/cpuinfo reads "AMD EPYC";
#: CPU family 25, model 1: Zen 3, an EPYC 7xx3 "Milan")
MEASURED_ON = (
    "median step time measured on a 2-core AMD EPYC (CPU family 25 model 1, Zen 3 'Milan' "
    "7xx3; /proc/cpuinfo gives no model number) (aerolearn, 2026-12), rounded up to 0.1 ms"
)

#: declared computation latency of every shipped run label (and the cascade labels of
#: ``nmhe/cascade-square``), chosen before any run; the one home of these numbers. The measured
#: medians (a 10 s hover of the tricopter-3dp, FrozenHold included): pid 0.232 ms, flc 0.141 ms,
#: flc-i 0.140 ms, sl-flc 0.144 ms.
COMPUTE_LATENCY: dict[str, ComputeLatency] = {
    "pid": ComputeLatency(0.3e-3, f"{MEASURED_ON}: 0.23 ms"),
    "flc": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "flc-i": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "sl-flc": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "nmpc": ComputeLatency(
        4.3e-3,
        "thesis §3.4.1.3 (Fig. 3.8h): average NMPC execution time 4.3 ms on the Raspberry Pi 3 "
        "(ACADO code)",
    ),
    "nmpc-nmhe": ComputeLatency(
        4.4e-3,
        "thesis §3.4.1.3 (Fig. 3.8h): the NMPC within NMPC-NMHE 4.4 ms on the Raspberry Pi 3 "
        "(ACADO code); the NMHE's 6.2 ms is not modelled (its estimate reaches the NMPC at once)",
    ),
    "gp-nmpc": ComputeLatency(
        6.3e-3,
        "the thesis's 4.3 ms NMPC (§3.4.1.3, Fig. 3.8h, Raspberry Pi 3, ACADO code) plus 2.0 ms "
        "for the GP update and horizon prediction, measured with `aerolearn bench gp` on a "
        "2-core AMD EPYC",
    ),
    "cascade": ComputeLatency(
        1.3e-3,
        "thesis §3.4.2: 0.6 ms H-NMPC + 0.7 ms L-NMPC on a 3.4 GHz i7 (ACADO code)",
    ),
    "cascade-nmhe": ComputeLatency(
        1.3e-3,
        "thesis §3.4.2: 0.6 ms H-NMPC + 0.7 ms L-NMPC on a 3.4 GHz i7 (ACADO code); the cascade "
        "NMHE's 2.0 ms is not modelled (its estimate reaches the controllers at once)",
    ),
}

#: the source of a user label's latency
USER_LATENCY_SOURCE = "user label: its class's compute_latency_s attribute"
USER_NO_LATENCY_SOURCE = "user label without a compute_latency_s attribute: 0"


def compute_latency(label: str, controller: Any = None) -> ComputeLatency:
    """The declared computation latency of run label ``label`` (:data:`COMPUTE_LATENCY`); for any
    other label, ``controller``'s ``compute_latency_s`` attribute (s), else 0."""
    if label in COMPUTE_LATENCY:
        return COMPUTE_LATENCY[label]
    if controller is not None:
        own = getattr(controller, "compute_latency_s", None)
        if isinstance(own, int | float) and not isinstance(own, bool):
            require(
                own >= 0 and np.isfinite(own),
                f"{label}.compute_latency_s",
                "must be a finite number of seconds >= 0",
            )
            return ComputeLatency(float(own), USER_LATENCY_SOURCE)
    return ComputeLatency(0.0, USER_NO_LATENCY_SOURCE)


@dataclass(frozen=True)
class FlightSetting:
    """What a recipe may know of the flight it is built for.

    Attributes
    ----------
    vehicle : the flown vehicle (its ``mass`` is the take-off mass, kg)
    mass_range : (lowest, highest) mass a mass estimator should expect over the scenario, kg
        (after every payload drop; the apparent mass in ground effect, see
        :func:`aerolearn.scenarios.mass_range`); None: the take-off mass throughout
    measurement_delay_s : measurement delay declared to the controllers, s (the NMPC recipes
        predict the measured state forward over it, ``PositionNmpcConfig.delay_s``)
    """

    vehicle: VehicleParams
    mass_range: tuple[float, float] | None = None
    measurement_delay_s: float = 0.0

    def __post_init__(self) -> None:
        require(
            0 <= self.measurement_delay_s <= 1.0,
            "measurement_delay_s",
            "must be in [0, 1] s",
        )

    @property
    def masses(self) -> tuple[float, float]:
        """(lowest, highest) true mass over the flight, kg."""
        m = self.vehicle.mass
        return self.mass_range if self.mass_range is not None else (m, m)


# ----------------------------------------------------------------------------- typed overrides
class NmheParams(enum.Enum):
    """Parameter set the §3.4.1 NMHE estimates."""

    #: mass and the two horizontal disturbance forces (thesis)
    MASS_FORCES = "m,Fx,Fy"
    #: mass only
    MASS = "m"

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, e.g. ``("m", "Fx", "Fy")``."""
        return tuple(self.value.split(","))


class NmpcWeights(enum.Enum):
    """Which thesis weights an NMPC recipe flies."""

    #: (3.6), the chapter-3 NMPC
    THESIS_3_6 = "thesis-3.6"
    #: chapter 5 (§5.4.2) with W_N = 1.5 W_x
    THESIS_5 = "thesis-5"


@dataclass(frozen=True)
class LearningOptions:
    """Settings of the ``nmpc`` and ``nmpc-nmhe`` recipes that an experiment may override.

    Attributes
    ----------
    backend : OCP backend of NMPC and NMHE (``casadi-rti``, ``acados``, ``ipopt``); unset: acados
        wherever it loads, else casadi-rti (the run's ``backend`` meta and notes say which flew)
    nmpc_rate_hz, nmhe_rate_hz : thesis: 50 and 30 Hz
    nmhe_params : estimated parameters, ``"m,Fx,Fy"`` or ``"m"``
    mass_bounds : NMHE mass bounds, kg; unset: the rule of the module docstring (thesis (3.7):
        1.35-2.0 kg for the 1.442 kg tricopter)
    force_bound : NMHE disturbance-force bound, N; unset: 4 N per 1.442 kg of take-off mass
        (thesis: 4)
    input_reference : NMPC input reference: ``feedforward`` (attitude and thrust that produce the
        reference acceleration against the estimated force), the thesis's ``constant``, or
        ``thesis-nmhe`` (§5.5.1's NMHE-NMPC: ``u_r(4) = 1.2 m g - 2 F_z``)
    nmpc_weights : the NMPC's weights (unset: each label's own, (3.6) for ``nmpc`` and
        ``nmpc-nmhe``, chapter 5's for ``gp-nmpc``)
    solve_budget_ms : the NMPC's solve-time budget, ms (unset: none); a solve over it delivers the
        fallback command (:class:`~aerolearn.control.nmpc.PositionNmpcConfig`)
    """

    backend: Backend | None = None
    nmpc_rate_hz: float = 50.0
    nmhe_rate_hz: float = 30.0
    nmhe_params: NmheParams = NmheParams.MASS_FORCES
    mass_bounds: tuple[float, float] | None = None
    force_bound: float | None = None
    input_reference: InputReference = InputReference.FEEDFORWARD
    nmpc_weights: NmpcWeights | None = None
    solve_budget_ms: float | None = None

    def __post_init__(self) -> None:
        # every field is checked here, before anything is built or flown; the keys carry the
        # ``learning.`` prefix of the TOML table these options are read from
        require(
            self.backend is None or isinstance(self.backend, Backend),
            "learning.backend",
            "an OCP Backend ('casadi-rti', 'acados' or 'ipopt')",
        )
        require_positive(self.nmpc_rate_hz, "learning.nmpc_rate_hz", "Hz")
        require_positive(self.nmhe_rate_hz, "learning.nmhe_rate_hz", "Hz")
        require(
            isinstance(self.nmhe_params, NmheParams), "learning.nmhe_params", "'m,Fx,Fy' or 'm'"
        )
        if self.mass_bounds is not None:
            require_vector(self.mass_bounds, 2, "learning.mass_bounds")
            lo, hi = self.mass_bounds
            require(
                0 < lo < hi,
                "learning.mass_bounds",
                f"need 0 < lo < hi (kg), got [{lo:g}, {hi:g}]",
            )
        if self.force_bound is not None:
            require_positive(self.force_bound, "learning.force_bound", "N")
        require(
            isinstance(self.input_reference, InputReference),
            "learning.input_reference",
            "an InputReference ('feedforward', 'constant' or 'thesis-nmhe')",
        )
        require(
            self.nmpc_weights is None or isinstance(self.nmpc_weights, NmpcWeights),
            "learning.nmpc_weights",
            "'thesis-3.6' or 'thesis-5'",
        )
        if self.solve_budget_ms is not None:
            require_positive(self.solve_budget_ms, "learning.solve_budget_ms", "ms")

    def resolved_backend(self) -> tuple[Backend, str | None]:
        """The backend to fly and, when acados was wanted but could not load, why not."""
        if self.backend is not None:
            return self.backend, None
        return default_backend()

    def nmhe_mass_bounds(self, setting: FlightSetting) -> tuple[tuple[float, float], str | None]:
        """The NMHE's mass bounds (kg) for ``setting`` and a warning when they miss its range."""
        lo_m, hi_m = setting.masses
        if self.mass_bounds is None:
            k = mass_scale(setting.vehicle)
            lo = min(THESIS_NMHE_MASS[0] * k, 0.95 * lo_m)
            hi = max(THESIS_NMHE_MASS[1] * k, 1.05 * hi_m)
            return (lo, hi), None
        lo, hi = self.mass_bounds
        if lo <= lo_m and hi_m <= hi:
            return (lo, hi), None
        return (lo, hi), (
            f"learning.mass_bounds = ({lo:g}, {hi:g}) kg does not cover the scenario's true mass "
            f"range {lo_m:.3f}-{hi_m:.3f} kg: the mass estimate will sit on its bound"
        )

    def nmhe_force_bound(self, setting: FlightSetting) -> float:
        """The NMHE's disturbance-force bound for ``setting``, N."""
        if self.force_bound is not None:
            return float(self.force_bound)
        return THESIS_NMHE_FORCE * mass_scale(setting.vehicle)


@dataclass(frozen=True)
class FlcOptions:
    """Settings of the ``flc``, ``flc-i`` and ``sl-flc`` recipes that an experiment may override.

    Attributes
    ----------
    case : the §4.5.3 scenario whose gains and learning rates are used
        (:class:`aerolearn.control.flc_aerial.ThesisCase` value)
    d_hat0 : initial (SL-FLC) or fixed (FLC) disturbance estimates per axis, m/s^2 (None: zero on
        every vehicle; the thesis's ``(0.15, -0.02, -0.3)`` trimmed the real tricopter's hover and
        is no value of any other vehicle: configure it to use it)
    mass : controller's nominal mass, kg (None: the flown vehicle's take-off mass)
    config : a full aerial FLC configuration (its mode is replaced by the label's); overrides
        ``case`` and ``d_hat0``
    """

    case: ThesisCase = ThesisCase.MASS_VARIATION
    d_hat0: tuple[float, float, float] | None = None
    mass: float | None = None
    config: AerialFlcConfig | None = None

    def __post_init__(self) -> None:
        require(isinstance(self.case, ThesisCase), "flc.case", "a ThesisCase")
        require(
            self.config is None or isinstance(self.config, AerialFlcConfig),
            "flc.config",
            "expected an AerialFlcConfig",
        )
        require(self.mass is None or self.mass > 0, "flc.mass", "must be positive (kg)")
        if self.d_hat0 is not None:
            require_vector(self.d_hat0, 3, "flc.d_hat0")


@dataclass(frozen=True)
class GpOptions:
    """Settings of the ``gp-nmpc`` recipe that an experiment may override (thesis ch. 5).

    Attributes
    ----------
    kernel : ``se`` ((5.7)-(5.8)) or ``pseudo-periodic`` (§7.2)
    moment_matching : moment-matched multi-step prediction (5.14)-(5.17) (else (5.11))
    variance : how the predicted variance enters the NMPC: ``tighten`` (bound back-off) or ``none``
    switch_time : the NMPC uses the GP from this time on, s (data is collected before)
    long_s : seconds of data in sub-GP1 (thesis 15)
    fit_latency_s : simulated seconds from the end of sub-GP1's data until its hyperparameter
        fit, run off the control loop, is used (:class:`aerolearn.learning.gp.MixtureConfig`)
    window : samples in sub-GP2's sliding window (thesis 200)
    prior : GP prior file learned from a flight log (``aerolearn learn-gp``); "" = none
    """

    kernel: str = "se"
    moment_matching: bool = True
    variance: str = "tighten"
    switch_time: float = 0.0
    long_s: float = 15.0
    fit_latency_s: float = 10.0
    window: int = 200
    prior: str = ""

    def __post_init__(self) -> None:
        require(self.kernel in ("se", "pseudo-periodic"), "gp.kernel", "'se' or 'pseudo-periodic'")
        require(self.variance in ("tighten", "none"), "gp.variance", "'tighten' or 'none'")
        require(self.switch_time >= 0, "gp.switch_time", "must be >= 0 (s)")
        require(self.long_s > 0, "gp.long_s", "must be positive (s)")
        require(self.fit_latency_s >= 0, "gp.fit_latency_s", "must be >= 0 (s)")
        require(self.window >= 2, "gp.window", "must be >= 2 samples")


@dataclass(frozen=True)
class LabelSettings:
    """An experiment's typed overrides of every recipe family.

    Attributes
    ----------
    learning : overrides of the NMPC/NMHE recipes
    flc : overrides of the FLC recipes
    gp : overrides of the GP-NMPC recipe
    tilt_max_deg : the tilt limit ``|phi|, |theta|`` of every shipped label's command, deg (None:
        each recipe's own: 20 for ``pid``, the FLCs and (3.6)'s NMPC, 40 for ``gp-nmpc`` (5.21));
        a study that compares labels in a wind sets one for all
    """

    learning: LearningOptions = field(default_factory=LearningOptions)
    flc: FlcOptions = field(default_factory=FlcOptions)
    gp: GpOptions = field(default_factory=GpOptions)
    tilt_max_deg: float | None = None

    def __post_init__(self) -> None:
        require(
            self.tilt_max_deg is None or 0 < self.tilt_max_deg < 90,
            "tilt_max_deg",
            "must be in (0, 90) deg",
        )

    def tilt(self, default: float) -> float:
        """The tilt limit to fly, deg (``default``: the recipe's own)."""
        return float(default if self.tilt_max_deg is None else self.tilt_max_deg)


# ----------------------------------------------------------------------------- recipes
class Recipe(Protocol):
    """A run label's way of building its controller (and estimator) for one flight."""

    @property
    def description(self) -> str:
        """What the label flies, one line (a field of the recipe dataclasses)."""

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """The controller (and estimator) of ``label`` for the flight ``setting``."""


@dataclass(frozen=True)
class PidRecipe:
    """The cascaded PID baseline, tuned for the flown vehicle's mass."""

    description: str = "cascaded PID baseline"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """:class:`aerolearn.control.pid.PidController` at the vehicle's take-off mass."""
        cfg = PidConfig(mass=setting.vehicle.mass)
        cfg = replace(cfg, max_tilt_deg=settings.tilt(cfg.max_tilt_deg))
        return Built(PidController(cfg, name=label), command_bounds=cfg.bounds())


class FlcKind(enum.Enum):
    """Which feedback-linearization variant an FLC recipe builds."""

    FLC = "flc"
    FLC_I = "flc-i"
    SL_FLC = "sl-flc"


@dataclass(frozen=True)
class FlcRecipe:
    """FLC (fixed gains (4.40)), FLC-I ((4.8)-(4.9)) or SL-FLC ((4.41), (4.42)) at 100 Hz.

    Attributes
    ----------
    kind : the variant
    description : one line for listings
    """

    kind: FlcKind
    description: str = "feedback linearization (thesis ch. 4)"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """The aerial FLC of :mod:`aerolearn.control.flc_aerial` with the experiment's options."""
        mode = {
            FlcKind.FLC: FlcMode.FLC,
            FlcKind.FLC_I: FlcMode.FLC_I,
            FlcKind.SL_FLC: FlcMode.SL_FLC,
        }[self.kind]
        opt = settings.flc
        mass = setting.vehicle.mass if opt.mass is None else opt.mass
        if opt.config is not None:
            cfg = replace(opt.config, mode=mode)
        else:
            d0 = (0.0, 0.0, 0.0)
            if opt.d_hat0 is not None:
                d0 = (float(opt.d_hat0[0]), float(opt.d_hat0[1]), float(opt.d_hat0[2]))
            cfg = thesis_aerial_config(opt.case, mode=mode, mass=mass, d_hat0=d0)
        if opt.mass is not None:
            cfg = replace(cfg, mass=mass)
        if self.kind is FlcKind.FLC_I:
            # the thesis gives no aerial FLC-I gain: the second-order benchmark's ratio
            axes = {
                a: replace(g, k_int=FLCI_GAIN_RATIO * g.k_des[0] * g.k_des[1])
                for a in ("x", "y", "z")
                if (g := getattr(cfg, a)).k_int <= 0.0
            }
            cfg = replace(cfg, **axes)
        cfg = replace(cfg, max_tilt_deg=settings.tilt(cfg.max_tilt_deg))
        ctl = AerialFlc(cfg, name=label)
        return Built(ctl, command_bounds=ctl.command_bounds())


@dataclass(frozen=True)
class NmpcRecipe:
    """The §3.4.1.2 position NMPC, optionally fed by the §3.4.1.2 NMHE (``nmpc-nmhe``).

    Attributes
    ----------
    with_nmhe : fly the NMHE beside the NMPC and feed it its estimates
    description : one line for listings
    """

    with_nmhe: bool = False
    description: str = "position NMPC (thesis §3.4.1.2)"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """NMPC (and NMHE) for the flown vehicle; see the module docstring for the rules."""
        opt = settings.learning
        vehicle = setting.vehicle
        backend, why = opt.resolved_backend()
        notes: tuple[str, ...] = () if why is None else (why,)
        weights: dict[str, Any] = {}
        if opt.nmpc_weights is NmpcWeights.THESIS_5:
            weights = {"W_x": W_X_CH5, "W_u": W_U_CH5, "W_N": W_N_CH5}
        low_mass, bound_mass, cap, cap_note = nmpc_thrust_bounds(setting)
        if cap_note is not None:
            warnings.warn(f"{label}: {cap_note}", ThrustBoundWarning, stacklevel=2)
            notes = (*notes, cap_note)
        cfg = PositionNmpcConfig(
            backend=backend,
            mass=vehicle.mass,
            bound_mass=bound_mass,
            low_bound_mass=low_mass,
            thrust_cap=cap,
            mass_range=(min(0.3, 0.5 * vehicle.mass), max(5.0, 2.0 * vehicle.mass)),
            **weights,
            phi_ref=float(hover_trim(vehicle).phi),
            input_reference=opt.input_reference,
            rate_hz=float(opt.nmpc_rate_hz),
            solve_budget_ms=opt.solve_budget_ms,
            delay_s=float(setting.measurement_delay_s),
        )
        cfg = replace(cfg, tilt_max_deg=settings.tilt(cfg.tilt_max_deg))
        ctrl = PositionNmpc(cfg, name=label)
        bounds = ([float(v) for v in ctrl.lbu], [float(v) for v in ctrl.ubu])
        bounds[0][2], bounds[1][2] = -np.pi, np.pi
        if not self.with_nmhe:
            return Built(ctrl, command_bounds=bounds, notes=notes, backend=backend.value)

        names = opt.nmhe_params.names
        mass_bounds, warning = opt.nmhe_mass_bounds(setting)
        if warning is not None:
            warnings.warn(f"{label}: {warning}", BoundsWarning, stacklevel=2)
            notes = (*notes, warning)
        ncfg = NmheConfig(
            backend=backend,
            rate_hz=float(opt.nmhe_rate_hz),
            estimate=names,
            mass_bounds=mass_bounds,
            force_bound=opt.nmhe_force_bound(setting),
            mass_prior=THESIS_NMHE_MASS[2] * mass_scale(vehicle),
        )
        est = Nmhe(ncfg, name="nmhe")
        est_bounds = {n: (float(est.bounds[n][0]), float(est.bounds[n][1])) for n in names}
        return Built(
            ctrl,
            estimator=est,
            command_bounds=bounds,
            estimate_bounds=est_bounds,
            notes=notes,
            backend=backend.value,
        )


@dataclass(frozen=True)
class GpNmpcRecipe:
    """The §5.4 GP-NMPC: chapter 5's NMPC with per-stage GP disturbance forces (5.18)-(5.21)."""

    description: str = "NMPC with online GP disturbance learning (thesis ch. 5)"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """:class:`aerolearn.control.gp_nmpc.GpNmpc` for the flown vehicle (bounds (5.21))."""
        opt, gp = settings.learning, settings.gp
        vehicle = setting.vehicle
        backend, why = opt.resolved_backend()
        extra: dict[str, Any] = {"backend": backend}
        if settings.tilt_max_deg is not None:
            extra["tilt_max_deg"] = float(settings.tilt_max_deg)
        if opt.nmpc_weights is NmpcWeights.THESIS_3_6:
            d = PositionNmpcConfig()
            extra |= {"W_x": d.W_x, "W_u": d.W_u, "W_N": d.W_N}
        cfg = gp_nmpc.GpNmpcConfig(
            nmpc=gp_nmpc.chapter5_nmpc(vehicle.mass, **extra),
            mixture=MixtureConfig(
                kernel=KernelKind(gp.kernel),
                long_s=float(gp.long_s),
                window=int(gp.window),
                fit_latency_s=float(gp.fit_latency_s),
            ),
            moment_matching=gp.moment_matching,
            variance_use=gp_nmpc.VarianceUse(gp.variance),
            switch_time=float(gp.switch_time),
            rate_hz=float(opt.nmpc_rate_hz),
            prior=gp.prior,
        )
        ctrl = gp_nmpc.GpNmpc(cfg, name=label)
        bounds = ([float(v) for v in ctrl.nmpc.lbu], [float(v) for v in ctrl.nmpc.ubu])
        bounds[0][2], bounds[1][2] = -np.pi, np.pi
        notes = () if why is None else (why,)
        return Built(ctrl, command_bounds=bounds, notes=notes, backend=backend.value)


# ----------------------------------------------------------------------------- registry
_RECIPES: dict[str, Recipe] = {
    "pid": PidRecipe(),
    "flc": FlcRecipe(FlcKind.FLC, "FLC with the thesis's fixed gains (4.40)"),
    "flc-i": FlcRecipe(FlcKind.FLC_I, "FLC with integral action (4.8)-(4.9)"),
    "sl-flc": FlcRecipe(FlcKind.SL_FLC, "simple-learning FLC (4.41)-(4.42)"),
    "nmpc": NmpcRecipe(False, "position NMPC (3.1), (3.6)"),
    "nmpc-nmhe": NmpcRecipe(True, "position NMPC fed by the NMHE (3.2), (3.7)"),
    "gp-nmpc": GpNmpcRecipe(),
}

#: the labels shipped with aerolearn (a user label is ``package.module:Class``)
KNOWN_LABELS = tuple(_RECIPES)


def register_label(label: str, recipe: Recipe, replace_existing: bool = False) -> None:
    """Add a run label to the registry.

    Parameters
    ----------
    label : the name used in ``controllers`` and ``--controllers``
    recipe : anything with ``description`` and ``build(label, setting, settings) -> Built``
    replace_existing : allow replacing a registered label
    """
    require(
        isinstance(label, str) and bool(label) and "," not in label, "label", "a non-empty name"
    )
    if label in _RECIPES and not replace_existing:
        raise ConfigError(f"label {label!r} is already registered")
    if not callable(getattr(recipe, "build", None)):
        raise ConfigError(f"label {label!r}: a recipe needs a build(label, setting, settings)")
    _RECIPES[label] = recipe


def registered_labels() -> tuple[str, ...]:
    """Every registered label, including those of installed entry points."""
    _load_entry_points()
    return tuple(_RECIPES)


_ENTRY_POINTS_LOADED = False


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _RECIPES:
            _RECIPES[ep.name] = _LazyEntryPoint(ep)


@dataclass(frozen=True)
class _LazyEntryPoint:
    ep: Any
    description: str = "controller from an installed package"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        obj = self.ep.load()
        return _as_recipe(obj, self.ep.value).build(label, setting, settings)


def _is_user_label(label: str) -> bool:
    return ":" in label


def recipe_for(label: str) -> Recipe:
    """The recipe of ``label``: a registered name, an entry point or ``package.module:Class``.

    Raises
    ------
    ConfigError
        for an unknown label (the known ones are listed) or a ``module:Class`` that does not
        import or is not a controller.
    """
    if label in _RECIPES:
        return _RECIPES[label]
    _load_entry_points()
    if label in _RECIPES:
        return _RECIPES[label]
    if _is_user_label(label):
        module, _, attr = label.partition(":")
        try:
            obj = importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(
                f"controllers: cannot import {module!r} for {label!r}: {exc}"
            ) from None
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ConfigError(f"controllers: {module!r} has no {attr!r} (label {label!r})")
            obj = getattr(obj, part)
        return _as_recipe(obj, label)
    raise ConfigError(
        f"controllers: unknown run label {label!r}; known: {', '.join(registered_labels())}, "
        "or package.module:Class"
    )


def check_labels(labels: Sequence[str], allowed: Sequence[str] | None = None) -> tuple[str, ...]:
    """Validate a list of run labels; unknown ones raise a :class:`ConfigError` naming them.

    ``allowed`` restricts the labels to a fixed set (an experiment with labels of its own);
    by default every registered label and any ``package.module:Class`` is accepted.
    """
    require(len(labels) > 0, "controllers", "needs at least one run label")
    require(len(set(labels)) == len(labels), "controllers", "labels must be unique")
    if allowed is not None:
        bad = [lab for lab in labels if lab not in allowed]
        require(not bad, "controllers", f"unknown run label(s) {bad}; known: {', '.join(allowed)}")
        return tuple(labels)
    known = registered_labels()
    bad = [lab for lab in labels if lab not in known and not _is_user_label(lab)]
    require(
        not bad,
        "controllers",
        f"unknown run label(s) {bad}; known: {', '.join(known)}, or package.module:Class",
    )
    return tuple(labels)


#: largest ``|Ixz| / Ixx`` the low-level attitude loop is known to fly (between the 3D-printed
#: tricopter's 0.19, which flies every shipped label, and the Talon's 1.36, which flies none)
MAX_IXZ_RATIO = 0.5


def attitude_loop_problem(vehicle: VehicleParams) -> str | None:
    """Why the low-level attitude loop cannot fly ``vehicle`` (None: it can).

    The loop scales its PX4-normalized rate gains per axis by ``I_ii`` and ignores the product of
    inertia ``Ixz``; where ``|Ixz|`` is comparable to ``Ixx`` a roll command drives the yaw and the
    roll does not follow it. Measured on ``tricopter-talon`` (``Ixz / Ixx = 1.36``): the PID in
    hover at 1 m rolls +1 deg against a -20 deg command and flies away after 5.6 s, and so does
    every attitude-thrust label on ``talon-square`` (pid, sl-flc, nmpc, nmpc-nmhe); with ``Ixz =
    0`` the same hover tracks within 8 cm. The Talon flies with the cascade labels, which command
    the rotors directly.
    """
    if vehicle.Ixx > 0 and abs(vehicle.Ixz) > MAX_IXZ_RATIO * vehicle.Ixx:
        return (
            f"its product of inertia |Ixz| = {abs(vehicle.Ixz):.4g} kg m^2 is "
            f"{abs(vehicle.Ixz) / vehicle.Ixx:.2f} x Ixx (more than {MAX_IXZ_RATIO:g}): the "
            "low-level attitude loop (per-axis torque scaling by I_ii) does not track roll "
            "commands on it and every attitude-thrust label flies away; fly it with the cascade "
            "labels (nmhe/cascade-square), which command the rotors"
        )
    return None


def build(label: str, setting: FlightSetting, settings: LabelSettings | None = None) -> Built:
    """Build the controller (and estimator) of run label ``label`` for the flight ``setting``.

    A shipped label refuses a vehicle that its low-level attitude loop cannot fly
    (:func:`attitude_loop_problem`, :class:`~aerolearn.errors.ConfigError` with the reason).

    A shipped label's controller flies inside :class:`aerolearn.control.hold.FrozenHold`: on
    frozen measurements it holds a hover on its last trusted estimate (a user's label flies as
    its class is written).
    """
    if label in KNOWN_LABELS:
        problem = attitude_loop_problem(setting.vehicle)
        if problem is not None:
            raise ConfigError(f"{label} cannot fly {setting.vehicle.name}: {problem}")
    built = recipe_for(label).build(label, setting, settings or LabelSettings())
    if label not in KNOWN_LABELS:
        return built
    lat = compute_latency(label)
    built = replace(built, compute_latency_s=lat.seconds, compute_latency_source=lat.source)

    vehicle = setting.vehicle
    hold = FrozenHold(
        built.controller, vehicle.mass, float(hover_trim(vehicle).phi), built.command_bounds
    )
    return replace(built, controller=hold)


#: the run labels of the cascade H-/L-NMPC of thesis §3.4.2 (with ``-nmhe``: and its 12-state
#: NMHE), which command the rotors; they fly the Talon tricopter (``nmhe/cascade-square``)
CASCADE_LABELS = ("cascade", "cascade-nmhe")


@dataclass(frozen=True)
class LoopDelays:
    """The delays of the rotor loop declared to the cascade labels (s; 0: none).

    Attributes
    ----------
    measurement_s : age of a measurement when it arrives (the estimate's latency)
    actuator_s : time from sending a command until it reaches the rotors (the actuator chain; the
        label's own computation latency, :data:`COMPUTE_LATENCY`, is added by the recipe)
    motor_lag_s : the rotors' (and the tilt servo's) first-order time constant
    """

    measurement_s: float = 0.0
    actuator_s: float = 0.0
    motor_lag_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("measurement_s", "actuator_s", "motor_lag_s"):
            require_number(getattr(self, name), name)
            require(0 <= getattr(self, name) <= 0.5, name, "must be in [0, 0.5] s")

    @property
    def any(self) -> bool:
        """Whether any delay is declared."""
        return self.measurement_s > 0 or self.actuator_s > 0 or self.motor_lag_s > 0


def declared_delays(world: World) -> LoopDelays:
    """The delays of ``world``'s platform, declared to the cascade: its estimate latency, its
    actuator delay (every :class:`~aerolearn.sim.disturbances.CommandDelay`) and its rotors' time
    constant (:class:`~aerolearn.sim.disturbances.MotorLag`). These are what a user measures once
    on a vehicle (a step of the rotors, the latency of the estimate); on ``ideal`` all are 0."""
    actuator = sum(d.delay_s for d in world.disturbances if isinstance(d, CommandDelay))
    lags = [d.time_constant_s for d in world.disturbances if isinstance(d, MotorLag)]
    return LoopDelays(world.sensors.delay_s, float(actuator), max(lags, default=0.0))


def build_cascade(
    label: str,
    vehicle: VehicleParams,
    backend: Backend,
    use_state_estimate: bool = False,
    delays: LoopDelays | None = None,
) -> Built:
    """The cascade controller (and, for ``cascade-nmhe``, its NMHE) of ``label`` for ``vehicle``.

    ``backend`` is the OCP backend of the three solvers; ``use_state_estimate``: ``cascade-nmhe``
    feeds back the NMHE's filtered state. The bounds are the L-NMPC's rotor bounds (rad/s) and the
    NMHE's coefficient bounds; the latency is :data:`COMPUTE_LATENCY`'s.

    ``delays`` (None: none, the thesis's cascade) are the loop's declared delays
    (:func:`declared_delays` of the flown world): the controller predicts the measured state over
    the measurement's age, its own computation latency and the actuator delay, through the motor
    lag, with its model and the commands it sent
    (:class:`~aerolearn.control.delay.DelayPredictor`), and the NMHE is given, with each
    measurement, the rotor input that acted on the state it measures: the applied commands
    delayed by the measurement's age and filtered through the motor lag
    (:class:`~aerolearn.control.delay.AlignedInputs`).
    """
    require(label in CASCADE_LABELS, "label", f"expected one of {CASCADE_LABELS}, got {label!r}")
    learn = label == "cascade-nmhe"
    latency = compute_latency(label)
    d = delays or LoopDelays()
    ctrl = CascadeNmpc(
        vehicle,
        CascadeNmpcConfig(
            backend=backend,
            use_state_estimate=learn and use_state_estimate,
            measurement_delay_s=d.measurement_s,
            actuator_delay_s=d.actuator_s + latency.seconds if d.any else 0.0,
            motor_time_constant_s=d.motor_lag_s,
        ),
        name=label,
    )
    nmhe = CascadeNmhe(CascadeNmheConfig(backend=backend), vehicle=vehicle) if learn else None
    est: Estimator | None = nmhe
    if nmhe is not None and (d.measurement_s > 0 or d.motor_lag_s > 0):
        est = AlignedInputs(nmhe, d.measurement_s, d.motor_lag_s)
    return Built(
        ctrl,
        estimator=est,
        command_bounds=([float(v) for v in ctrl.lbu], [float(v) for v in ctrl.ubu]),
        estimate_bounds=dict(nmhe.bounds) if nmhe else {},
        backend=backend.value,
        compute_latency_s=latency.seconds,
        compute_latency_source=latency.source,
    )


# ----------------------------------------------------------------------------- user controllers
PROTOCOL_HELP = (
    "the controller protocol needs a `name` (str), a `rate_hz` (float, Hz, > 0), `reset()` and "
    "`step(t, measurement, reference, estimate) -> aerolearn.interfaces.ControlOutput` "
    "(see docs/experiments.md, 'Plug in a controller')"
)


def check_controller(ctrl: Any, where: str) -> None:
    """Check that ``ctrl`` follows the controller protocol; a :class:`ConfigError` says what is missing."""
    missing = []
    if not isinstance(getattr(ctrl, "name", None), str):
        missing.append("name")
    rate = getattr(ctrl, "rate_hz", None)
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0:
        missing.append("rate_hz")
    for meth in ("reset", "step"):
        if not callable(getattr(ctrl, meth, None)):
            missing.append(f"{meth}()")
    if missing:
        raise ConfigError(f"{where}: missing or invalid {', '.join(missing)}; {PROTOCOL_HELP}")


class CheckedController:
    """Wraps a user's controller and checks every answer against the protocol.

    A ``step`` that returns anything but a :class:`~aerolearn.interfaces.ControlOutput` with a
    finite 4-vector command raises a :class:`ConfigError` that says what the protocol wants.
    """

    def __init__(self, inner: Any, where: str) -> None:
        check_controller(inner, where)
        self.inner = inner
        self.where = where
        self.name: str = inner.name
        self.rate_hz = float(inner.rate_hz)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.inner.reset()

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """The wrapped controller's step, checked."""
        out = self.inner.step(t, measurement, reference, estimate)
        if not isinstance(out, ControlOutput):
            raise ConfigError(
                f"{self.where}: step() returned {type(out).__name__}, not a ControlOutput; "
                f"{PROTOCOL_HELP}"
            )
        cmd = np.asarray(out.command, dtype=float)
        if cmd.shape != (4,):
            raise ConfigError(
                f"{self.where}: step() returned a command of shape {cmd.shape}; expected (4,) "
                "([phi, theta, psi, F_z] in rad, rad, rad, N, or four actuator commands)"
            )
        return out


@dataclass(frozen=True)
class ClassRecipe:
    """A user's controller class as a recipe, checked each step.

    Built as ``cls(vehicle=...)`` when it takes a ``vehicle`` argument, else ``cls(vehicle)`` when
    it needs one positional argument, else ``cls()``.

    The class may define ``command_bounds`` (lower, upper), ``estimator`` and
    ``compute_latency_s`` (its declared computation latency, s; 0 without) attributes on its
    instances; they are used when present.

    Attributes
    ----------
    cls : the class (or factory)
    where : how the user named it, for error messages
    description : one line for listings
    """

    cls: Callable[..., Any]
    where: str
    description: str = "user controller"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """Construct the class for the flown vehicle and wrap it in :class:`CheckedController`."""
        params: Mapping[str, inspect.Parameter]
        try:
            params = inspect.signature(self.cls).parameters
        except (TypeError, ValueError):
            params = {}
        required = [
            p
            for p in params.values()
            if p.default is inspect.Parameter.empty
            and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        if "vehicle" in params:
            ctrl = self.cls(vehicle=setting.vehicle)
        elif required:
            ctrl = self.cls(setting.vehicle)
        else:
            ctrl = self.cls()
        bounds = getattr(ctrl, "command_bounds", None)
        if callable(bounds):
            bounds = bounds()
        est = getattr(ctrl, "estimator", None)
        lat = compute_latency(label, ctrl)
        return Built(
            CheckedController(ctrl, f"controller {self.where}"),
            est,
            bounds,
            compute_latency_s=lat.seconds,
            compute_latency_source=lat.source,
        )


def _as_recipe(obj: Any, where: str) -> Recipe:
    if callable(getattr(obj, "build", None)) and not inspect.isclass(obj):
        return obj  # already a recipe
    if inspect.isclass(obj) or callable(obj):
        return ClassRecipe(obj, where)
    raise ConfigError(f"controllers: {where!r} is neither a controller class nor a recipe")


def describe_labels() -> list[tuple[str, str]]:
    """``(label, description)`` of every registered label."""
    return [(k, getattr(_RECIPES[k], "description", "")) for k in registered_labels()]


def describe_latencies() -> list[tuple[str, ComputeLatency]]:
    """``(label, declared latency)`` of every registered label and of the cascade labels."""
    labels = [*registered_labels(), *(k for k in COMPUTE_LATENCY if k not in _RECIPES)]
    other = ComputeLatency(
        0.0, "declared when built (its class's compute_latency_s attribute), else 0"
    )
    return [(k, COMPUTE_LATENCY.get(k, other)) for k in labels]
