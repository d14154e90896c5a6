"""Cascade NMPC of thesis §3.4.2.2 (H-NMPC (3.9) + allocation (3.10) + L-NMPC (3.11)).

Fig. 3.12: the high-level NMPC (H-NMPC) tracks position with the 6-state translational model
(world-frame velocities, :func:`aerolearn.models.translational_ode`) and inputs ``[phi*, theta*,
psi*, Fz*]``; the allocation (3.10) turns ``Fz*`` into climb rotor speeds ``Omega*_i`` at the current
tilt ``mu``; the low-level NMPC (L-NMPC) tracks ``[phi*, theta*, psi*, 0, 0, 0]`` with the rotor
commands ``[Omega+_1, Omega+_2, Omega+_3, mu+]``. The command to the plant is
(:class:`~aerolearn.interfaces.CommandKind` ``ACTUATORS``)::

    Omega_i = sqrt(Omega*_i^2 + Omega+_i^2),   mu = mu+          (see combine_rotor_speeds)

Reading of the thesis's "summation": H-NMPC's thrust reference is ``0.5 m g`` and L-NMPC's rotor
references ``[595, 605, 544] rad/s`` also make ``0.5 m g``; only a sum of *squared* speeds (of
thrusts) adds up to the weight (``m g``). A literal sum of speeds gives about ``2 m g`` (checked in
``tests/unit/test_cascade_allocation.py``).

Known data (documented modelling choices, both needed for the predictions to be right):

* the L-NMPC's model is the rigid body's attitude part with the rotor speeds
  ``sqrt(Omega*^2 + Omega+^2)``: the ``Omega*`` of each stage (from the H-NMPC's plan through
  (3.10)) are online parameters ``[KF, Ktau, Omega*_1, Omega*_2, Omega*_3]``, so the pitch
  torque of the equal-thrust climb command (rotor 3's arm is longer) is predicted and compensated;
* the H-NMPC's thrust is ``Fz* + F_L`` where ``F_L`` (an online parameter per stage) is the
  body-z thrust of the L-NMPC's previous plan, and the back rotor's side force
  ``R_EB [0, -KF Omega_3^2 sin mu, 0]`` (from the last command) is a world-frame force parameter;
  the roll reference defaults to the model's hover-trim roll (-0.0398 rad; thesis -0.0414).

``K_F, K_tau`` come from an estimate named ``("KF", "Ktau")`` (the NMHE), else the nominal
values. With ``use_state_estimate`` and an estimate whose info has ``xhat_0..xhat_11``, the
NMHE's filtered state replaces the measurement. Faults: a non-finite state, reference or
failed solve of either loop is reported (``status``, ``fallback``); the shifted previous command
plan is applied for at most ``max_fallback_steps`` samples, then the hover trim, and the solvers'
memory is reset. Every command is finite and inside ``[0, omega_max] x [-mu_max, mu_max]``.
Deadlines as :class:`~aerolearn.control.nmpc.PositionNmpc`'s: with ``solve_budget_ms`` a step
whose two solves together take longer delivers the fallback command (``overrun = 1``), and the
late iterates stay the warm starts.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from aerolearn.config import from_mapping, load_toml, require, require_number, require_positive
from aerolearn.control.delay import DelayPredictor
from aerolearn.errors import ShapeError
from aerolearn.interfaces import (
    CommandKind,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.models import (
    GRAVITY,
    VehicleParams,
    cascade_allocation,
    hover_trim,
    rotation_zyx,
    to_translational,
    translational_ode,
)
from aerolearn.models.dynamics import rigid_body_from_wrench, rigid_body_ode, wrench_expr
from aerolearn.models.layout import ATT
from aerolearn.ocp import (
    Backend,
    HpipmMode,
    OcpSolver,
    SolveInfo,
    SolveStatus,
    build_solver,
    tracking_ocp,
)
from aerolearn.ocp.solver import ClosesSolvers

#: L-NMPC thrust reference split (thesis u^r): rotor speeds (rad/s) and tilt (rad)
THESIS_U_REF_LOW = (595.0, 605.0, 544.0, 0.173)
#: scale of the L-NMPC's rotor-speed inputs inside its solver, rad/s
_OMEGA_SCALE = 100.0


class LowReference(enum.Enum):
    """Where the L-NMPC's rotor-speed reference ``Omega+^r`` comes from."""

    #: a share of the total thrust the vehicle has needed (the commanded total thrust, low-passed
    #: over ``low_thrust_tau_s``; from the model's hover weight at the start), distributed over the
    #: rotors as in the hover trim at the coefficient in use, and no more than ``u_ref_low`` per
    #: rotor: the L-loop does not carry more thrust than the flown vehicle needs, whatever its
    #: mass, nor more than the thesis's reference (the default)
    THRUST_SHARE = "thrust-share"
    #: the constant ``u_ref_low`` (thesis: :data:`THESIS_U_REF_LOW`, half the weight of the
    #: nominal Talon at the nominal K_F)
    CONSTANT = "constant"


def combine_rotor_speeds(omega_star: np.ndarray, omega_plus: np.ndarray) -> np.ndarray:
    """Rotor speeds whose thrusts add up: ``sqrt(omega_star^2 + omega_plus^2)`` (rad/s)."""
    a, b = np.asarray(omega_star, float), np.asarray(omega_plus, float)
    return np.sqrt(a**2 + b**2)


def attitude_ode(vehicle: VehicleParams, omega_scale: float = 1.0) -> ca.Function:
    """L-NMPC model ``f(x[6], u[4], p[5]) -> xdot``: attitude part of the rigid body (2.27), (2.29).

    ``x = [phi, theta, psi, p, q, r]`` (rad, rad/s), ``u = [Omega+_1..3 / omega_scale, mu+]``
    (rad/s, rad), ``p = [KF, Ktau, Omega*_1..3]``; rotor ``i`` spins at
    ``sqrt(Omega*_i^2 + Omega+_i^2)``.
    """
    x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 5)
    speeds = ca.sqrt(p[2:5] ** 2 + (omega_scale * u[0:3]) ** 2 + 1e-6)
    _, tau = wrench_expr(vehicle, ca.vertcat(speeds, u[3]), p[0], p[1])
    x12 = ca.vertcat(ca.SX.zeros(6), x)
    zero3 = ca.SX.zeros(3)
    xdot = rigid_body_from_wrench(vehicle, x12, zero3, tau, 1.0, zero3, zero3)[6:12]
    return ca.Function("attitude", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def high_level_ode(thrust_scale: float = 1.0) -> ca.Function:
    """H-NMPC model ``f(x[6], u[4], p[5])``: translational model with thrust ``Fz* + F_L``.

    ``u = [phi*, theta*, psi*, Fz* / thrust_scale]`` (rad, N), ``p = [m, F_x, F_y, F_z, F_L]``
    (kg; world-frame force, N; body thrust of the L-loop's rotor commands, N).
    """
    x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 5)
    xdot = translational_ode()(x, ca.vertcat(u[0:3], thrust_scale * u[3] + p[4]), p[0:4])
    return ca.Function("high_level", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


@dataclass(frozen=True)
class CascadeNmpcConfig:
    """Configuration of :class:`CascadeNmpc` (defaults: thesis §3.4.2.2; TOML-loadable).

    Attributes
    ----------
    backend : OCP backend of both loops
    hpipm_mode : HPIPM mode of both loops (SPEED: the same plans as BALANCE on
        ``nmhe/cascade-square``, 15 % faster)
    Ts : sample interval of both loops, s; rk4_steps : RK4 steps per interval
    N_high, N_low : horizons (intervals) of H-NMPC and L-NMPC (thesis: 30, 30)
    W_x_high, W_u_high, W_N_high : H-NMPC diagonal weights ((3.9) text)
    phi_ref : roll reference of the H-NMPC's ``u^r``, rad; None = the model's hover-trim roll
    fz_min, fz_max : bounds of ``Fz*`` as multiples of ``m g`` (3.9: 0.01, 1)
    fz_ref : thrust reference of ``Fz*`` as a multiple of ``m g`` (thesis: 0.5)
    tilt_max_deg : bound of ``|phi*|, |theta*|``, deg (3.9: 45)
    W_x_low, W_u_low, W_N_low : L-NMPC diagonal weights ((3.11) text)
    u_ref_low : L-NMPC input reference ``[Omega+_1..3 (rad/s), mu+ (rad)]``; with
        ``low_reference = thrust-share`` only its tilt ``mu+`` is used
    low_reference : where the rotor-speed part of the L-NMPC's reference comes from
        (:class:`LowReference`)
    low_thrust_share : the share of the H-NMPC's planned total thrust that the L-NMPC's
        rotor-speed reference carries (``thrust-share``; thesis: 0.5, the L-NMPC's ``u^r`` and
        the H-NMPC's ``F_z^r`` each half the weight)
    low_thrust_tau_s : time constant of the low-pass of the commanded total thrust that
        ``thrust-share`` takes a share of, s
    omega_plus_max : bound of ``Omega+_i``, rad/s (3.11: 700)
    mu_max_deg : bound of ``|mu+|``, deg (3.11: 25)
    KF_range, Ktau_range : admissible coefficients (estimates are clipped into them), N s^2, N m s^2
    max_fallback_steps : samples of the previous plan before the hover command
    yaw_from_reference : track the reference yaw with ``psi*`` (else 0)
    use_state_estimate : feed back the estimator's state (``xhat_*`` info keys) when present
    solve_budget_ms : time budget of one step's two solves, ms (None: none)
    measurement_delay_s : declared age of a measurement, s (the estimate's latency; 0: none)
    actuator_delay_s : declared time from sending a command to the rotors, s (the computation and
        the actuator chain; 0: none). With either set, the measured state is predicted forward over
        their sum with the rigid-body model and the commands sent (:mod:`aerolearn.control.delay`),
        and the H-NMPC's reference starts ``actuator_delay_s`` later, when the command acts
    motor_time_constant_s : declared first-order lag of the rotors (and the tilt servo), s (0:
        none); the prediction over the delay filters the sent commands through it
    prediction_bias_tau_s : time constant of the prediction's learned bias of the velocity and
        rate derivatives, s (0: none; :class:`~aerolearn.control.delay.DelayPredictor`)
    """

    backend: Backend = Backend.CASADI_RTI
    hpipm_mode: HpipmMode = HpipmMode.SPEED
    Ts: float = 0.01
    rk4_steps: int = 1
    N_high: int = 30
    N_low: int = 30
    W_x_high: tuple[float, ...] = (35.0, 35.0, 20.0, 3.5, 5.0, 3.0)
    W_u_high: tuple[float, ...] = (30.0, 30.0, 50.0, 0.005)
    W_N_high: tuple[float, ...] = (50.0, 50.0, 30.0, 4.0, 6.0, 4.0)
    phi_ref: float | None = None
    fz_min: float = 0.01
    fz_max: float = 1.0
    fz_ref: float = 0.5
    tilt_max_deg: float = 45.0
    W_x_low: tuple[float, ...] = (25.0, 35.0, 22.0, 0.2, 0.2, 0.2)
    W_u_low: tuple[float, ...] = (1e-4, 1.3e-4, 1.3e-5, 20.0)
    W_N_low: tuple[float, ...] = (30.0, 40.0, 25.0, 1.0, 1.0, 1.0)
    u_ref_low: tuple[float, float, float, float] = THESIS_U_REF_LOW
    low_reference: LowReference = LowReference.THRUST_SHARE
    low_thrust_share: float = 0.5
    low_thrust_tau_s: float = 1.0
    omega_plus_max: float = 700.0
    mu_max_deg: float = 25.0
    KF_range: tuple[float, float] = (4.11e-6, 9.59e-6)
    Ktau_range: tuple[float, float] = (2.47e-7, 5.75e-7)
    max_fallback_steps: int = 10
    yaw_from_reference: bool = True
    use_state_estimate: bool = False
    solve_budget_ms: float | None = None
    measurement_delay_s: float = 0.0
    actuator_delay_s: float = 0.0
    motor_time_constant_s: float = 0.0
    prediction_bias_tau_s: float = 0.5

    def __post_init__(self) -> None:
        require(self.Ts > 0, "Ts", "must be positive (s)")
        for name in ("measurement_delay_s", "actuator_delay_s", "motor_time_constant_s"):
            require_number(getattr(self, name), name)
            require(0 <= getattr(self, name) <= 0.5, name, "must be in [0, 0.5] s")
        require_number(self.prediction_bias_tau_s, "prediction_bias_tau_s")
        require(
            0 <= self.prediction_bias_tau_s <= 10, "prediction_bias_tau_s", "must be in [0, 10] s"
        )
        if self.solve_budget_ms is not None:
            require_positive(self.solve_budget_ms, "solve_budget_ms", "ms")
        require(self.rk4_steps >= 1, "rk4_steps", "must be >= 1")
        require(self.N_high >= 2 and self.N_low >= 2, "N_high", "horizons must be >= 2")
        for name, n in (("W_x_high", 6), ("W_u_high", 4), ("W_N_high", 6)):
            require(len(getattr(self, name)) == n, name, f"{n} weights")
        for name, n in (("W_x_low", 6), ("W_u_low", 4), ("W_N_low", 6)):
            require(len(getattr(self, name)) == n, name, f"{n} weights")
        for name in ("W_x_high", "W_u_high", "W_N_high", "W_x_low", "W_u_low", "W_N_low"):
            require(min(getattr(self, name)) >= 0, name, "weights must be >= 0")
        require(0 <= self.fz_min < self.fz_max, "fz_min", "need 0 <= fz_min < fz_max")
        require(self.fz_min <= self.fz_ref <= self.fz_max, "fz_ref", "must lie in the bounds")
        require(0 < self.tilt_max_deg < 90, "tilt_max_deg", "must be in (0, 90) deg")
        require(self.omega_plus_max > 0, "omega_plus_max", "must be positive (rad/s)")
        require(isinstance(self.low_reference, LowReference), "low_reference", "a LowReference")
        require_number(self.low_thrust_share, "low_thrust_share")
        require(0 < self.low_thrust_share < 1, "low_thrust_share", "must be in (0, 1)")
        require_positive(self.low_thrust_tau_s, "low_thrust_tau_s", "s")
        require(0 < self.mu_max_deg < 90, "mu_max_deg", "must be in (0, 90) deg")
        for name in ("KF_range", "Ktau_range"):
            lo, hi = getattr(self, name)
            require(0 < lo < hi, name, "need 0 < lo < hi")
        require(self.max_fallback_steps >= 0, "max_fallback_steps", "must be >= 0")
        require(self.phi_ref is None or abs(self.phi_ref) < 0.5, "phi_ref", "|phi_ref| < 0.5 rad")

    @classmethod
    def from_toml(cls, path: str | Path) -> CascadeNmpcConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


class CascadeNmpc(ClosesSolvers):
    """Cascade H-NMPC/L-NMPC (thesis §3.4.2.2), a :class:`aerolearn.interfaces.Controller`."""

    _solver_attrs = ("high", "low")

    def __init__(
        self, vehicle: VehicleParams, config: CascadeNmpcConfig | None = None, name: str = "cascade"
    ) -> None:
        self.vehicle = v = vehicle
        self.config = c = config or CascadeNmpcConfig()
        self.name = name
        self.rate_hz = 1.0 / c.Ts
        trim = hover_trim(v)
        self.trim = trim
        self.phi_ref = trim.phi if c.phi_ref is None else float(c.phi_ref)
        mg = v.mass * GRAVITY
        tilt, mu_max = math.radians(c.tilt_max_deg), math.radians(c.mu_max_deg)
        self.lbu_high = np.array([-tilt, -tilt, -np.inf, c.fz_min * mg])
        self.ubu_high = np.array([tilt, tilt, np.inf, c.fz_max * mg])
        # the solvers see scaled inputs (Fz* / (m g), Omega+ / 100 rad/s) for the QP's
        # conditioning; weights are converted so that the cost is the thesis's
        self.su_high = np.array([1.0, 1.0, 1.0, mg])
        self.su_low = np.array([_OMEGA_SCALE] * 3 + [1.0])
        self.lbu_low = np.array([0.0, 0.0, 0.0, -mu_max])
        self.ubu_low = np.array([c.omega_plus_max] * 3 + [mu_max])
        #: bounds of the command sent to the plant
        self.lbu = np.array([0.0, 0.0, 0.0, -mu_max])
        self.ubu = np.array([v.omega_max] * 3 + [mu_max])
        self.desc_high = tracking_ocp(
            "cascade_hnmpc",
            high_level_ode(mg),
            c.N_high,
            c.Ts,
            c.W_x_high,
            np.asarray(c.W_u_high) * self.su_high**2,
            c.W_N_high,
            (None, None, self.lbu_high / self.su_high, self.ubu_high / self.su_high),
            p0=np.array([v.mass, 0, 0, 0, 0.5 * mg]),
            rk4_steps=c.rk4_steps,
            u_guess=np.array([self.phi_ref, 0, 0, c.fz_ref]),
        )
        self.desc_low = tracking_ocp(
            "cascade_lnmpc",
            attitude_ode(v, _OMEGA_SCALE),
            c.N_low,
            c.Ts,
            c.W_x_low,
            np.asarray(c.W_u_low) * self.su_low**2,
            c.W_N_low,
            (None, None, self.lbu_low / self.su_low, self.ubu_low / self.su_low),
            p0=np.r_[v.KF, v.Ktau, cascade_allocation(v, c.fz_ref * mg, 0.0)],
            rk4_steps=c.rk4_steps,
            u_guess=np.asarray(c.u_ref_low, float) / self.su_low,
        )
        self.high: OcpSolver = build_solver(self.desc_high, c.backend, c.hpipm_mode)
        self.low: OcpSolver = build_solver(self.desc_low, c.backend, c.hpipm_mode)
        #: the declared loop delay's prediction (rigid body at the coefficients in use)
        self.predictor = DelayPredictor(
            rigid_body_ode(v),
            c.measurement_delay_s + c.actuator_delay_s,
            c.Ts,
            c.motor_time_constant_s if c.measurement_delay_s + c.actuator_delay_s > 0 else 0.0,
            bias_states=(3, 4, 5, 9, 10, 11),
            bias_tau_s=c.prediction_bias_tau_s,
        )
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget warm starts, plans, the fallback and the coefficient estimate."""
        v = self.vehicle
        self.high.reset()
        self.low.reset()
        self.coeffs = np.array([v.KF, v.Ktau])
        self._nominal = True
        self._plan: np.ndarray | None = None
        self._low_plan = np.tile(np.asarray(self.config.u_ref_low, float), (self.config.N_low, 1))
        #: the body thrust of the L-loop's plan per H-NMPC stage (N), as last handed to it
        self._f_low = np.zeros(self.config.N_high + 1)
        #: the commanded total thrust, low-passed (N; ``thrust-share``)
        self.thrust_needed = self.vehicle.mass * GRAVITY
        self._last_cmd = self.hover_command()
        self._fallback = 0
        self._overruns = 0
        self._cold = True
        self.predictor.clear()

    def hover_command(self) -> np.ndarray:
        """The hover trim at the current coefficient estimate (rotor speeds scaled by sqrt(KF))."""
        kf = getattr(self, "coeffs", np.array([self.vehicle.KF]))[0]
        u = self.trim.actuators.copy()
        u[:3] *= math.sqrt(self.vehicle.KF / kf)
        return np.clip(u, self.lbu, self.ubu)

    def _update_coeffs(self, estimate: EstimateOutput | None) -> bool:
        if estimate is None:
            return False
        names = tuple(estimate.names)
        vals = np.asarray(estimate.params, dtype=float).reshape(-1)
        if not ("KF" in names and "Ktau" in names) or len(vals) != len(names):
            return True
        info = estimate.info
        if info.get("trusted", info.get("ready", 1.0)) < 0.5:
            # the window is not full (yet, or again after the estimator reset): fly the nominal
            # coefficients until the estimator trusts its estimate
            self.coeffs = np.array([self.vehicle.KF, self.vehicle.Ktau])
            self._nominal = True
            return False
        self._nominal = False
        kf, kt = vals[names.index("KF")], vals[names.index("Ktau")]
        if not (math.isfinite(kf) and math.isfinite(kt)):
            return True
        c = self.config
        self.coeffs = np.array([np.clip(kf, *c.KF_range), np.clip(kt, *c.Ktau_range)])
        return False

    def _state(self, meas: np.ndarray, estimate: EstimateOutput | None) -> np.ndarray:
        if self.config.use_state_estimate and estimate is not None:
            keys = [f"xhat_{i}" for i in range(12)]
            if all(k in estimate.info for k in keys):
                x = np.array([estimate.info[k] for k in keys], dtype=float)
                if np.all(np.isfinite(x)):
                    return x
        return meas

    # ------------------------------------------------------------------ loops
    def _solve_high(self, t: float, x: np.ndarray, reference: Reference) -> SolveInfo:
        c, v = self.config, self.vehicle
        n = c.N_high
        ref = reference.window(t + c.actuator_delay_s, c.Ts, n + 1)
        pos, vel = np.asarray(ref.pos, float), np.asarray(ref.vel, float)
        yaw = np.asarray(ref.yaw, float) if c.yaw_from_reference else np.zeros(n + 1)
        if pos.shape != (n + 1, 3) or vel.shape != (n + 1, 3) or yaw.shape != (n + 1,):
            raise ShapeError(f"reference.window: expected ({n + 1}, 3) pos/vel and ({n + 1},) yaw")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(yaw))):
            return SolveInfo(SolveStatus.INVALID_INPUT)
        u_ref = np.column_stack(
            [np.full(n, self.phi_ref), np.zeros(n), yaw[:n], np.full(n, c.fz_ref)]
        )
        self.high.set_reference(np.hstack([pos[:n], vel[:n], u_ref]), np.r_[pos[n], vel[n]])
        kf = self.coeffs[0]
        o3sq, mu = self._last_cmd[2] ** 2, self._last_cmd[3]
        side = rotation_zyx(*x[ATT]) @ np.array([0.0, -kf * o3sq * math.sin(mu), 0.0])
        lp = self._low_plan
        f_low = kf * (lp[:, 0] ** 2 + lp[:, 1] ** 2 + lp[:, 2] ** 2 * np.cos(lp[:, 3]))
        f_low = np.r_[f_low, f_low[-1]]
        f_low = np.r_[f_low[: n + 1], np.full(max(0, n + 1 - len(f_low)), f_low[-1])]
        self._f_low = f_low[: n + 1]
        P = np.column_stack([np.full(n + 1, v.mass), np.tile(side, (n + 1, 1)), self._f_low])
        self.high.set_parameters(P)
        x6 = to_translational(x)
        if self._cold:
            self.high.set_initial_guess(
                np.tile(x6, (n + 1, 1)),
                np.tile([self.phi_ref, 0.0, float(x[8]), c.fz_ref], (n, 1)),
            )
        return self.high.solve(x6)

    def _solve_low(self, x: np.ndarray, plan_high: np.ndarray) -> tuple[SolveInfo, np.ndarray]:
        c, v = self.config, self.vehicle
        n = c.N_low
        idx = np.minimum(np.arange(n + 1), len(plan_high) - 1)
        att = plan_high[idx, 0:3]
        mu = float(self._last_cmd[3])
        star = np.array([cascade_allocation(v, fz, mu, self.coeffs[0]) for fz in plan_high[idx, 3]])
        # room left to each rotor by the climb command: sqrt(O*^2 + O+^2) <= omega_max
        room = np.sqrt(np.maximum(v.omega_max**2 - np.max(star, axis=0) ** 2, 1.0))
        ubu = self.ubu_low.copy()
        ubu[:3] = np.minimum(ubu[:3], room)
        self.low.set_bounds(ubu=ubu / self.su_low)
        zeros = np.zeros((n, 3))
        u_ref = np.tile(np.asarray(c.u_ref_low, float), (n, 1))
        if c.low_reference is LowReference.THRUST_SHARE:
            total = float(plan_high[0, 3] + self._f_low[0])
            if math.isfinite(total):
                a = min(1.0, c.Ts / c.low_thrust_tau_s)
                self.thrust_needed += a * (total - self.thrust_needed)
            share = self.share_reference(self.thrust_needed)
            u_ref[:, :3] = np.minimum(share, np.asarray(c.u_ref_low[:3], float))
        u_ref /= self.su_low
        self.low.set_reference(np.hstack([att[:n], zeros, u_ref]), np.r_[att[n], 0.0, 0.0, 0.0])
        self.low.set_parameters(np.column_stack([np.tile(self.coeffs, (n + 1, 1)), star]))
        if self._cold:
            self.low.set_initial_guess(np.tile(x[6:12], (n + 1, 1)), self._low_plan / self.su_low)
        return self.low.solve(x[6:12]), star

    def share_reference(self, thrust: float) -> np.ndarray:
        """Rotor speeds (3,) rad/s that carry ``low_thrust_share`` of the total thrust ``thrust``
        (N), distributed over the rotors as in the hover trim at the coefficient in use."""
        v, u = self.vehicle, self.trim.actuators
        trim_thrust = v.KF * (u[0] ** 2 + u[1] ** 2 + u[2] ** 2 * math.cos(u[3]))
        scale = self.config.low_thrust_share * max(thrust, 0.0) / trim_thrust
        return u[:3] * math.sqrt(scale * v.KF / self.coeffs[0])

    # ------------------------------------------------------------------ step
    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """One cascade step; see the module docstring for the fault behaviour."""
        meas = state_measurement(measurement, "measurement")
        rejected = self._update_coeffs(estimate)
        x = self._state(meas, estimate)
        if np.all(np.isfinite(x)):
            v = self.vehicle
            p = np.r_[v.mass, self.coeffs, np.zeros(6)]
            x = self.predictor.predict(t, x, p)
        hi = lo = SolveInfo(SolveStatus.INVALID_INPUT)
        plan_high = star = None
        if np.all(np.isfinite(x)):
            hi = self._solve_high(t, x, reference)
            if hi.ok:
                plan_high = self.high.inputs() * self.su_high
                plan_high = np.clip(plan_high, self.lbu_high, self.ubu_high)
                if np.all(np.isfinite(plan_high)):
                    lo, star = self._solve_low(x, plan_high)
                else:
                    hi = SolveInfo(SolveStatus.NAN_DETECTED, time_prep_ms=hi.time_prep_ms)
        budget = self.config.solve_budget_ms
        overrun = (
            hi.ok and lo.ok and budget is not None and hi.solve_time_ms + lo.solve_time_ms > budget
        )
        if overrun:
            # the late plans are not applied; their iterates stay the next warm starts
            self._overruns += 1
            self.high.shift()
            self.low.shift()
        elif hi.ok and lo.ok and star is not None and plan_high is not None:
            low_plan = np.clip(self.low.inputs() * self.su_low, self.lbu_low, self.ubu_low)
            if np.all(np.isfinite(low_plan)):
                n = len(low_plan)
                plan = np.column_stack(
                    [combine_rotor_speeds(star[:n], low_plan[:, :3]), low_plan[:, 3]]
                )
                self._plan = np.clip(plan, self.lbu, self.ubu)
                self._low_plan = np.vstack([low_plan[1:], low_plan[-1:]])
                self._fallback = 0
                self._cold = False
                self.high.shift()
                self.low.shift()
                return self._output(
                    t, self._plan[0], hi, lo, plan_high[0], star[0], rejected, False, False
                )
            lo = SolveInfo(SolveStatus.NAN_DETECTED, time_prep_ms=lo.time_prep_ms)
        # fallback: shifted previous plan for a bounded number of steps, then hover
        self._fallback += 1
        if not overrun:
            self.high.reset()
            self.low.reset()
            self._cold = True
        limit = min(self.config.max_fallback_steps, self.config.N_low - 1)
        if self._plan is not None and self._fallback <= limit:
            u = self._plan[self._fallback]
        else:
            u = self.hover_command()
        nan4 = np.full(4, np.nan)
        return self._output(t, u, hi, lo, nan4, nan4[:3], rejected, True, overrun)

    def _output(
        self,
        t: float,
        u: np.ndarray,
        hi: SolveInfo,
        lo: SolveInfo,
        u_high: np.ndarray,
        star: np.ndarray,
        rejected: bool,
        fallback: bool,
        overrun: bool,
    ) -> ControlOutput:
        u = np.clip(np.asarray(u, dtype=float), self.lbu, self.ubu)
        self._last_cmd = u.copy()
        self.predictor.remember(t, u)
        status = hi.status if not hi.ok else lo.status
        record = SolveInfo(
            status,
            max(hi.kkt, lo.kkt) if not (math.isnan(hi.kkt) or math.isnan(lo.kkt)) else math.nan,
            hi.time_prep_ms + lo.time_prep_ms,
            hi.time_feedback_ms + lo.time_feedback_ms,
            hi.cost + lo.cost,
            max(hi.iterations, lo.iterations),
            fallback=fallback,
        ).as_dict()
        record |= {
            "h_status": float(int(hi.status)),
            "l_status": float(int(lo.status)),
            "h_solve_time_ms": hi.solve_time_ms,
            "l_solve_time_ms": lo.solve_time_ms,
            "phi_star": float(u_high[0]),
            "theta_star": float(u_high[1]),
            "psi_star": float(u_high[2]),
            "fz_star": float(u_high[3]),
            "omega_star_1": float(star[0]),
            "omega_star_2": float(star[1]),
            "omega_star_3": float(star[2]),
            "KF_used": float(self.coeffs[0]),
            "Ktau_used": float(self.coeffs[1]),
            "param_rejected": 1.0 if rejected else 0.0,
            "coeffs_nominal": 1.0 if self._nominal else 0.0,
            "fallback_count": float(self._fallback),
            "overrun": 1.0 if overrun else 0.0,
            "overruns": float(self._overruns),
        }
        return ControlOutput(command=u, kind=CommandKind.ACTUATORS, info=record)
