"""Scenarios as data: the vehicle, reference, disturbances, sensors, duration and start of a flight.

A :class:`Scenario` is everything a flight needs except the controller. It reads from and writes to
TOML, so a reader can open a scenario file and see the whole case study::

    name = "circle with four payload drops"
    duration = 37.699111843077517     # s; omitted: the reference's duration
    x0 = [0.0, 0.0, 1.5]              # start position, m (at rest); omitted: the reference's start

    [flight]
    vehicle = "tricopter-3dp"         # a shipped name, or a vehicle TOML (relative to this file)
    mass = 1.442                      # optional take-off mass override, kg
    profile = "flight"                # the simulated world: "flight" (default) or "ideal"

    [flight.world]                    # optional overrides of the flight profile's values
    thrust_map_error = -0.05

    [reference]
    kind = "circle"                   # aerolearn.references.ReferenceKind
    radius = 1.5
    speed = 1.0

    [[disturbances]]
    kind = "payload-drop"             # DisturbanceKind
    times = [9.42, 18.85]
    drops = [0.086, 0.114]

Unknown keys and out-of-range values raise :class:`~aerolearn.errors.ConfigError` naming them.
Every thesis case study ships as a file in this package (:func:`shipped_scenarios`), and
``aerolearn run --scenario FILE.toml --controllers a,b`` flies any scenario with any labels.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import write_text
from aerolearn.config import dumps_toml, from_mapping, load_toml, require, to_mapping
from aerolearn.errors import ConfigError
from aerolearn.interfaces import Reference
from aerolearn.models.params import VehicleParams, resolve_vehicle
from aerolearn.references.factory import REFERENCE_CLASSES, ReferenceKind, reference_from_config
from aerolearn.sim import disturbances as dist
from aerolearn.sim import wind
from aerolearn.sim.lowlevel import LowLevelConfig
from aerolearn.sim.plant import PlantConfig
from aerolearn.sim.profile import (
    PlantProfile,
    SensingSetup,
    World,
    WorldOverrides,
    resolve_world,
)
from aerolearn.sim.runner import initial_state
from aerolearn.sim.settings import RunnerConfig


@dataclass(frozen=True)
class FlightConfig:
    """Vehicle, sensors and plant settings of an aerial experiment.

    Attributes
    ----------
    vehicle : name of a shipped parameter set (``aerolearn.models.available_vehicles()``), or the
        path of a vehicle TOML file (``*.toml``; fields a vehicle kind does not use may be left out)
    mass : take-off mass override, kg (None: the parameter set's mass)
    profile : the simulated world (:class:`~aerolearn.sim.profile.PlantProfile`): ``flight``
        (the default: rotor drag, thrust-map error, battery sag, motor lag, actuator delay and an
        estimator-like measurement) or ``ideal`` (the plant the controllers model)
    sensing : the ``flight`` profile's sensing setup (None: the vehicle class's; see
        :mod:`aerolearn.sim.profile`)
    world : overrides of the ``flight`` profile's values (``[flight.world]``)
    noise_std : measurement noise per state channel (12,), state units (None: the sensing
        setup's on ``flight``, 2 mm / 1 cm/s / 2 mrad / 0.01 rad/s white noise on ``ideal``)
    sensor_delay_s : measurement latency, s (None: the sensing setup's on ``flight``, 0 on
        ``ideal``)
    declared_delay_s : measurement delay declared to the controllers, s (0: none declared; the
        NMPC recipes predict the measured state forward over it; usually ``sensor_delay_s``)
    dropout : measurement dropout probability
    plant_dt : plant step, s
    low_level_rate_hz : attitude-loop rate, Hz
    """

    vehicle: str = "tricopter-3dp"
    mass: float | None = None
    profile: PlantProfile = PlantProfile.FLIGHT
    sensing: SensingSetup | None = None
    world: WorldOverrides = field(default_factory=WorldOverrides)
    noise_std: tuple[float, ...] | None = None
    sensor_delay_s: float | None = None
    declared_delay_s: float = 0.0
    dropout: float = 0.0
    plant_dt: float = 0.001
    low_level_rate_hz: float = 500.0

    def __post_init__(self) -> None:
        require(
            0 <= self.declared_delay_s <= 1.0,
            "flight.declared_delay_s",
            "must be in [0, 1] s",
        )

    def resolve_world(self, vehicle: VehicleParams | None = None) -> World:
        """The plant profile these fields describe for ``vehicle`` (default: :meth:`load_vehicle`)."""
        return resolve_world(
            vehicle if vehicle is not None else self.load_vehicle(),
            self.profile,
            sensing=self.sensing,
            overrides=self.world,
            vehicle_overrides=self.vehicle_world(),
            noise_std=self.noise_std,
            sensor_delay_s=self.sensor_delay_s,
            dropout=self.dropout,
        )

    def runner_config(
        self, vehicle: VehicleParams | None = None, world: World | None = None
    ) -> RunnerConfig:
        """The runner settings these fields describe (the measurement model of the profile;
        ``world``: the one already resolved, else :meth:`resolve_world` of ``vehicle``)."""
        return RunnerConfig(
            plant=PlantConfig(
                dt=self.plant_dt, low_level=LowLevelConfig(rate_hz=self.low_level_rate_hz)
            ),
            sensors=(world or self.resolve_world(vehicle)).sensors,
        )

    def vehicle_world(self) -> WorldOverrides | None:
        """The ``[world]`` table of a vehicle TOML (its overrides of the plant profile), or None
        (a shipped vehicle, or a file without one)."""
        if not self.vehicle.endswith(".toml"):
            return None
        table = load_toml(self.vehicle).get("world")
        if table is None:
            return None
        require(isinstance(table, Mapping), f"{self.vehicle}: world", "a table")
        return from_mapping(WorldOverrides, table, where=f"{self.vehicle}: world")

    def load_vehicle(self) -> VehicleParams:
        """The true vehicle (a shipped name or a vehicle TOML), with the mass override."""
        overrides = {} if self.mass is None else {"mass": self.mass}
        return resolve_vehicle(self.vehicle, **overrides)


class DisturbanceKind(enum.Enum):
    """The disturbances a scenario file can name (``kind`` of a ``[[disturbances]]`` table)."""

    PAYLOAD_DROP = "payload-drop"
    GROUND_EFFECT = "ground-effect"
    FAN_GUST = "fan-gust"
    OUTDOOR_WIND = "outdoor-wind"
    COEFFICIENT_DRIFT = "coefficient-drift"
    BATTERY_SAG = "battery-sag"
    COMMAND_DELAY = "command-delay"
    MOTOR_LAG = "motor-lag"
    CONSTANT_FORCE = "constant-force"
    ROTOR_DRAG = "rotor-drag"
    THRUST_MAP_ERROR = "thrust-map-error"


DISTURBANCE_CLASSES: Mapping[DisturbanceKind, type] = {
    DisturbanceKind.PAYLOAD_DROP: dist.PayloadDrop,
    DisturbanceKind.GROUND_EFFECT: dist.GroundEffect,
    DisturbanceKind.FAN_GUST: wind.FanGust,
    DisturbanceKind.OUTDOOR_WIND: wind.OutdoorWind,
    DisturbanceKind.COEFFICIENT_DRIFT: dist.CoefficientDrift,
    DisturbanceKind.BATTERY_SAG: dist.BatterySag,
    DisturbanceKind.COMMAND_DELAY: dist.CommandDelay,
    DisturbanceKind.MOTOR_LAG: dist.MotorLag,
    DisturbanceKind.CONSTANT_FORCE: dist.ConstantForce,
    DisturbanceKind.ROTOR_DRAG: dist.RotorDrag,
    DisturbanceKind.THRUST_MAP_ERROR: dist.ThrustMapError,
}


def _kind_of(obj: Any, classes: Mapping[Any, type], what: str) -> Any:
    for kind, cls in classes.items():
        if type(obj) is cls:
            return kind
    raise ConfigError(f"{what}: {type(obj).__name__} cannot be written to a scenario file")


#: mean acceleration of the start-up ramp of a moving reference, m/s^2 (see :func:`start_ramp_s`)
START_ACCELERATION = 0.5


def start_ramp_s(speed: float) -> float:
    """Start-up (and stop) ramp of a reference that cruises at ``speed`` (m/s), s.

    The rule every shipped scenario follows: a moving reference starts from rest and reaches its
    speed along the quintic smoothstep of :func:`aerolearn.references.ramp_profile` over
    ``speed / 0.5 m/s^2`` (peak acceleration 1.875 x 0.5 = 0.94 m/s^2), at least 1 s and at most
    5 s; it slows down to rest the same way at the end. (Before, references started at full
    speed and the start-up transient dominated the short runs' means.)
    """
    require(math.isfinite(speed) and speed >= 0, "speed", "must be a speed >= 0 (m/s)")
    return float(min(5.0, max(1.0, speed / START_ACCELERATION)))


def mass_range(
    vehicle: VehicleParams | float,
    disturbances: Sequence[Any],
    reference: Reference | None = None,
    duration: float | None = None,
) -> tuple[float, float]:
    """(lowest, highest) mass, kg, that a mass estimator should expect through ``disturbances``.

    Every :class:`~aerolearn.sim.disturbances.PayloadDrop` lowers the true mass by its drops. With
    a :class:`~aerolearn.sim.disturbances.GroundEffect`, a ``vehicle`` and a ``reference``, the
    lowest mass is the *apparent* one, ``m / (T_IGE / T_OGE)`` at the reference's lowest height
    (sampled every 0.05 s over ``duration``): extra thrust near the ground looks like less mass.
    """
    mass = vehicle if isinstance(vehicle, int | float) else vehicle.mass
    dropped = sum(sum(d.drops) for d in disturbances if isinstance(d, dist.PayloadDrop))
    low = float(mass) - float(dropped)
    ges = [d for d in disturbances if isinstance(d, dist.GroundEffect)]
    if ges and reference is not None and isinstance(vehicle, VehicleParams):
        t_end = duration if duration is not None else reference.duration
        t = np.arange(0.0, float(t_end) + 1e-9, 0.05)
        z_min = float(np.min(reference.evaluate(t).pos[:, 2]))
        low /= float(ges[0].ratio(max(z_min, 1e-3), vehicle))
    return (low, float(mass))


def disturbance_from_config(kind: DisturbanceKind | str, params: Mapping[str, Any]) -> Any:
    """Build the disturbance ``kind`` from its parameter table (unknown keys are errors)."""
    if not isinstance(kind, DisturbanceKind):
        try:
            kind = DisturbanceKind(kind)
        except ValueError:
            allowed = ", ".join(repr(k.value) for k in DisturbanceKind)
            raise ConfigError(f"disturbances.kind: {kind!r} is not one of {allowed}") from None
    return from_mapping(DISTURBANCE_CLASSES[kind], params, where=f"disturbances.{kind.value}")


@dataclass(frozen=True)
class Scenario:
    """One flight without its controller (see the module docstring for the TOML layout).

    Attributes
    ----------
    name : a short title
    flight : vehicle (shipped name or vehicle TOML, mass override), sensors and plant
        (:class:`aerolearn.experiments.flight.FlightConfig`)
    reference : the reference trajectory (a shipped :class:`~aerolearn.references.ReferenceKind`)
    disturbances : the disturbances, each seeded per run
    duration : flight time, s (None: the reference's duration)
    x0 : start position, m, at rest and level (None: the reference's start point)
    """

    name: str
    flight: Any
    reference: Reference
    disturbances: tuple[Any, ...] = ()
    duration: float | None = None
    x0: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        require(isinstance(self.flight, FlightConfig), "flight", "a FlightConfig")
        require(
            type(self.reference) in REFERENCE_CLASSES.values(),
            "reference",
            "a reference of aerolearn.references.ReferenceKind",
        )
        for d in self.disturbances:
            _kind_of(d, DISTURBANCE_CLASSES, "disturbances")
        if self.duration is not None:
            require(
                math.isfinite(self.duration) and self.duration > 0,
                "duration",
                f"must be a positive number of seconds, got {self.duration!r}",
            )
        if self.x0 is not None:
            require(
                len(self.x0) == 3 and all(math.isfinite(v) for v in self.x0),
                "x0",
                "three finite coordinates (m)",
            )

    @property
    def flight_time(self) -> float:
        """The flight's duration, s."""
        return float(self.duration if self.duration is not None else self.reference.duration)

    def initial_state(self) -> np.ndarray:
        """The 12-state start: ``x0`` (or the reference's start), at rest and level."""
        pos = self.x0 if self.x0 is not None else self.reference.evaluate(0.0).pos[0]
        return initial_state(tuple(float(v) for v in pos))

    def mass_range(self) -> tuple[float, float]:
        """(lowest, highest) mass over the flight, kg: take-off mass minus every drop, and the
        apparent mass in ground effect (see :func:`mass_range`)."""
        return mass_range(
            self.flight.load_vehicle(), self.disturbances, self.reference, self.flight_time
        )

    def to_mapping(self) -> dict[str, Any]:
        """Plain TOML-ready data (the layout of the module docstring)."""
        out: dict[str, Any] = {"name": self.name}
        if self.duration is not None:
            out["duration"] = float(self.duration)
        if self.x0 is not None:
            out["x0"] = [float(v) for v in self.x0]
        out["flight"] = to_mapping(self.flight)
        ref_kind = _kind_of(self.reference, REFERENCE_CLASSES, "reference")
        out["reference"] = {"kind": ref_kind.value, **to_mapping(self.reference)}
        out["disturbances"] = [
            {"kind": _kind_of(d, DISTURBANCE_CLASSES, "disturbances").value, **to_mapping(d)}
            for d in self.disturbances
        ]
        return out

    def dumps(self) -> str:
        """The scenario as TOML text (arrays of numbers on one line)."""
        return _compact_arrays(dumps_toml(self.to_mapping()))

    def save(self, path: str | Path) -> Path:
        """Write the scenario to ``path`` (TOML); returns the path."""
        return write_text(path, self.dumps())


_ARRAY = re.compile(r"\[\n((?:[ \t]+[^\[\]\n{}]+,\n)+)\]")


def _compact_arrays(text: str) -> str:
    """Put each multi-line array of scalars on one line."""
    return _ARRAY.sub(
        lambda m: "[" + ", ".join(v.strip().rstrip(",") for v in m.group(1).splitlines()) + "]",
        text,
    )


def scenario_from_mapping(data: Mapping[str, Any], base_dir: Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from parsed TOML; a relative vehicle path is taken from ``base_dir``."""
    allowed = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(data) - allowed)
    require(not unknown, ", ".join(unknown), f"unknown scenario key(s); allowed: {sorted(allowed)}")
    require("reference" in data, "reference", "a scenario needs a [reference] table with a kind")
    flight_data = dict(data.get("flight", {}))
    vehicle = flight_data.get("vehicle")
    if isinstance(vehicle, str) and vehicle.endswith(".toml") and base_dir is not None:
        vp = Path(vehicle)
        flight_data["vehicle"] = str(vp if vp.is_absolute() else (base_dir / vp).resolve())
    flight = from_mapping(FlightConfig, flight_data, where="flight")
    ref_table = dict(data["reference"])
    require("kind" in ref_table, "reference.kind", 'missing (e.g. kind = "circle")')
    reference = reference_from_config(ref_table.pop("kind"), ref_table)
    dists = data.get("disturbances", [])
    require(isinstance(dists, list), "disturbances", "an array of tables ([[disturbances]])")
    built = []
    for i, table in enumerate(dists):
        require(isinstance(table, Mapping), f"disturbances[{i}]", "a table")
        table = dict(table)
        require("kind" in table, f"disturbances[{i}].kind", "missing")
        built.append(disturbance_from_config(table.pop("kind"), table))
    x0 = data.get("x0")
    if x0 is not None:
        require(
            isinstance(x0, list | tuple) and len(x0) == 3,
            "x0",
            "three numbers (m)",
        )
        x0 = tuple(float(v) for v in x0)
    duration = data.get("duration")
    if duration is not None:
        require(
            isinstance(duration, int | float) and not isinstance(duration, bool),
            "duration",
            "a number (s)",
        )
    name = data.get("name", "scenario")
    require(isinstance(name, str), "name", "a string")
    sc = Scenario(
        name=name,
        flight=flight,
        reference=reference,
        disturbances=tuple(built),
        duration=None if duration is None else float(duration),
        x0=x0,
    )
    check_physical(sc)
    return sc


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file (a relative vehicle path is relative to the file)."""
    p = Path(path)
    return scenario_from_mapping(load_toml(p), base_dir=p.parent)


def check_physical(scenario: Scenario) -> None:
    """Reject a scenario that no vehicle could fly, naming the field (before any flight).

    Today: payload drops that would leave the vehicle with no mass.
    """
    low, high = scenario.mass_range()
    require(
        low > 0.1 * high,
        "disturbances.payload-drop.drops",
        f"the drops ({high - low:.3f} kg in all) leave {low:.3f} kg of a {high:.3f} kg vehicle; "
        "at least 10 % of the take-off mass must remain",
    )


def with_profile(config: Any, profile: PlantProfile) -> Any:
    """A copy of the configuration dataclass ``config`` in which every plant profile is
    ``profile``: each :class:`FlightConfig`'s and each field of type
    :class:`~aerolearn.sim.profile.PlantProfile` (or ``PlantProfile | None``, where None
    means "the scenario's own"), at any depth (other values are kept)."""
    if isinstance(config, FlightConfig):
        return dataclasses.replace(config, profile=profile)
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return config
    changes: dict[str, Any] = {}
    optional = _optional_profile_fields(type(config))
    for f in dataclasses.fields(config):
        if not f.init:
            continue
        v = getattr(config, f.name)
        if isinstance(v, PlantProfile) or (v is None and f.name in optional):
            changes[f.name] = profile
        elif isinstance(v, Scenario):
            changes[f.name] = dataclasses.replace(v, flight=with_profile(v.flight, profile))
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            new = with_profile(v, profile)
            if new is not v:
                changes[f.name] = new
    return dataclasses.replace(config, **changes) if changes else config


def _optional_profile_fields(cls: type) -> frozenset[str]:
    """Names of the fields of dataclass ``cls`` typed ``PlantProfile | None``."""
    hints = typing.get_type_hints(cls)
    return frozenset(
        name
        for name, hint in hints.items()
        if typing.get_origin(hint) in (typing.Union, types.UnionType)
        and set(typing.get_args(hint)) == {PlantProfile, type(None)}
    )


def shipped_scenarios() -> list[str]:
    """Names of the scenario files shipped with aerolearn (the thesis's case studies)."""
    root = resources.files("aerolearn.scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def scenario_path(name: str) -> Path:
    """Path of the shipped scenario ``name`` (see :func:`shipped_scenarios`)."""
    names = shipped_scenarios()
    if name not in names:
        raise ConfigError(f"unknown scenario {name!r}; shipped: {', '.join(names)}")
    return Path(str(resources.files("aerolearn.scenarios") / f"{name}.toml"))


def load_shipped(name: str) -> Scenario:
    """Load the shipped scenario ``name``."""
    return load_scenario(scenario_path(name))


def resolve(spec: str | Path) -> Scenario:
    """A scenario from a file path or a shipped name."""
    p = Path(spec)
    if p.suffix == ".toml" or p.exists():
        return load_scenario(p)
    return load_shipped(str(spec))


__all__ = [
    "DISTURBANCE_CLASSES",
    "DisturbanceKind",
    "FlightConfig",
    "ReferenceKind",
    "Scenario",
    "check_physical",
    "disturbance_from_config",
    "load_scenario",
    "load_shipped",
    "mass_range",
    "resolve",
    "scenario_from_mapping",
    "scenario_path",
    "shipped_scenarios",
    "start_ramp_s",
    "with_profile",
]
