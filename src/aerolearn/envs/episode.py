"""What an episode of :class:`~aerolearn.envs.flight.FlightEnv` is: the observation and action
layout (:data:`OBSERVATION_NAMES`, :data:`OBSERVATION_SCALES`, :data:`ACTION_NAMES`), the
spaces' kind, the reward's weights (:class:`RewardConfig`), why an episode ends early
(:class:`EpisodeEnd`), the random start (:class:`StartSpread`) and the scenario it flies
(:func:`hover_scenario`, :func:`experiment_scenario`, :func:`as_scenario`, :func:`with_vehicle`).
The environment's module docstring describes each in full.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.errors import ConfigError
from aerolearn.models.dynamics import STATE_NAMES, rotation_zyx
from aerolearn.models.layout import POS, VEL
from aerolearn.models.params import GRAVITY
from aerolearn.references import Hover
from aerolearn.scenarios import FlightConfig, Scenario, resolve, scenario_from_mapping
from aerolearn.sim.outcome import ExitStatus

#: the vehicle every environment flies unless ``vehicle=`` names another (a 0.89 kg quadrotor)
DEFAULT_VEHICLE = "quad-micro"
#: the agent's default computation time, s: Stable-Baselines3's PPO ``MlpPolicy`` (two hidden
#: layers of 64) answering one observation with ``predict`` took 0.245 ms (median of 500, one
#: torch thread) on aerolearn's 2-core development machine; a command applies one plant tick
#: after its measurement, not in the same tick
POLICY_LATENCY_S = 0.25e-3

#: names of the observation's entries (see the module docstring for units)
OBSERVATION_NAMES: tuple[str, ...] = (
    *STATE_NAMES,
    "ex",
    "ey",
    "ez",
    "evx",
    "evy",
    "evz",
    "ax_ref",
    "ay_ref",
    "az_ref",
    "epsi",
    "t_left",
)
#: the normalized observation's divisors, in the entries' units (the time's is the duration)
OBSERVATION_SCALES: tuple[float, ...] = (
    *(5.0,) * 3,  # position, m
    *(2.0,) * 3,  # body velocity, m/s
    *(math.pi,) * 3,  # Euler angles, rad
    *(5.0,) * 3,  # body rates, rad/s
    *(1.0,) * 3,  # position error, m
    *(1.0,) * 3,  # velocity error, m/s
    *(GRAVITY,) * 3,  # reference acceleration, m/s^2
    math.pi,  # yaw error, rad
    float("nan"),  # time remaining: divided by the episode's duration
)
#: bound of the normalized observation's entries
OBSERVATION_CLIP = 10.0
#: names of the action's entries: ``[phi, theta, psi, F_z]`` (rad, rad, rad, N)
ACTION_NAMES: tuple[str, ...] = ("phi", "theta", "psi", "Fz")
#: exit statuses of the runner that end an episode as ``terminated``
TERMINAL = (ExitStatus.CRASH, ExitStatus.FLY_AWAY, ExitStatus.NON_FINITE)


class SpaceKind(enum.Enum):
    """The action and observation spaces of :class:`FlightEnv`."""

    #: float32, action in [-1, 1]^4 about the hover trim, observation scaled to order one
    NORMALIZED = "normalized"
    #: float64, the physical command and the observation in SI units
    PHYSICAL = "physical"


class EpisodeEnd(enum.Enum):
    """Early ends of an episode that the environment adds to the runner's exit statuses."""

    #: true height below ``floor_m`` while the reference is above it
    GROUND = "ground"
    #: more than ``max_error_m`` from the reference
    OUT_OF_BOUNDS = "out-of-bounds"


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the per-step reward (see the module docstring).

    Attributes
    ----------
    position : weight of the true position error ``|p - p_ref|``, 1/m
    velocity : weight of the true world velocity error ``|v - v_ref|``, 1/(m/s)
    action_rate : weight of the squared change of the action, each entry divided by its range
    termination : penalty of an early end in full episodes' worth of steps (``termination * N``),
        at least 1 so that an early end always costs more than any surviving episode earns
    """

    position: float = 1.0
    velocity: float = 0.1
    action_rate: float = 0.1
    termination: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            require(
                isinstance(v, int | float) and math.isfinite(v),
                f"reward.{f.name}",
                "must be a finite number",
            )
        for name in ("position", "velocity", "action_rate"):
            require(getattr(self, name) >= 0, f"reward.{name}", "must be >= 0")
        require(
            self.termination >= 1,
            "reward.termination",
            "must be >= 1 (an early end must cost more than a surviving episode earns)",
        )


@dataclass(frozen=True)
class StartSpread:
    """Random start of each episode about the scenario's start (drawn from the episode seed).

    Attributes
    ----------
    position_m : radius of the ball of start-position offsets, m (uniform in the ball)
    velocity_mps : radius of the ball of start velocities, m/s
    tilt_deg : bound of the start roll and pitch, deg (uniform in [-tilt, tilt])
    """

    position_m: float = 0.0
    velocity_mps: float = 0.0
    tilt_deg: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            require(
                isinstance(v, int | float) and math.isfinite(v) and v >= 0,
                f"start.{f.name}",
                "must be a finite number >= 0",
            )
        require(self.tilt_deg < 45, "start.tilt_deg", "must be below 45 deg")

    @property
    def random(self) -> bool:
        """Whether any spread is set (False: every episode starts at the scenario's start)."""
        return self.position_m > 0 or self.velocity_mps > 0 or self.tilt_deg > 0

    def draw(self, x0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``x0`` (12-state, at rest) with a drawn offset, velocity and tilt."""
        x = np.array(x0, dtype=float)
        x[POS] += _in_ball(rng, self.position_m)
        tilt = math.radians(self.tilt_deg)
        x[6:8] += rng.uniform(-tilt, tilt, 2)
        v_world = _in_ball(rng, self.velocity_mps)
        x[VEL] = rotation_zyx(x[6], x[7], x[8]).T @ v_world  # body velocity
        return x


def _in_ball(rng: np.random.Generator, radius: float) -> np.ndarray:
    d = rng.normal(size=3)
    d /= max(float(np.linalg.norm(d)), 1e-12)
    return d * radius * float(rng.uniform()) ** (1.0 / 3.0)


def hover_scenario(
    height: float = 1.0, duration: float = 10.0, vehicle: str = DEFAULT_VEHICLE
) -> Scenario:
    """Hover at ``(0, 0, height)`` (m) for ``duration`` s with ``vehicle`` in the default world.

    The default of ``aerolearn/Hover-v0``: :class:`~aerolearn.scenarios.FlightConfig`'s defaults
    (the ``flight`` plant profile with the vehicle class's sensing) with ``vehicle``, no
    disturbance, start at the point.
    """
    return Scenario(
        name=f"hover at {height:g} m",
        flight=FlightConfig(vehicle=vehicle),
        reference=Hover(point=(0.0, 0.0, float(height)), duration=float(duration)),
    )


def experiment_scenario(name: str, config: str | Path | None = None) -> Scenario:
    """The scenario that experiment ``name`` flies with its configuration.

    ``config`` is a configuration TOML as ``aerolearn run NAME --config FILE`` reads it (overlaid
    on the experiment's defaults); the experiment must be an aerial one (with a ``scenario``).
    """
    # lazy: the experiments layer (every experiment, the report writer, matplotlib) is loaded only
    # for this lookup, not by every environment (e.g. each worker of a vectorised PPO run)
    from aerolearn.experiments.catalog import get
    from aerolearn.experiments.run import resolve_config

    exp = get(name)
    make = getattr(exp, "scenario", None)
    require(callable(make), "experiment", f"{name!r} flies no scenario (not an aerial experiment)")
    assert make is not None  # callable, as required above
    return make(resolve_config(name, config))


def as_scenario(spec: Scenario | str | Path | Mapping[str, Any]) -> Scenario:
    """A scenario from a :class:`Scenario`, a TOML path, a shipped name, or a parsed TOML table."""
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, Mapping):
        return scenario_from_mapping(spec)
    if isinstance(spec, str | Path):
        return resolve(spec)
    raise ConfigError(
        f"scenario: expected a Scenario, a TOML path, a shipped name or a table, got {spec!r}"
    )


def with_vehicle(scenario: Scenario, vehicle: str | Path | None) -> Scenario:
    """``scenario`` flown by ``vehicle`` (a shipped name or a vehicle TOML; None: its own).

    The scenario's mass override belongs to its own vehicle and is dropped with it.
    """
    if vehicle is None or str(vehicle) == scenario.flight.vehicle:
        return scenario
    flight = dataclasses.replace(scenario.flight, vehicle=str(vehicle), mass=None)
    return dataclasses.replace(scenario, flight=flight)
