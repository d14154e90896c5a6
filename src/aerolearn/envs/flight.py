"""A Gymnasium environment around aerolearn's seeded multi-rate flight (:mod:`aerolearn.sim.runner`).

An agent takes the place of the controller: at every controller event (``control_rate_hz``, default
50 Hz) it sees the measured state and the reference, and answers with the high-level command
``[phi, theta, psi, F_z]`` (rad, rad, rad, N) that the runner's low-level attitude loop (500 Hz)
turns into rotor commands. Plant, disturbances, sensors and exit checks are those of
:func:`aerolearn.sim.runner.simulate`: the environment steps the runner's own flight loop
(:meth:`aerolearn.sim.runner._Flight.events`), so an episode flown with a controller's commands is
the flight ``simulate`` gives for that controller, scenario and seed.

Observation (22 float64 entries, world frame z up)::

    [0:3]   x, y, z              measured position, m
    [3:6]   u, v, w              measured body velocity, m/s
    [6:9]   phi, theta, psi      measured ZYX Euler angles, rad
    [9:12]  p, q, r              measured body rates, rad/s
    [12:15] p_ref - p            position error (reference minus measured), m
    [15:18] v_ref - v            velocity error in the world frame (v = R_EB [u, v, w]), m/s
    [18:21] a_ref                reference acceleration (feed-forward), m/s^2
    [21]    psi_ref - psi        yaw error wrapped to [-pi, pi), rad

Reward per step (true state, not the measurement; weights in :class:`RewardConfig`)::

    r = alive - w_p |p - p_ref| - w_v |v - v_ref| - w_da |(a - a_prev) / (high - low)|^2
        - termination  (only on the step that crashes, flies away or goes non-finite)
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from aerolearn.config import from_mapping, require
from aerolearn.errors import ConfigError
from aerolearn.models.dynamics import STATE_NAMES, rotation_zyx
from aerolearn.models.params import VehicleParams
from aerolearn.references import Hover
from aerolearn.references.base import RefSample
from aerolearn.scenarios import FlightConfig, Scenario, resolve, scenario_from_mapping
from aerolearn.sim.interfaces import CommandKind, ControlOutput
from aerolearn.sim.log import Log
from aerolearn.sim.runner import (
    ControllerEvent,
    ExitStatus,
    FeasibilityWarning,
    _meta,
    max_total_thrust,
    reference_feasibility,
    start_flight,
    tracking_figures,
    tracking_status,
)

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
)
#: names of the action's entries: ``[phi, theta, psi, F_z]`` (rad, rad, rad, N)
ACTION_NAMES: tuple[str, ...] = ("phi", "theta", "psi", "Fz")
#: exit statuses that end an episode as ``terminated``
TERMINAL = (ExitStatus.CRASH, ExitStatus.FLY_AWAY, ExitStatus.NON_FINITE)


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the per-step reward (see the module docstring).

    Attributes
    ----------
    alive : bonus of every step, 1 (a perfect hover earns ``alive`` per step)
    position : weight of the true position error ``|p - p_ref|``, 1/m
    velocity : weight of the true world velocity error ``|v - v_ref|``, 1/(m/s)
    action_rate : weight of the squared change of the action, each entry divided by its range
    termination : penalty of the step that crashes, flies away or goes non-finite, 1
    """

    alive: float = 1.0
    position: float = 1.0
    velocity: float = 0.1
    action_rate: float = 0.1
    termination: float = 100.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            require(
                isinstance(v, int | float) and math.isfinite(v),
                f"reward.{f.name}",
                "must be a finite number",
            )
        for f in ("position", "velocity", "action_rate", "termination"):
            require(getattr(self, f) >= 0, f"reward.{f}", "must be >= 0")


def hover_scenario(height: float = 1.0, duration: float = 10.0) -> Scenario:
    """Hover at ``(0, 0, height)`` (m) for ``duration`` s with the default vehicle and sensors.

    The default of ``aerolearn/Hover-v0``: :class:`~aerolearn.scenarios.FlightConfig`'s defaults
    (the 3D-printed tricopter, the default measurement noise), no disturbance, start at the point.
    """
    return Scenario(
        name=f"hover at {height:g} m",
        flight=FlightConfig(),
        reference=Hover(point=(0.0, 0.0, float(height)), duration=float(duration)),
    )


def experiment_scenario(name: str, config: str | Path | None = None) -> Scenario:
    """The scenario that experiment ``name`` flies with its configuration.

    ``config`` is a configuration TOML as ``aerolearn run NAME --config FILE`` reads it (overlaid
    on the experiment's defaults); the experiment must be an aerial one (with a ``scenario``).
    """
    from aerolearn.experiments.base import get
    from aerolearn.experiments.report import resolve_config

    exp = get(name)
    make = getattr(exp, "scenario", None)
    require(callable(make), "experiment", f"{name!r} flies no scenario (not an aerial experiment)")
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


class _Agent:
    """The controller slot of the flight: gives the rate; the commands come from ``step``."""

    name = "agent"

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz

    def reset(self) -> None:
        """Nothing to forget."""

    def step(self, *args: Any) -> ControlOutput:  # pragma: no cover - never called
        raise RuntimeError("the environment's agent answers through FlightEnv.step")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class FlightEnv(gym.Env):
    """One scenario of aerolearn's simulator behind the Gymnasium API (see the module docstring).

    Parameters
    ----------
    scenario : a :class:`~aerolearn.scenarios.Scenario`, a scenario TOML path, a shipped scenario
        name (:func:`aerolearn.scenarios.shipped_scenarios`) or a parsed scenario table; None: hover
        at 1 m (:func:`hover_scenario`). The vehicle, sensors, disturbances, reference, start and
        duration are the scenario's.
    experiment, config : instead of ``scenario``, the scenario of an aerial experiment (e.g.
        ``"nmhe/payload-drop"``) with an optional configuration TOML (:func:`experiment_scenario`)
    duration : episode length override, s (None: the scenario's flight time)
    control_rate_hz : rate of the agent's decisions, Hz (rounded to whole low-level ticks)
    max_tilt_deg : bound of the roll and pitch commands, deg (the action space's tilt limit)
    reward : :class:`RewardConfig` or a table of its fields
    render_mode : None or ``"rgb_array"`` (a top view: reference, path flown, vehicle)

    Notes
    -----
    The action space is ``[-tilt, tilt] x [-tilt, tilt] x [-pi, pi] x [0, F_max]`` with
    ``F_max`` the rotors' maximum total thrust (:func:`aerolearn.sim.runner.max_total_thrust`);
    actions outside it are clipped. An episode terminates on the runner's exit statuses crash
    (tilt beyond ``max_tilt_deg`` of the runner, 80 deg, or ground impact faster than 2.5 m/s),
    fly-away (more than 8 m from the reference) and non-finite state; it is truncated at the end
    of the scenario. ``info["exit_status"]`` is the runner's status; at the end of a truncated
    episode it is ``"ok"`` or ``"diverged"`` from the runner's tracking thresholds.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        scenario: Scenario | str | Path | Mapping[str, Any] | None = None,
        *,
        experiment: str | None = None,
        config: str | Path | None = None,
        duration: float | None = None,
        control_rate_hz: float = 50.0,
        max_tilt_deg: float = 35.0,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
    ):
        if experiment is not None:
            sc = experiment_scenario(experiment, config)
        else:
            require(config is None, "config", "is an experiment's configuration: name experiment=")
            sc = hover_scenario() if scenario is None else as_scenario(scenario)
        require(
            render_mode is None or render_mode in self.metadata["render_modes"],
            "render_mode",
            f"must be None or one of {self.metadata['render_modes']}",
        )
        runner_config = sc.flight.runner_config()
        ll_rate = 1.0 / runner_config.plant.tick
        require(
            isinstance(control_rate_hz, int | float) and 0 < control_rate_hz <= ll_rate,
            "control_rate_hz",
            f"must be a rate in (0, {ll_rate:g}] Hz (the low-level loop's rate)",
        )
        require(0 < max_tilt_deg < 90, "max_tilt_deg", "must be in (0, 90) deg")
        if duration is not None:
            require(math.isfinite(duration) and duration > 0, "duration", "must be positive (s)")
        if isinstance(reward, Mapping):
            reward = from_mapping(RewardConfig, reward, where="reward")
        self.scenario = sc
        self.reward_config = reward or RewardConfig()
        self.render_mode = render_mode
        self.vehicle: VehicleParams = sc.flight.load_vehicle()
        self.runner_config = runner_config
        self.duration = float(duration if duration is not None else sc.flight_time)
        # the disturbances keep their per-run realisation: this environment's own copies
        self._disturbances = copy.deepcopy(tuple(sc.disturbances))
        self._agent = _Agent(float(control_rate_hz))
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.dt}
        feas, problems = reference_feasibility(
            self.vehicle, sc.reference, self.duration, self.runner_config
        )
        self.feasibility = {**feas, "problems": problems}
        if problems:
            warnings.warn(
                f"reference infeasible for {self.vehicle.name}: " + "; ".join(problems),
                FeasibilityWarning,
                stacklevel=2,
            )
        tilt = math.radians(max_tilt_deg)
        self.action_space = spaces.Box(
            low=np.array([-tilt, -tilt, -math.pi, 0.0]),
            high=np.array([tilt, tilt, math.pi, max_total_thrust(self.vehicle)]),
            dtype=np.float64,
        )
        n = len(OBSERVATION_NAMES)
        self.observation_space = spaces.Box(
            low=np.full(n, -np.inf), high=np.full(n, np.inf), dtype=np.float64
        )
        self._range = self.action_space.high - self.action_space.low
        self._flight: Any = None
        self._loop: Any = None
        self._event: ControllerEvent | None = None
        self._obs = np.zeros(n)
        self._prev_action = np.zeros(4)
        self.episode_seed: int | None = None
        self._done = True
        self._ref_xy: np.ndarray | None = None

    # ---------------------------------------------------------------------- API
    @property
    def dt(self) -> float:
        """Time between two agent decisions, s (whole low-level ticks)."""
        tick = self.runner_config.plant.tick
        return round(1.0 / (self._agent.rate_hz * tick)) * tick

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode at the scenario's start, at rest.

        ``seed`` seeds the episode: its sensor noise and disturbance realisations are those of
        :func:`aerolearn.sim.runner.simulate` with ``seed=seed``. Without a seed the episode seed
        is drawn from the environment's generator (itself seeded by the last ``reset(seed=...)``),
        so a seeded reset followed by unseeded ones repeats its sequence of episodes. ``options``
        is accepted and not used.
        """
        super().reset(seed=seed)
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        self.episode_seed = ep_seed
        sc = self.scenario
        self._flight = start_flight(
            self.vehicle,
            self._agent,
            sc.reference,
            self.duration,
            x0=sc.initial_state(),
            disturbances=self._disturbances,
            config=self.runner_config,
            seed=ep_seed,
        )
        self._loop = self._flight.events()
        ev = next(self._loop, None)
        if ev is None:  # the start itself is an exit (e.g. a start far from the reference)
            raise ConfigError(
                f"scenario {sc.name!r}: the flight ends at t = 0 ({self._flight.status.value})"
            )
        self._event = ev
        self._done = False
        self._prev_action = np.array([0.0, 0.0, float(ev.ref.yaw[0]), self.vehicle.hover_thrust])
        self._obs = self._observation(ev.measurement, ev.ref)
        return self._obs.copy(), self._info(ExitStatus.OK, ev.t)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` = ``[phi, theta, psi, F_z]`` (rad, rad, rad, N) for one period ``dt``."""
        if self._done or self._loop is None:
            raise RuntimeError("step() called before reset() or after the episode ended")
        a = np.clip(
            np.asarray(action, dtype=np.float64).reshape(4),
            self.action_space.low,
            self.action_space.high,
        )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        rc = self.reward_config
        da = (a - self._prev_action) / self._range
        self._prev_action = a
        out = ControlOutput(a.copy(), CommandKind.ATTITUDE_THRUST, {})
        flight = self._flight
        try:
            ev = self._loop.send(out)
        except StopIteration:
            ev = None
        terminated = truncated = False
        if ev is not None:
            self._event = ev
            self._obs = self._observation(ev.measurement, ev.ref)
            truncated = ev.k >= flight.sch.n_ticks
            status, t = ExitStatus.OK, ev.t
            if truncated:  # log the last row (its command, never applied, repeats the action)
                with contextlib.suppress(StopIteration):
                    self._loop.send(ControlOutput(a.copy(), CommandKind.ATTITUDE_THRUST, {}))
                status = flight.status
            x, ref = flight.z[0:12], ev.ref
        else:
            status, t = flight.status, flight.exit_time
            terminated = status in TERMINAL
            truncated = not terminated
            x = flight.z[0:12]
            ref = flight.reference.evaluate(flight.exit_time)
            if np.all(np.isfinite(x)):
                meas = flight.sensor.measure(flight.exit_time, x.copy())
                if np.all(np.isfinite(meas)):
                    self._obs = self._observation(meas, ref)
        ep, ev_err = self._errors(x, ref)
        if not (math.isfinite(ep) and math.isfinite(ev_err)):  # non-finite state
            ep, ev_err = self.runner_config.fly_away_m, 0.0
        reward = (
            rc.alive - rc.position * ep - rc.velocity * ev_err - rc.action_rate * float(da @ da)
        )
        if terminated:
            reward -= rc.termination
        if terminated or truncated:
            self._done = True
            if not terminated:
                status = tracking_status(self._tracking(), self.runner_config)
        return self._obs.copy(), float(reward), terminated, truncated, self._info(status, t)

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: a top view (x right, y up) of the reference, the path flown and the
        vehicle, as an (H, W, 3) uint8 array; None without a render mode."""
        if self.render_mode is None:
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(3.2, 3.2), dpi=80)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        ref = self._reference_xy()
        ax.plot(ref[:, 0], ref[:, 1], color="0.6", lw=1, label="reference")
        if self._flight is not None:
            rec = self._flight.rec
            path = rec.rows["state"][: rec.n, 0:2]
            ax.plot(path[:, 0], path[:, 1], color="C0", lw=1.2, label="flown")
            x = self._flight.z[0:3]
            if np.all(np.isfinite(x)):
                ax.plot([x[0]], [x[1]], "o", color="C3", ms=5)
        t = self._event.t if self._event is not None else 0.0
        ax.set_title(f"{self.scenario.name[:36]}\nt = {t:.2f} s", fontsize=7)
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("y (m)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_aspect("equal", adjustable="datalim")
        fig.tight_layout()
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        """End the current episode (idempotent)."""
        if self._loop is not None:
            self._loop.close()
        self._loop = None
        self._done = True

    # ---------------------------------------------------------------------- helpers
    def flight_log(self) -> Log:
        """The episode so far as an aerolearn :class:`~aerolearn.sim.log.Log` (one row per step:
        true and measured state, reference, command), for :mod:`aerolearn.experiments` metrics and
        plots; ``meta`` as :func:`~aerolearn.sim.runner.simulate` writes it."""
        if self._flight is None:
            raise RuntimeError("no episode yet: call reset()")
        f = self._flight
        meta = _meta(
            self.vehicle,
            self._agent,
            None,
            f,
            self.runner_config,
            int(self.episode_seed or 0),
            self.duration,
            (self.action_space.low, self.action_space.high),
            None,
            {"scenario": self.scenario.name, "source": "aerolearn.envs"},
        )
        meta["tracking"] = self._tracking()
        meta["feasibility"] = dict(self.feasibility)
        return f.rec.to_log(meta)

    def _observation(self, meas: np.ndarray, ref: RefSample) -> np.ndarray:
        obs = np.empty(len(OBSERVATION_NAMES))
        obs[0:12] = meas
        obs[12:15] = ref.pos[0] - meas[0:3]
        v_world = rotation_zyx(meas[6], meas[7], meas[8]) @ meas[3:6]
        obs[15:18] = ref.vel[0] - v_world
        obs[18:21] = ref.acc[0]
        obs[21] = _wrap(float(ref.yaw[0]) - float(meas[8]))
        return obs

    @staticmethod
    def _errors(x: np.ndarray, ref: RefSample) -> tuple[float, float]:
        """True position error (m) and world velocity error (m/s)."""
        ep = float(np.linalg.norm(x[0:3] - ref.pos[0]))
        v = rotation_zyx(x[6], x[7], x[8]) @ x[3:6]
        return ep, float(np.linalg.norm(v - ref.vel[0]))

    def _tracking(self) -> dict[str, float]:
        """The runner's tracking figures of the episode so far (m)."""
        rec = self._flight.rec
        return tracking_figures(rec.rows["state"][: rec.n, 0:3], rec.rows["ref_pos"][: rec.n])

    def _info(self, status: ExitStatus, t: float) -> dict[str, Any]:
        f = self._flight
        x = f.z[0:12]
        return {
            "t": float(t),
            "exit_status": status.value,
            "episode_seed": int(self.episode_seed or 0),
            "state": np.array(x, dtype=float),
            "mass": float(f.effects.eff.mass),
        }

    def _reference_xy(self) -> np.ndarray:
        if self._ref_xy is None:
            ts = np.linspace(0.0, self.duration, 400)
            self._ref_xy = np.asarray(self.scenario.reference.evaluate(ts).pos)[:, 0:2]
        return self._ref_xy
