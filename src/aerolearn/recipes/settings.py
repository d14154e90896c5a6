"""What the run labels' builds depend on: the thesis's masses and bounds scaled to the flown
vehicle, :class:`FlightSetting` (what the scenario knows) and the experiment's typed overrides
(:class:`LabelSettings` and its option groups). See :mod:`aerolearn.recipes`."""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass, field

from aerolearn.config import require, require_positive, require_vector
from aerolearn.control.flc_aerial import (
    AerialFlcConfig,
    ThesisCase,
)
from aerolearn.control.nmpc import InputReference
from aerolearn.models.params import GRAVITY, VehicleParams
from aerolearn.ocp import acados_available
from aerolearn.ocp.problem import Backend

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
