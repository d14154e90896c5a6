"""A Gymnasium environment around aerolearn's seeded multi-rate flight (:mod:`aerolearn.sim.runner`).

An agent takes the place of the controller: at every controller event (``control_rate_hz``, default
50 Hz) it sees the measured state and the reference, and answers with the high-level command
``[phi, theta, psi, F_z]`` (rad, rad, rad, N) that the runner's low-level attitude loop (500 Hz)
turns into rotor commands. Plant, disturbances, sensors and exit checks are those of
:func:`aerolearn.sim.runner.simulate`: the environment steps the runner's own flight loop
(:meth:`aerolearn.sim.loop.Flight.events`), so an episode flown with a controller's commands is
the flight ``simulate`` gives for that controller, scenario and seed.

Vehicle
    :data:`~aerolearn.envs.episode.DEFAULT_VEHICLE` (the shipped ``quad-micro``, a 0.89 kg quadrotor) in every scenario, so
    that a policy carries across the environments; ``vehicle=`` names another (a shipped name or a
    vehicle TOML), ``vehicle=None`` flies the scenario's own vehicle.

Action (``spaces="normalized"``, the default: float32 in [-1, 1]^4, centred on the hover trim)::

    phi   = phi_trim   + a[0] * tilt              tilt = max_tilt_deg, rad
    theta = theta_trim + a[1] * tilt
    psi   = psi_ref(t) + a[2] * yaw_range         yaw_range = max_yaw_offset_deg, rad
    F_z   = m g        + a[3] * dF                dF = min(m g, F_max - m g), N

``a = 0`` is the vehicle's open-loop hover trim (:func:`aerolearn.models.hover_trim`); ``dF`` is
the thrust authority about hover that the rotors deliver both ways (``F_max`` =
:attr:`~aerolearn.models.params.VehicleParams.max_thrust`). With ``spaces="physical"`` the action
is the command itself, float64 in ``[-tilt, tilt] x [-tilt, tilt] x [-pi, pi] x [0, F_max]``.
Actions outside the box are clipped. :meth:`FlightEnv.command_of` and :meth:`FlightEnv.action_of`
convert between the two.

Observation (23 entries, world frame z up; :data:`~aerolearn.envs.episode.OBSERVATION_NAMES`, :data:`~aerolearn.envs.episode.OBSERVATION_SCALES`)::

    [0:3]   x, y, z              measured position, m
    [3:6]   u, v, w              measured body velocity, m/s
    [6:9]   phi, theta, psi      measured ZYX Euler angles, rad
    [9:12]  p, q, r              measured body rates, rad/s
    [12:15] p_ref - p            position error (reference minus measured), m
    [15:18] v_ref - v            velocity error in the world frame (v = R_EB [u, v, w]), m/s
    [18:21] a_ref                reference acceleration (feed-forward), m/s^2
    [21]    psi_ref - psi        yaw error wrapped to [-pi, pi), rad
    [22]    time remaining       duration - t, s

``"physical"`` gives these values (float64, unbounded but the time). ``"normalized"`` divides each
by its :data:`~aerolearn.envs.episode.OBSERVATION_SCALES` entry (the time by the episode's duration, so it runs from 1 to
0) and clips to ``[-10, 10]`` (float32): order one in flight.

Reward per step (true state, not the measurement; weights in :class:`~aerolearn.envs.episode.RewardConfig`)::

    r = exp(-(w_p |p - p_ref| + w_v |v - v_ref| + w_da |da|^2))      in (0, 1]
    r = -termination * N                                  on the step that ends the episode early

with ``da`` the change of the action, each entry divided by its range, and ``N`` the number of
steps of a full episode (:attr:`FlightEnv.n_steps`). An episode ends early (``terminated``) on the
ground (true height below ``floor_m`` while the reference is above it), out of bounds (more than
``max_error_m`` from the reference), and on the runner's crash, fly-away and non-finite exits.
A surviving episode earns between 0 and ``N``; one that ends early earns less than
``k - termination N < 0`` after ``k < N`` steps: neither landing nor flying away pays.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces as gym_spaces

from aerolearn.config import as_enum, from_mapping, require
from aerolearn.envs.episode import (
    DEFAULT_VEHICLE,
    OBSERVATION_CLIP,
    OBSERVATION_NAMES,
    OBSERVATION_SCALES,
    POLICY_LATENCY_S,
    TERMINAL,
    EpisodeEnd,
    RewardConfig,
    SpaceKind,
    StartSpread,
    as_scenario,
    experiment_scenario,
    hover_scenario,
    with_vehicle,
)
from aerolearn.errors import ConfigError
from aerolearn.interfaces import CommandKind, ControlOutput, RefSample
from aerolearn.log import Log
from aerolearn.models.dynamics import body_to_world_velocity
from aerolearn.models.layout import POS, STATE
from aerolearn.models.params import VehicleParams
from aerolearn.models.trim import hover_trim
from aerolearn.scenarios import Scenario
from aerolearn.sim.loop import ControllerEvent
from aerolearn.sim.outcome import ExitStatus, tracking_figures
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import (
    FeasibilityWarning,
    _meta,
    reference_feasibility,
    start_flight,
    tracking_status,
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
        at 1 m (:func:`hover_scenario`). The sensors, disturbances, reference, start and duration
        are the scenario's.
    experiment, config : instead of ``scenario``, the scenario of an aerial experiment (e.g.
        ``"nmhe/payload-drop"``) with an optional configuration TOML (:func:`experiment_scenario`)
    vehicle : the vehicle flown, a shipped name or a vehicle TOML path (default
        :data:`DEFAULT_VEHICLE`); None: the scenario's own vehicle
    spaces : :class:`SpaceKind` (or its value): ``"normalized"`` (default) or ``"physical"``
    profile : the simulated world, :class:`~aerolearn.sim.profile.PlantProfile` or its value
        (``"flight"``: the mismatches of a real flight; ``"ideal"``: the plant the controllers
        model); None: the scenario's (``flight`` unless it says otherwise)
    duration : episode length override, s (None: the scenario's flight time)
    control_rate_hz : rate of the agent's decisions, Hz (rounded to whole low-level ticks)
    max_tilt_deg : bound of the roll and pitch commands about the trim, deg
    max_yaw_offset_deg : bound of the normalized yaw command about the reference's yaw, deg
    max_error_m : distance from the reference beyond which the episode ends out of bounds, m
    floor_m : true height below which the episode ends on the ground (while the reference is
        above it), m
    start : :class:`StartSpread` (or a table of its fields): the random start about the
        scenario's start; None: no spread
    reward : :class:`RewardConfig` or a table of its fields
    action_latency_s : the agent's computation time, s: an action answering the measurement of
        tick ``k`` applies at tick ``k + ceil(latency / tick)`` (plus the world's actuator delay),
        as a controller's command does in :func:`~aerolearn.sim.runner.simulate` (default
        :data:`POLICY_LATENCY_S`, a small MLP policy's inference; 0: the action applies at once)
    render_mode : None or ``"rgb_array"`` (a top view: reference, path flown, vehicle)

    Notes
    -----
    An episode is truncated at the end of the scenario (``info["exit_status"]`` is then the
    runner's tracking verdict, ``"ok"`` or ``"diverged"``) and terminated early as the module
    docstring says (``info["exit_status"]``: ``"ground"``, ``"out-of-bounds"``, or the runner's
    ``"crash"``, ``"fly-away"``, ``"non-finite"``). The registered IDs give ``max_episode_steps``
    for their default duration; pass ``max_episode_steps=`` to ``gym.make`` with a longer one.
    """

    # gymnasium's Env declares metadata an instance attribute (so no ClassVar); each instance
    # replaces it in __init__, the class's dict is never mutated
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012
    #: both spaces are boxes (set in ``__init__``)
    action_space: gym_spaces.Box
    observation_space: gym_spaces.Box

    def __init__(
        self,
        scenario: Scenario | str | Path | Mapping[str, Any] | None = None,
        *,
        experiment: str | None = None,
        config: str | Path | None = None,
        vehicle: str | Path | None = DEFAULT_VEHICLE,
        spaces: SpaceKind | str = SpaceKind.NORMALIZED,
        profile: PlantProfile | str | None = None,
        duration: float | None = None,
        control_rate_hz: float = 50.0,
        max_tilt_deg: float = 35.0,
        max_yaw_offset_deg: float = 30.0,
        max_error_m: float = 2.0,
        floor_m: float = 0.1,
        start: StartSpread | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        action_latency_s: float = POLICY_LATENCY_S,
        render_mode: str | None = None,
    ):
        if experiment is not None:
            sc = experiment_scenario(experiment, config)
        else:
            require(config is None, "config", "is an experiment's configuration: name experiment=")
            sc = hover_scenario() if scenario is None else as_scenario(scenario)
        sc = with_vehicle(sc, vehicle)
        if profile is not None:
            prof = as_enum(PlantProfile, profile, "profile")
            sc = dataclasses.replace(sc, flight=dataclasses.replace(sc.flight, profile=prof))
        self.spaces = as_enum(SpaceKind, spaces, "spaces")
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
        require(0 < max_yaw_offset_deg <= 180, "max_yaw_offset_deg", "must be in (0, 180] deg")
        require(
            math.isfinite(max_error_m) and max_error_m > 0, "max_error_m", "must be positive (m)"
        )
        require(math.isfinite(floor_m), "floor_m", "must be a finite height (m)")
        require(
            isinstance(action_latency_s, int | float)
            and math.isfinite(action_latency_s)
            and 0 <= action_latency_s < 1.0 / control_rate_hz,
            "action_latency_s",
            f"must be a time in [0, {1.0 / control_rate_hz:g}) s (below one decision period)",
        )
        if duration is not None:
            require(math.isfinite(duration) and duration > 0, "duration", "must be positive (s)")
        if isinstance(reward, Mapping):
            reward = from_mapping(RewardConfig, reward, where="reward")
        if isinstance(start, Mapping):
            start = from_mapping(StartSpread, start, where="start")
        self.scenario = sc
        self.reward_config = reward or RewardConfig()
        self.start = start or StartSpread()
        self.render_mode = render_mode
        self.vehicle: VehicleParams = sc.flight.load_vehicle()
        #: the plant profile the episodes fly in (``flight`` unless the scenario says ``ideal``)
        self.world = sc.flight.resolve_world(self.vehicle)
        self.runner_config = sc.flight.runner_config(world=self.world)
        self.duration = float(duration if duration is not None else sc.flight_time)
        self.max_error_m = float(max_error_m)
        self.floor_m = float(floor_m)
        #: the agent's computation time, s (see ``action_latency_s``)
        self.action_latency_s = float(action_latency_s)
        # the disturbances keep their per-run realisation: this environment's own copies
        self._disturbances = copy.deepcopy((*sc.disturbances, *self.world.disturbances))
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
        trim = hover_trim(self.vehicle)
        f_hover, f_max = self.vehicle.hover_thrust, self.vehicle.max_thrust
        #: the command of ``a = 0`` without the reference's yaw, and the half-range of each entry
        self.trim = np.array([trim.phi, trim.theta, 0.0, f_hover])
        self.authority = np.array(
            [tilt, tilt, math.radians(max_yaw_offset_deg), min(f_hover, f_max - f_hover)]
        )
        self.command_low = np.array([-tilt, -tilt, -math.pi, 0.0])
        self.command_high = np.array([tilt, tilt, math.pi, f_max])
        n = len(OBSERVATION_NAMES)
        if self.spaces is SpaceKind.NORMALIZED:
            self.action_space = gym_spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
            self.observation_space = gym_spaces.Box(
                -OBSERVATION_CLIP, OBSERVATION_CLIP, shape=(n,), dtype=np.float32
            )
        else:
            self.action_space = gym_spaces.Box(
                low=self.command_low, high=self.command_high, dtype=np.float64
            )
            low = np.full(n, -np.inf)
            high = np.full(n, np.inf)
            low[-1], high[-1] = 0.0, self.duration
            self.observation_space = gym_spaces.Box(low=low, high=high, dtype=np.float64)
        self._scales = np.array(OBSERVATION_SCALES)
        self._scales[-1] = self.duration
        self._range = (self.action_space.high - self.action_space.low).astype(float)
        self._flight: Any = None
        self._loop: Any = None
        self._event: ControllerEvent | None = None
        self._obs = np.zeros(n, dtype=self.observation_space.dtype)
        self._meas = np.zeros(12)
        self._prev_action = np.zeros(4)
        self._command = self.trim.copy()
        self.episode_seed: int | None = None
        self._done = True
        self._end: str | None = None
        self._ref_xy: np.ndarray | None = None

    # ---------------------------------------------------------------------- API
    @property
    def dt(self) -> float:
        """Time between two agent decisions, s (whole low-level ticks)."""
        tick = self.runner_config.plant.tick
        return round(1.0 / (self._agent.rate_hz * tick)) * tick

    @property
    def n_steps(self) -> int:
        """Steps of a full episode (``duration / dt``, rounded up)."""
        return max(1, math.ceil(self.duration / self.dt - 1e-9))

    def command_of(self, action: Any, t: float | None = None) -> np.ndarray:
        """The command ``[phi, theta, psi, F_z]`` (rad, rad, rad, N) of ``action`` at time ``t``
        (s; default: now), clipped to the action box (see the module docstring)."""
        a = np.asarray(action, dtype=np.float64).reshape(4)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {action!r}")
        if self.spaces is SpaceKind.PHYSICAL:
            return np.clip(a, self.command_low, self.command_high)
        cmd = self.trim + np.clip(a, -1.0, 1.0) * self.authority
        cmd[2] = _wrap(cmd[2] + self._ref_yaw(t))
        return cmd

    def action_of(self, command: Any, t: float | None = None) -> np.ndarray:
        """The action (of this environment's spaces, clipped to its box) that gives ``command``
        ``[phi, theta, psi, F_z]`` (rad, rad, rad, N) at time ``t`` (s; default: now)."""
        c = np.asarray(command, dtype=np.float64).reshape(4)
        if self.spaces is SpaceKind.PHYSICAL:
            return np.clip(c, self.command_low, self.command_high)
        d = c - self.trim
        d[2] = _wrap(c[2] - self._ref_yaw(t))
        return np.clip(d / self.authority, -1.0, 1.0).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode at the scenario's start (with the :class:`StartSpread`'s draw).

        ``seed`` seeds the episode: its sensor noise and disturbance realisations are those of
        :func:`aerolearn.sim.runner.simulate` with ``seed=seed``, and the start spread is drawn
        from it. Without a seed the episode seed is drawn from the environment's generator (itself
        seeded by the last ``reset(seed=...)``), so a seeded reset followed by unseeded ones
        repeats its sequence of episodes. ``options`` is accepted and not used.
        """
        super().reset(seed=seed)
        ep_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        self.episode_seed = ep_seed
        sc = self.scenario
        x0 = sc.initial_state()
        if self.start.random:
            x0 = self.start.draw(x0, np.random.default_rng([ep_seed, 0x57A27]))
        self._flight = start_flight(
            self.vehicle,
            self._agent,
            sc.reference,
            self.duration,
            x0=x0,
            disturbances=self._disturbances,
            config=self.runner_config,
            seed=ep_seed,
            compute_latency_s=self.action_latency_s,
        )
        self._loop = self._flight.events()
        ev = next(self._loop, None)
        if ev is None:  # the start itself is an exit (e.g. a start far from the reference)
            raise ConfigError(
                f"scenario {sc.name!r}: the flight ends at t = 0 ({self._flight.status.value})"
            )
        self._event = ev
        self._done = False
        self._end = None
        self._command = self.trim.copy()
        self._command[2] = float(ev.ref.yaw[0])
        self._prev_action = self.action_of(self._command).astype(float)
        self._set_observation(ev.measurement, ev.ref, ev.t)
        return self._obs.copy(), self._info(ExitStatus.OK.value, ev.t)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` (see the module docstring) for one period ``dt``."""
        if self._done or self._loop is None:
            raise RuntimeError("step() called before reset() or after the episode ended")
        cmd = self.command_of(action)  # checks the action is finite
        a = np.clip(
            np.asarray(action, dtype=np.float64).reshape(4),
            self.action_space.low,
            self.action_space.high,
        )
        rc = self.reward_config
        da = (a - self._prev_action) / self._range
        self._prev_action = a
        self._command = cmd
        out = ControlOutput(cmd.copy(), CommandKind.ATTITUDE_THRUST, {})
        flight = self._flight
        try:
            ev = self._loop.send(out)
        except StopIteration:
            ev = None
        terminated = truncated = False
        end: str | None = None
        if ev is not None:
            self._event = ev
            self._set_observation(ev.measurement, ev.ref, ev.t)
            t, x, ref = ev.t, flight.z[STATE], ev.ref
            end = self._early_end(x, ref)
            truncated = end is None and ev.k >= flight.sch.n_ticks
            if truncated:  # log the last row (its command, never applied, repeats the action)
                with contextlib.suppress(StopIteration):
                    self._loop.send(ControlOutput(cmd.copy(), CommandKind.ATTITUDE_THRUST, {}))
        else:
            status, t = flight.status, flight.exit_time
            x = flight.z[STATE]
            ref = flight.reference.evaluate(flight.exit_time)
            if np.all(np.isfinite(x)):
                meas = flight.sensor.measure(flight.exit_time, x.copy())
                if np.all(np.isfinite(meas)):
                    self._set_observation(meas, ref, t)
            if status in TERMINAL:
                end = status.value
            else:
                end = self._early_end(x, ref)
                truncated = end is None
        terminated = end is not None
        ep, ev_err = self._errors(x, ref)
        if not (math.isfinite(ep) and math.isfinite(ev_err)):  # non-finite state
            ep, ev_err = self.max_error_m, 0.0
        if terminated:
            reward = -rc.termination * self.n_steps
        else:
            reward = math.exp(
                -(rc.position * ep + rc.velocity * ev_err + rc.action_rate * float(da @ da))
            )
        status_value = ExitStatus.OK.value
        if terminated or truncated:
            self._done = True
            if terminated:
                status_value = self._end = str(end)
                if self._loop is not None:
                    self._loop.close()
            else:
                status_value = tracking_status(self._tracking(), self.runner_config).value
        return self._obs.copy(), float(reward), terminated, truncated, self._info(status_value, t)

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
            x = self._flight.z[POS]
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
        """The episode so far as an aerolearn :class:`~aerolearn.log.Log` (one row per step:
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
            (self.command_low.tolist(), self.command_high.tolist()),
            None,
            {"scenario": self.scenario.name, "source": "aerolearn.envs"},
        )
        meta["tracking"] = self._tracking()
        if self._end is not None:  # the environment's own early end (ground, out of bounds)
            meta["exit_status"] = self._end
        meta["feasibility"] = dict(self.feasibility)
        return f.rec.to_log(meta)

    def _ref_yaw(self, t: float | None) -> float:
        if t is None:
            ev = self._event
            return float(ev.ref.yaw[0]) if ev is not None else 0.0
        return float(self.scenario.reference.evaluate(t).yaw[0])

    def _early_end(self, x: np.ndarray, ref: RefSample) -> str | None:
        """The environment's own early end at true state ``x``, or None."""
        if not np.all(np.isfinite(x)):
            return ExitStatus.NON_FINITE.value
        if x[2] < self.floor_m < float(ref.pos[0][2]):
            return EpisodeEnd.GROUND.value
        if float(np.linalg.norm(x[POS] - ref.pos[0])) > self.max_error_m:
            return EpisodeEnd.OUT_OF_BOUNDS.value
        return None

    def _set_observation(self, meas: np.ndarray, ref: RefSample, t: float) -> None:
        self._meas = np.array(meas, dtype=float)
        obs = np.empty(len(OBSERVATION_NAMES))
        obs[STATE] = meas
        obs[12:15] = ref.pos[0] - meas[POS]
        v_world = body_to_world_velocity(meas)
        obs[15:18] = ref.vel[0] - v_world
        obs[18:21] = ref.acc[0]
        obs[21] = _wrap(float(ref.yaw[0]) - float(meas[8]))
        obs[22] = max(self.duration - float(t), 0.0)
        if self.spaces is SpaceKind.NORMALIZED:
            obs = np.clip(obs / self._scales, -OBSERVATION_CLIP, OBSERVATION_CLIP)
        self._obs = obs.astype(self.observation_space.dtype)

    @staticmethod
    def _errors(x: np.ndarray, ref: RefSample) -> tuple[float, float]:
        """True position error (m) and world velocity error (m/s)."""
        ep = float(np.linalg.norm(x[POS] - ref.pos[0]))
        v = body_to_world_velocity(x)
        return ep, float(np.linalg.norm(v - ref.vel[0]))

    def _tracking(self) -> dict[str, float]:
        """The runner's tracking figures of the episode so far (m)."""
        rec = self._flight.rec
        return tracking_figures(rec.rows["state"][: rec.n, POS], rec.rows["ref_pos"][: rec.n])

    def _info(self, status: str, t: float) -> dict[str, Any]:
        f = self._flight
        x = f.z[STATE]
        return {
            "t": float(t),
            "exit_status": status,
            "episode_seed": int(self.episode_seed or 0),
            "state": np.array(x, dtype=float),
            "measurement": self._meas.copy(),
            "command": np.array(self._command, dtype=float),
            "mass": float(f.effects.eff.mass),
        }

    def _reference_xy(self) -> np.ndarray:
        if self._ref_xy is None:
            ts = np.linspace(0.0, self.duration, 400)
            self._ref_xy = np.asarray(self.scenario.reference.evaluate(ts).pos)[:, 0:2]
        return self._ref_xy
