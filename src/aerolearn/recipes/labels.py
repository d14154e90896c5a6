"""The shipped recipes (:class:`PidRecipe`, :class:`FlcRecipe`, :class:`NmpcRecipe`,
:class:`GpNmpcRecipe`) and what a recipe builds (:class:`Built`)."""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from aerolearn.control import gp_nmpc
from aerolearn.control.flc import FlcMode
from aerolearn.control.flc_aerial import (
    AerialFlc,
    thesis_aerial_config,
)
from aerolearn.control.gp_nmpc import W_N_CH5, W_U_CH5, W_X_CH5
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.control.pid import PidConfig, PidController
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.interfaces import Controller, Estimator
from aerolearn.learning.gp import KernelKind, MixtureConfig
from aerolearn.models.trim import hover_trim
from aerolearn.recipes.settings import (
    FLCI_GAIN_RATIO,
    THESIS_NMHE_MASS,
    BoundsWarning,
    FlightSetting,
    LabelSettings,
    NmpcWeights,
    mass_scale,
    nmpc_thrust_bounds,
)
from aerolearn.sim.runner import ThrustBoundWarning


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
