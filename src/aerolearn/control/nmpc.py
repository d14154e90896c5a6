"""High-level position NMPC of thesis §3.4.1.2 (weights and bounds (3.6)) as a Controller.

The OCP is (3.1) on aerolearn's 6-state translational model (world-frame velocities, see
:mod:`aerolearn.models.dynamics`) with inputs ``[phi, theta, psi, F_z]`` and online parameters
``[m, F_x, F_y, F_z,dist]``; an estimator's ``m, Fx, Fy`` (if given) replace the nominal ones
and the thrust reference becomes ``m g``. Faults: a non-finite state, reference or
failed solve is reported in the info record (``status``, ``fallback``) and the controller applies
the shifted previous plan for at most ``max_fallback_steps`` samples, then a hover command, and
resets the solver memory; every command is finite and inside the input bounds.

Deadlines: with ``solve_budget_ms`` set, a solve (preparation plus feedback) that takes longer is
an *overrun*: its late plan is not applied, and the command delivered for that period is the
fallback (the previous plan shifted by the elapsed samples, or hover after ``max_fallback_steps``),
which is known before the solve starts, so it is ready when the budget expires. The info record
says ``overrun = 1`` and ``fallback = 1``; the late iterate is kept as the next warm start. The
budget is also handed to the backend as its time limit where it has one (IPOPT's
``max_wall_time``); acados v0.2.2 and the casadi-rti QP solvers cannot be stopped mid-solve, so
there the overrun is measured. In the simulator the plant waits for the controller: the fallback
is what a real-time loop would have sent at the deadline, not a command that arrived later.

Measurement delay: with ``delay_s`` set (a delay the flight declares, e.g. a slow position
system), a measurement is taken as the state ``delay_s`` ago, and the NMPC predicts it forward to
now with its own model (the translational ODE at the current parameters, RK4) and the commands
it has sent in that time, each over the part of the interval it was applied. The OCP then starts
from the predicted state.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aerolearn.config import (
    from_mapping,
    load_toml,
    require,
    require_int,
    require_number,
    require_positive,
    require_vector,
    require_weights,
)
from aerolearn.errors import ShapeError
from aerolearn.interfaces import (
    CommandKind,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.models import GRAVITY, rk4_variable_step, to_translational, translational_ode
from aerolearn.models.dynamics import attitude_from_thrust_vector
from aerolearn.ocp import Backend, OcpSolver, SolveInfo, SolveStatus, build_solver, tracking_ocp
from aerolearn.ocp.solver import ClosesSolvers


class InputReference(enum.Enum):
    """How the input reference ``u^r`` of the OCP is formed."""

    #: the thesis: ``[phi_ref, 0, psi^r, m g]`` (m: the current mass estimate)
    CONSTANT = "constant"
    #: per stage, the attitude and thrust that produce the reference acceleration against the
    #: estimated disturbance force: ``R(phi, theta, psi^r) [0, 0, F] = m (a^r + g e_z) - F_dist``
    #: (``phi_ref`` is added until an estimate arrives, e.g. a tricopter's trim roll)
    FEEDFORWARD = "feedforward"
    #: thesis §5.5.1 NMHE-NMPC: ``[phi_ref, 0, psi^r, 1.2 m g - 2 F_z,dist]`` (the estimate held
    #: constant over the horizon)
    THESIS_NMHE = "thesis-nmhe"


@dataclass(frozen=True)
class PositionNmpcConfig:
    """Configuration of :class:`PositionNmpc` (defaults: thesis (3.6); TOML-loadable).

    Attributes
    ----------
    backend : OCP backend
    N : prediction horizon (intervals); Ts : sample interval, s; rk4_steps : RK4 steps per interval
    W_x, W_u, W_N : diagonal weights of state, input and terminal state (3.6)
    phi_ref : roll reference of ``u^r``, rad (thesis: -0.0414; 0 for the symmetric benchmark)
    mass : nominal model mass, kg (until an estimate arrives)
    bound_mass : mass in the thrust bounds, kg (thesis: maximum take-off mass 1.9 kg)
    fz_min, fz_max : thrust bounds as multiples of ``bound_mass * g`` (the lower one of
        ``low_bound_mass * g`` where that is set)
    low_bound_mass : mass in the lower thrust bound, kg (None: ``bound_mass``); the recipes set
        the lightest mass the flight can reach, so that the lowest thrust stays below its hover
    thrust_cap : the rotors' total thrust, N (None: no cap); the upper thrust bound is
        ``min(fz_max * bound_mass * g, thrust_cap)``
    tilt_max_deg : bound of ``|phi|, |theta|``, deg
    mass_range : admissible model mass, kg (estimates are clipped into it)
    max_fallback_steps : samples of shifted previous plan before the hover command
    yaw_from_reference : track the reference yaw with ``psi`` (else ``psi^r = 0``)
    input_reference : how ``u^r`` is formed (:class:`InputReference`)
    rate_hz : control rate, Hz (None: ``1 / Ts``). The OCP keeps its interval ``Ts``; after each
        sample the warm start and the fallback plan advance by the intervals that really elapsed,
        ``round(1 / (rate_hz Ts))`` (2 at the thesis's 50 Hz with ``Ts = 0.01`` s)
    thrust_ref_factor : thrust reference of the constant ``u^r`` as a multiple of ``m g``
        (thesis ch. 6: 1.2; default 1.0)
    solve_budget_ms : time budget of one solve, ms (None: none; the reports still compare each
        solve time with the control period); see the module docstring for an overrun
    delay_s : declared measurement delay, s (0: none); the measured state is predicted forward
        over it (module docstring)
    """

    backend: Backend = Backend.CASADI_RTI
    N: int = 30
    Ts: float = 0.01
    rk4_steps: int = 2
    W_x: tuple[float, ...] = (22.0, 25.0, 20.0, 1.3, 1.3, 2.0)
    W_u: tuple[float, ...] = (23.0, 24.0, 80.0, 0.012)
    W_N: tuple[float, ...] = (40.0, 40.0, 40.0, 2.0, 2.0, 2.0)
    phi_ref: float = 0.0
    mass: float = 1.442
    bound_mass: float = 1.9
    fz_min: float = 0.5
    fz_max: float = 1.7
    low_bound_mass: float | None = None
    thrust_cap: float | None = None
    tilt_max_deg: float = 20.0
    mass_range: tuple[float, float] = (0.3, 5.0)
    max_fallback_steps: int = 10
    yaw_from_reference: bool = True
    input_reference: InputReference = InputReference.CONSTANT
    rate_hz: float | None = None
    thrust_ref_factor: float = 1.0
    solve_budget_ms: float | None = None
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        require_int(self.N, "N", 1)
        require_positive(self.Ts, "Ts", "s")
        require_int(self.rk4_steps, "rk4_steps", 1)
        require_weights(self.W_x, 6, "W_x")
        require_weights(self.W_u, 4, "W_u")
        require_weights(self.W_N, 6, "W_N")
        require_number(self.phi_ref, "phi_ref")
        require(abs(self.phi_ref) < math.pi / 2, "phi_ref", "must be within (-90, 90) deg (rad)")
        require_positive(self.mass, "mass", "kg")
        require_positive(self.bound_mass, "bound_mass", "kg")
        require_number(self.fz_min, "fz_min")
        require_number(self.fz_max, "fz_max")
        require(0 <= self.fz_min < self.fz_max, "fz_min", "need 0 <= fz_min < fz_max")
        if self.low_bound_mass is not None:
            require_positive(self.low_bound_mass, "low_bound_mass", "kg")
        if self.thrust_cap is not None:
            require_positive(self.thrust_cap, "thrust_cap", "N")
        lo, hi = self.thrust_bounds()
        require(
            lo < hi,
            "thrust_cap",
            f"the lower thrust bound {lo:.3g} N must be below the upper {hi:.3g} N",
        )
        require_number(self.tilt_max_deg, "tilt_max_deg")
        require(0 < self.tilt_max_deg < 90, "tilt_max_deg", "must be in (0, 90) deg")
        require_vector(self.mass_range, 2, "mass_range")
        require(
            0 < self.mass_range[0] <= self.mass <= self.mass_range[1],
            "mass_range",
            "must contain mass",
        )
        require_int(self.max_fallback_steps, "max_fallback_steps", 0)
        if self.rate_hz is not None:
            require_positive(self.rate_hz, "rate_hz", "Hz")
        require(0 < self.thrust_ref_factor <= 3, "thrust_ref_factor", "must be in (0, 3]")
        if self.solve_budget_ms is not None:
            require_positive(self.solve_budget_ms, "solve_budget_ms", "ms")
        require_number(self.delay_s, "delay_s")
        require(0 <= self.delay_s <= 1.0, "delay_s", "must be in [0, 1] s")

    def thrust_bounds(self) -> tuple[float, float]:
        """(lower, upper) bound of the thrust ``F_z``, N (see ``fz_min``, ``low_bound_mass``,
        ``thrust_cap``)."""
        low_mass = self.bound_mass if self.low_bound_mass is None else self.low_bound_mass
        hi = self.fz_max * self.bound_mass * GRAVITY
        if self.thrust_cap is not None:
            hi = min(hi, self.thrust_cap)
        return self.fz_min * low_mass * GRAVITY, hi

    @classmethod
    def from_toml(cls, path: str | Path) -> PositionNmpcConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


class PositionNmpc(ClosesSolvers):
    """Position NMPC (thesis §3.4.1.2) implementing :class:`aerolearn.interfaces.Controller`."""

    #: extra info keys beyond :data:`aerolearn.ocp.INFO_KEYS`
    EXTRA_KEYS = ("param_rejected", "fallback_count", "overrun", "overruns")

    def __init__(self, config: PositionNmpcConfig | None = None, name: str = "nmpc") -> None:
        self.config = c = config or PositionNmpcConfig()
        self.name = name
        self.rate_hz = 1.0 / c.Ts if c.rate_hz is None else float(c.rate_hz)
        tilt = math.radians(c.tilt_max_deg)
        fz_lo, fz_hi = c.thrust_bounds()
        self.lbu = np.array([-tilt, -tilt, -np.inf, fz_lo])
        self.ubu = np.array([tilt, tilt, np.inf, fz_hi])
        lbp = np.array([c.mass_range[0], -np.inf, -np.inf, -np.inf])
        ubp = np.array([c.mass_range[1], np.inf, np.inf, np.inf])
        desc = tracking_ocp(
            "position_nmpc",
            translational_ode(),
            c.N,
            c.Ts,
            c.W_x,
            c.W_u,
            c.W_N,
            (None, None, self.lbu, self.ubu),
            p0=np.array([c.mass, 0, 0, 0]),
            rk4_steps=c.rk4_steps,
            u_guess=np.array([0, 0, 0, c.mass * GRAVITY]),
            p_bounds=(lbp, ubp),
        )
        self.desc = desc
        self.solver: OcpSolver = build_solver(desc, c.backend)
        #: whether the backend enforces ``solve_budget_ms`` itself (else it is only measured)
        self.native_time_limit = self.solver.set_time_limit(c.solve_budget_ms)
        self._rk4_h = rk4_variable_step(translational_ode()) if c.delay_s > 0 else None
        self.reset()

    def reset(self) -> None:
        """Forget warm starts, the fallback plan and the parameter estimate."""
        c = self.config
        self.solver.reset()
        self.params = np.array([c.mass, 0.0, 0.0, 0.0])
        self.solver.set_parameters(self.params)
        self._plan: np.ndarray | None = None
        self._fallback = 0
        self._last_psi = 0.0
        self._estimated = False
        self._cold = True
        self._overruns = 0
        self.stage_forces: np.ndarray | None = None
        self._sent: deque[tuple[float, np.ndarray]] = deque()

    def resume(self) -> None:
        """Start again after a measurement outage (a frozen sensor): forget the warm start and the
        fallback plan, which are from before it; keep the parameters and the stage forces."""
        self.solver.reset()
        self._plan = None
        self._fallback = 0
        self._cold = True
        self._sent.clear()

    def set_stage_forces(self, forces: np.ndarray | None) -> None:
        """Per-stage disturbance forces ``(N+1, 3)`` (world frame, N) as the OCP's parameters.

        They replace the constant ``F_x, F_y, F_z,dist`` of the parameter vector stage by stage
        (and the feed-forward input reference uses them per stage); ``None`` returns to the
        constant parameters. Non-finite or out-of-range forces are rejected (returns to None).
        """
        c = self.config
        if forces is None:
            self.stage_forces = None
            self.solver.set_parameters(self.params)
            return
        F = np.asarray(forces, dtype=float)
        if F.shape != (c.N + 1, 3):
            raise ShapeError(f"stage forces: expected ({c.N + 1}, 3), got {F.shape}")
        P = np.tile(self.params, (c.N + 1, 1))
        P[:, 1:4] = F
        try:
            self.solver.set_parameters(P)
        except ShapeError:
            self.stage_forces = None
            self.solver.set_parameters(self.params)
            return
        self.stage_forces = F.copy()
        self._estimated = True

    def set_weights(self, W_x=None, W_u=None, W_N=None) -> None:
        """Change the weights at run time (diagonal vectors); no rebuild."""
        c = self.config
        wx = np.asarray(c.W_x if W_x is None else W_x, float)
        wu = np.asarray(c.W_u if W_u is None else W_u, float)
        self.solver.set_weights(
            W=np.concatenate([wx, wu]), W_e=None if W_N is None else np.asarray(W_N, float)
        )

    def _update_params(self, estimate: EstimateOutput | None) -> bool:
        if estimate is not None and estimate.info.get("trusted", 1.0) < 0.5 and self._estimated:
            # the estimator reset (outliers, a stale window): fly the nominal model until it
            # trusts its estimate again (the estimator's log records the reset)
            c = self.config
            self.params = np.array([c.mass, 0.0, 0.0, 0.0])
            self.solver.set_parameters(self.params)
            self._estimated = False
            return False
        if estimate is None or estimate.info.get("ready", 1.0) < 0.5:
            # no estimate yet, or the estimator's window is not full: keep the nominal model
            return False
        self._estimated = True
        names = tuple(estimate.names)
        vals = np.asarray(estimate.params, dtype=float).reshape(-1)
        p = self.params.copy()
        for i, key in enumerate(("m", "Fx", "Fy")):
            if key in names and names.index(key) < vals.size:
                p[i] = vals[names.index(key)]
        if not np.all(np.isfinite(p)):
            return True
        p[0] = float(np.clip(p[0], *self.config.mass_range))
        try:
            self.solver.set_parameters(p)
        except ShapeError:
            return True
        self.params = p
        return False

    def _set_reference(self, t: float, reference: Reference) -> bool:
        c = self.config
        ref = reference.window(t, c.Ts, c.N + 1)
        pos, vel = np.asarray(ref.pos, float), np.asarray(ref.vel, float)
        yaw = np.asarray(ref.yaw, float) if c.yaw_from_reference else np.zeros(c.N + 1)
        if pos.shape != (c.N + 1, 3) or vel.shape != (c.N + 1, 3) or yaw.shape != (c.N + 1,):
            raise ShapeError(
                f"reference.window: expected ({c.N + 1}, 3) pos/vel and ({c.N + 1},) yaw"
            )
        n = c.N
        m = self.params[0]
        if c.input_reference is InputReference.FEEDFORWARD:
            acc = np.asarray(ref.acc, float)[:n]
            fd = self.params[1:4] if self.stage_forces is None else self.stage_forces[:n]
            f = m * (acc + np.array([0.0, 0.0, GRAVITY])) - fd
            phi, theta, thrust = attitude_from_thrust_vector(f, yaw[:n])
            if not self._estimated:
                phi = phi + c.phi_ref
            u_ref = np.column_stack([phi, theta, yaw[:n], thrust])
        elif c.input_reference is InputReference.THESIS_NMHE:
            fz = 1.2 * m * GRAVITY - 2.0 * self.params[3]
            u_ref = np.column_stack([np.full(n, c.phi_ref), np.zeros(n), yaw[:n], np.full(n, fz)])
        else:
            u_ref = np.column_stack(
                [
                    np.full(n, c.phi_ref),
                    np.zeros(n),
                    yaw[:n],
                    np.full(n, c.thrust_ref_factor * m * GRAVITY),
                ]
            )
        yref = np.hstack([pos[:n], vel[:n], u_ref])
        try:
            self.solver.set_reference(yref, np.concatenate([pos[n], vel[n]]))
        except ShapeError:
            return False
        return True

    def predict_delay(self, t: float, x6: np.ndarray) -> np.ndarray:
        """The translational state ``x6`` measured ``delay_s`` before ``t`` (s), predicted to ``t``
        with the model and the commands sent since (module docstring); ``x6`` without a delay."""
        d = self.config.delay_s
        if d <= 0 or self._rk4_h is None or not self._sent:
            return x6
        t0 = t - d
        x = np.asarray(x6, dtype=float)
        p = self.params
        sent = list(self._sent)
        for k, (tk, uk) in enumerate(sent):
            t_end = sent[k + 1][0] if k + 1 < len(sent) else t
            a, b = max(tk, t0), min(t_end, t)
            if b <= a:
                continue
            n = max(1, math.ceil((b - a) / self.config.Ts))
            h = (b - a) / n
            for _ in range(n):
                x = np.asarray(self._rk4_h(x, uk, p, h)).reshape(-1)
        return x if np.all(np.isfinite(x)) else np.asarray(x6, dtype=float)

    def _remember(self, t: float, u: np.ndarray) -> None:
        if self.config.delay_s <= 0:
            return
        self._sent.append((float(t), np.array(u, dtype=float)))
        # keep the last command sent before t - delay (it was applied then) and all after it
        while len(self._sent) > 1 and self._sent[1][0] <= t - self.config.delay_s:
            self._sent.popleft()

    def intervals_per_sample(self) -> int:
        """OCP intervals that elapse between two control samples (>= 1)."""
        return max(1, round(1.0 / (self.rate_hz * self.config.Ts)))

    def hover_command(self, psi: float) -> np.ndarray:
        """Level hover at the model mass, inside the bounds."""
        u = np.array([0.0, 0.0, psi if math.isfinite(psi) else 0.0, self.params[0] * GRAVITY])
        return np.clip(u, self.lbu, self.ubu)

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """One control step; see the module docstring for the fault behaviour."""
        meas = state_measurement(measurement, "measurement")
        rejected = self._update_params(estimate)
        info = SolveInfo(SolveStatus.INVALID_INPUT)
        if np.all(np.isfinite(meas)) and self._set_reference(t, reference):
            self._last_psi = float(meas[8])
            x6 = self.predict_delay(t, to_translational(meas))
            if self._cold:
                # cold start (first step, after reset or failure): the state and hover as guess
                c = self.config
                self.solver.set_initial_guess(
                    np.tile(x6, (c.N + 1, 1)), np.tile(self.hover_command(0.0), (c.N, 1))
                )
                self._cold = False
            info = self.solver.solve(x6)
        steps = self.intervals_per_sample()
        budget = self.config.solve_budget_ms
        overrun = info.ok and budget is not None and info.solve_time_ms > budget
        if overrun:
            # the late plan is not applied; its iterate stays the warm start of the next sample
            self._overruns += 1
            for _ in range(steps):
                self.solver.shift()
        elif info.ok:
            plan = self.solver.inputs()
            if np.all(np.isfinite(plan)):
                self._plan = np.clip(plan, self.lbu, self.ubu)
                self._fallback = 0
                for _ in range(steps):
                    self.solver.shift()
                self._remember(t, self._plan[0])
                return self._output(self._plan[0], info, rejected, False)
            info = SolveInfo(
                SolveStatus.NAN_DETECTED,
                time_prep_ms=info.time_prep_ms,
                time_feedback_ms=info.time_feedback_ms,
            )
        # fallback: shifted previous plan for a bounded number of steps, then hover
        self._fallback += 1
        if not overrun:
            self.solver.reset()
            self._cold = True
        if self._plan is not None and self._fallback <= min(
            self.config.max_fallback_steps, (self.config.N - 1) // steps
        ):
            u = self._plan[self._fallback * steps]
        else:
            u = self.hover_command(self._last_psi)
        info = SolveInfo(
            info.status,
            info.kkt,
            info.time_prep_ms,
            info.time_feedback_ms,
            info.cost,
            info.iterations,
            fallback=True,
        )
        self._remember(t, u)
        return self._output(u, info, rejected, overrun)

    def _output(
        self, u: np.ndarray, info: SolveInfo, rejected: bool, overrun: bool
    ) -> ControlOutput:
        record = info.as_dict()
        record["param_rejected"] = 1.0 if rejected else 0.0
        record["fallback_count"] = float(self._fallback)
        record["overrun"] = 1.0 if overrun else 0.0
        record["overruns"] = float(self._overruns)
        return ControlOutput(
            command=np.array(u, dtype=float), kind=CommandKind.ATTITUDE_THRUST, info=record
        )
