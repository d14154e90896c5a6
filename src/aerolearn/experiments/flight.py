"""Pieces shared by the aerial experiments: flight settings, controller factory, one seeded flight.

Every aerial experiment accepts a list of run labels (``controllers`` in its config, or
``--controllers`` on the command line) so that any controller can be compared with any other on the
identical scenario and seed. Known labels: ``pid`` (cascaded PID baseline), ``flc`` and ``sl-flc``
(feedback linearization without/with simple learning; ``flc-i`` with integral action), ``nmpc`` and ``nmpc-nmhe`` (NMPC without/with
online NMHE learning), ``gp-nmpc`` (NMPC with online GP disturbance learning, thesis ch. 5).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.errors import ConfigError
from aerolearn.models.params import VehicleParams, load_vehicle
from aerolearn.references.base import Reference
from aerolearn.sim.disturbances import Disturbance
from aerolearn.sim.log import Log
from aerolearn.sim.lowlevel import LowLevelConfig
from aerolearn.sim.plant import PlantConfig
from aerolearn.sim.runner import RunnerConfig, simulate
from aerolearn.sim.sensors import SensorConfig

#: option keys each controller family understands (an experiment's options serve every label)
_FLC_OPTIONS = ("case", "d_hat0", "mass", "config")
_NMPC_OPTIONS = (
    "backend",
    "nmpc_rate_hz",
    "nmhe_rate_hz",
    "nmhe_params",
    "mass_bounds",
    "force_bound",
    "input_reference",
    "phi_ref",
    "nmpc_weights",
)
_GP_OPTIONS = (
    "gp_kernel",
    "gp_moment_matching",
    "gp_variance",
    "gp_switch_time",
    "gp_long_s",
    "gp_window",
)
KNOWN_LABELS = ("pid", "flc", "flc-i", "sl-flc", "nmpc", "nmpc-nmhe", "gp-nmpc")
#: thrust-bound mass per kg of vehicle (the thesis's 1.9 kg maximum take-off mass of its 1.442 kg
#: tricopter, scaled to other vehicles)
BOUND_MASS_RATIO = 1.9 / 1.442


@dataclass(frozen=True)
class FlightConfig:
    """Vehicle, sensors and plant settings of an aerial experiment.

    Attributes
    ----------
    vehicle : name of a shipped parameter set (``aerolearn.models.available_vehicles()``)
    mass : take-off mass override, kg (None: the parameter set's mass)
    noise_std : measurement noise per state channel (12,), state units
    sensor_delay_s : measurement delay, s
    dropout : measurement dropout probability
    plant_dt : plant step, s
    low_level_rate_hz : attitude-loop rate, Hz
    """

    vehicle: str = "tricopter-3dp"
    mass: float | None = None
    noise_std: tuple[float, ...] = (0.002,) * 3 + (0.01,) * 3 + (0.002,) * 3 + (0.01,) * 3
    sensor_delay_s: float = 0.0
    dropout: float = 0.0
    plant_dt: float = 0.001
    low_level_rate_hz: float = 500.0

    def runner_config(self) -> RunnerConfig:
        """The runner settings these fields describe."""
        return RunnerConfig(
            plant=PlantConfig(
                dt=self.plant_dt, low_level=LowLevelConfig(rate_hz=self.low_level_rate_hz)
            ),
            sensors=SensorConfig(
                noise_std=self.noise_std, delay_s=self.sensor_delay_s, dropout=self.dropout
            ),
        )

    def load_vehicle(self) -> VehicleParams:
        """The true vehicle."""
        if self.mass is None:
            return load_vehicle(self.vehicle)
        return load_vehicle(self.vehicle, mass=self.mass)


@dataclass(frozen=True)
class Built:
    """A controller (and estimator) ready to fly, with the bounds metrics check."""

    controller: Any
    estimator: Any = None
    command_bounds: tuple[list[float], list[float]] | None = None
    estimate_bounds: dict[str, tuple[float, float]] = field(default_factory=dict)


def check_labels(labels: Sequence[str], allowed: Sequence[str] = KNOWN_LABELS) -> tuple[str, ...]:
    """Validate a list of run labels; unknown ones raise a :class:`ConfigError` naming them."""
    bad = [lab for lab in labels if lab not in allowed]
    require(not bad, "controllers", f"unknown run label(s) {bad}; known: {', '.join(allowed)}")
    require(len(labels) > 0, "controllers", "needs at least one run label")
    require(len(set(labels)) == len(labels), "controllers", "labels must be unique")
    return tuple(labels)


def _optional(module: str, label: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ConfigError(
            f"controller {label!r} is not available in this build of aerolearn ({module}: {exc})"
        ) from None


def build_controller(
    label: str, vehicle: VehicleParams, options: dict[str, Any] | None = None
) -> Built:
    """Build the controller (and estimator) of run label ``label`` for ``vehicle``.

    ``options`` are label-specific overrides (e.g. the NMPC's u_ref or the NMHE's parameter set).
    """
    options = dict(options or {})
    unknown = set(options) - set(_FLC_OPTIONS) - set(_NMPC_OPTIONS) - set(_GP_OPTIONS)
    require(not unknown, "options", f"unknown controller option(s) {sorted(unknown)}")
    if label == "pid":
        from aerolearn.control.pid import PidConfig, PidController

        cfg = PidConfig(mass=vehicle.mass)
        return Built(PidController(cfg, name="pid"), command_bounds=cfg.bounds())
    if label in ("flc", "flc-i", "sl-flc"):
        mod = _optional("aerolearn.control.flc_aerial", label)
        return mod.build_for_experiment(
            label, vehicle, {k: v for k, v in options.items() if k in _FLC_OPTIONS}
        )
    if label in ("nmpc", "nmpc-nmhe"):
        return _build_nmpc(label, vehicle, options)
    if label == "gp-nmpc":
        return _build_gp_nmpc(label, vehicle, options)
    raise ConfigError(f"controllers: unknown run label {label!r}; known: {', '.join(KNOWN_LABELS)}")


def fly(
    label: str,
    flight: FlightConfig,
    reference: Reference,
    duration: float,
    disturbances: Sequence[Disturbance],
    seed: int,
    x0: np.ndarray | None = None,
    options: dict[str, Any] | None = None,
    meta: dict[str, Any] | None = None,
    progress: bool = False,
) -> Log:
    """One seeded flight of run label ``label`` (fresh controller and disturbance realisation)."""
    vehicle = flight.load_vehicle()
    built = build_controller(label, vehicle, options)
    return simulate(
        vehicle,
        built.controller,
        reference,
        duration,
        x0=x0,
        estimator=built.estimator,
        disturbances=disturbances,
        config=flight.runner_config(),
        seed=seed,
        command_bounds=built.command_bounds,
        estimate_bounds=built.estimate_bounds,
        meta={"label": label, **(meta or {})},
        progress=progress,
    )


def _build_nmpc(label: str, vehicle: VehicleParams, options: dict[str, Any]) -> Built:
    """The §3.4.1.2 NMPC (and, for ``nmpc-nmhe``, the NMHE feeding it) for ``vehicle``.

    Options: ``backend`` (an :class:`aerolearn.ocp.Backend` value), ``nmpc_rate_hz`` (thesis 50),
    ``nmhe_rate_hz`` (thesis 30), ``nmhe_params`` (``"m,Fx,Fy"`` or ``"m"``), ``mass_bounds``
    (kg), ``force_bound`` (N), ``input_reference`` (``"feedforward"`` or the thesis's
    ``"constant"``), ``phi_ref`` (rad; default: the vehicle's hover-trim roll — the
    thesis's -0.0414 plays the same role for its tricopter), ``nmpc_weights`` (``"thesis-3.6"``,
    the default, or ``"thesis-5"``: the ch.5 weights with W_N = 1.5 W_x). The thrust bounds use
    ``bound_mass = vehicle.mass * 1.9 / 1.442`` (:data:`BOUND_MASS_RATIO`).
    """
    nmpc_mod = _optional("aerolearn.control.nmpc", label)
    from aerolearn.models.trim import hover_trim

    backend = options.get("backend", "casadi-rti")
    phi_ref = options.get("phi_ref")
    if phi_ref is None:
        phi_ref = hover_trim(vehicle).phi
    weights = options.get("nmpc_weights", "thesis-3.6")
    require(weights in ("thesis-3.6", "thesis-5"), "nmpc_weights", "'thesis-3.6' or 'thesis-5'")
    extra: dict[str, Any] = {}
    if weights == "thesis-5":
        from aerolearn.control.gp_nmpc import W_N_CH5, W_U_CH5, W_X_CH5

        extra = {"W_x": W_X_CH5, "W_u": W_U_CH5, "W_N": W_N_CH5}
    cfg = nmpc_mod.PositionNmpcConfig(
        backend=backend,
        mass=vehicle.mass,
        bound_mass=vehicle.mass * BOUND_MASS_RATIO,
        mass_range=(min(0.3, vehicle.mass), max(5.0, 2.0 * vehicle.mass)),
        phi_ref=float(phi_ref),
        input_reference=nmpc_mod.InputReference(options.get("input_reference", "feedforward")),
        **extra,
    )
    ctrl = nmpc_mod.PositionNmpc(cfg, name=label)
    ctrl.rate_hz = float(options.get("nmpc_rate_hz", 50.0))
    bounds = ([float(v) for v in ctrl.lbu], [float(v) for v in ctrl.ubu])
    bounds[0][2], bounds[1][2] = -np.pi, np.pi
    if label == "nmpc":
        return Built(ctrl, command_bounds=bounds)
    est, est_bounds = _build_nmhe(label, vehicle, options)
    return Built(ctrl, estimator=est, command_bounds=bounds, estimate_bounds=est_bounds)


def _build_nmhe(label: str, vehicle: VehicleParams, options: dict[str, Any]) -> tuple[Any, dict]:
    """The §3.4.1.2 NMHE with the experiment's options (see :func:`_build_nmpc`)."""
    nmhe_mod = _optional("aerolearn.estimation.nmhe", label)
    names = tuple(options.get("nmhe_params", "m,Fx,Fy").split(","))
    cfg = nmhe_mod.NmheConfig(
        backend=options.get("backend", "casadi-rti"),
        rate_hz=float(options.get("nmhe_rate_hz", 30.0)),
        estimate=names,
        mass_bounds=tuple(options.get("mass_bounds", (1.35, 2.0))),
        force_bound=float(options.get("force_bound", 4.0)),
    )
    est = nmhe_mod.Nmhe(cfg, name="nmhe")
    return est, {n: tuple(float(b) for b in est.bounds[n]) for n in names}


def _build_gp_nmpc(label: str, vehicle: VehicleParams, options: dict[str, Any]) -> Built:
    """The §5.4 GP-NMPC for ``vehicle`` (ch.5 weights, bounds (5.21), per-stage GP forces).

    Options: ``backend``, ``nmpc_rate_hz`` (50), ``nmpc_weights`` (``"thesis-5"`` default here,
    or ``"thesis-3.6"``), ``gp_kernel`` (``"se"`` or ``"pseudo-periodic"``),
    ``gp_moment_matching`` (bool), ``gp_variance`` (``"tighten"`` or ``"none"``),
    ``gp_switch_time`` (s: plain NMPC before it), ``gp_long_s`` (s), ``gp_window`` (samples).
    """
    mod = _optional("aerolearn.control.gp_nmpc", label)
    from aerolearn.learning.gp import KernelKind, MixtureConfig

    weights = options.get("nmpc_weights", "thesis-5")
    require(weights in ("thesis-3.6", "thesis-5"), "nmpc_weights", "'thesis-3.6' or 'thesis-5'")
    extra: dict[str, Any] = {"backend": options.get("backend", "casadi-rti")}
    if weights == "thesis-3.6":
        from aerolearn.control.nmpc import PositionNmpcConfig

        d = PositionNmpcConfig()
        extra |= {"W_x": d.W_x, "W_u": d.W_u, "W_N": d.W_N}
    nmpc_cfg = mod.chapter5_nmpc(vehicle.mass, **extra)
    cfg = mod.GpNmpcConfig(
        nmpc=nmpc_cfg,
        mixture=MixtureConfig(
            kernel=KernelKind(options.get("gp_kernel", "se")),
            long_s=float(options.get("gp_long_s", 15.0)),
            window=int(options.get("gp_window", 200)),
        ),
        moment_matching=bool(options.get("gp_moment_matching", True)),
        variance_use=mod.VarianceUse(options.get("gp_variance", "tighten")),
        switch_time=float(options.get("gp_switch_time", 0.0)),
        rate_hz=float(options.get("nmpc_rate_hz", 50.0)),
    )
    ctrl = mod.GpNmpc(cfg, name=label)
    bounds = ([float(v) for v in ctrl.nmpc.lbu], [float(v) for v in ctrl.nmpc.ubu])
    bounds[0][2], bounds[1][2] = -np.pi, np.pi
    return Built(ctrl, command_bounds=bounds)
