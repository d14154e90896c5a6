"""12-state NMHE of thesis §3.4.2.2: states and rotor coefficients ``K_F, K_tau`` ((3.8), (3.12)).

The model is :func:`aerolearn.models.rigid_body_ode` of the vehicle with the 12 states
``[x, y, z, u, v, w, phi, theta, psi, p, q, r]`` and the measured inputs ``[Omega_1, Omega_2,
Omega_3, mu]`` (the applied actuator commands); the OCP is :func:`aerolearn.ocp.mhe_ocp` with the
two coefficients as augmented states (random walk), ``M = 30`` measurements at 100 Hz.

Documented choices:

* **Scaling.** The coefficients are estimated in units of their nominal values (``kf = K_F /
  K_F,nom``, ``ktau = K_tau / K_tau,nom``): in N s^2 they are ~1e-6 and the QP's Jacobian entries
  (``Omega^2 / m ~ 5e5``) would ruin its conditioning. Estimates and bounds (3.12) are reported in
  physical units; the prior ``p_L = [5e-6, 3e-7]`` becomes ``[0.730, 0.896]``.
* **Weights.** The thesis defines every weight by (3.3), ``W = Sigma^{-1/2}``, with the true noise
  covariances: here ``W = diag(1 / std)`` from standard deviations. Measurement standard
  deviations default to the W_nu entries of §3.4.2.2 (:data:`THESIS_MEAS_STD`: 0.032 m,
  0.045 m/s, 0.022 rad, 0.224 rad/s for the 12 states; the simulator's cascade sensor noise uses
  the same numbers, but the estimator's tuning is its own configuration) and the thesis's 0.003 rad/s (rotor speeds) and 0.002 rad (tilt) for the inputs; the
  state arrival cost uses the thesis's 0.1. The thesis's state process noise (0.1, 0.14, 0.17 per
  sample) lets the window absorb a 20 % thrust error in the velocity noise instead of the
  coefficients (K_F drifted to its bound at K_tau switches). The simulated plant has no process
  noise (the model is exact: without measurement noise the estimates are exact 1 s after a
  switch), so the defaults are the thesis's values / 500, which leaves room for the discretisation
  error only. The thesis's parameter entries (process 0.89, arrival 0.032) have no meaning in
  N s^2 units; in relative units the arrival and random-walk standard deviations are tuned
  (``param_arrival_std = 0.001``, ``param_process_std = (0.0003, 0.0002)``). What limits the
  estimates is the rate noise (0.224 rad/s): on one lap with the previous tuning, with only that
  noise K_F / K_tau stayed within 5.2 / 5.8 % from 1 s after any switch, with only the
  position/velocity noise within 3.2 / 2.8 %, with only the angle noise within 0.1 / 0.5 %.
  Measured on the full ``nmhe/cascade-square`` run (acados, default seed), relative error from
  1 s after any switch, mean / max: previous tuning (thesis process noise / 50, random walk 0.001,
  arrival 0.032) K_F 1.5 / 7.6 %, K_tau 1.7 / 7.8 %; process / 500 with arrival 0.01: K_F
  0.86 / 3.9 %, K_tau 1.1 / 5.8 %; the defaults (arrival 0.001) K_F 0.72 / 4.0 %, K_tau
  0.74 / 4.8 %, each estimate inside 5 % at most 0.29 s (K_F) / 0.41 s (K_tau) after its switch
  (arrival 0.0005: 0.64 % mean, 0.55 s). A switch of one coefficient still pulls the other off by
  up to 12 % for ~0.3 s (the tail tilt couples K_F into the yaw torque).
* **Input pairing.** The runner passes the command applied *since the previous sample*; it is
  the input of the interval that ends at the new measurement.

A non-finite sample is skipped (``skipped = 1``): the window is kept and the estimate held, as in
the point-mass NMHE (:class:`~aerolearn.estimation.window.MovingHorizonEstimator`; a gap longer
than ``max_age_s`` resets through the age limit). A frozen sample (a state group unchanged beyond the noise over a window,
:class:`~aerolearn.estimation.gating.FreezeDetector`) is skipped, and the estimate is not trusted
while the freeze lasts (``info["frozen"]``, onsets in ``info["frozen_detections"]``).

Gating is the point-mass NMHE's (:class:`~aerolearn.estimation.gating.InnovationGate`, the same
code): the innovation of a sample is its largest departure, over the 12 states, from the model's
one-step prediction (one RK4 step over the time since the previous sample) from the previous sample with
the applied actuator command and the current coefficient estimate, in the measurement standard
deviations ``meas_std`` (angles wrapped). Once the estimator has settled (``M`` successful window
solves after a start or reset) a sample above ``innovation_gate`` is rejected and its prediction
goes into the window (``info["rejected"] = 1``); more than ``max_rejections`` in a row, or a gap
of more than ``max_age_s``, reset the estimator to its prior (``info["reset"]``, ``resets``), and
until the window is full again ``info["trusted"] = 0``: :class:`~aerolearn.control.cascade.CascadeNmpc`
then flies the nominal coefficients (its ``coeffs_nominal`` info key says so). Until ``M`` samples have arrived the prior is returned. The estimate is always
finite and inside (3.12). The info record carries the filtered current state ``xhat_0..xhat_11``
(the measurement until the window is full), which :class:`aerolearn.control.cascade.CascadeNmpc`
can feed back.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, overload

import casadi as ca
import numpy as np

from aerolearn.config import from_mapping, load_toml, require
from aerolearn.estimation.gating import InnovationGate, check_gating
from aerolearn.estimation.window import MovingHorizonEstimator
from aerolearn.models import VehicleParams, load_vehicle, rigid_body_ode, rk4
from aerolearn.models.layout import ATT, STATE
from aerolearn.ocp import Backend, HpipmMode, build_solver, mhe_ocp
from aerolearn.ocp.casadi_rti import CasadiRtiOptions, CasadiRtiSolver, QpSolver
from aerolearn.ocp.solver import OcpSolver

#: names of the estimated parameters
NAMES = ("KF", "Ktau")


#: measurement standard deviations of the 12 states, W_nu of thesis §3.4.2.2 (m, m/s, rad, rad/s)
THESIS_MEAS_STD = (0.032,) * 3 + (0.045,) * 3 + (0.022,) * 3 + (0.224,) * 3


@dataclass(frozen=True)
class CascadeNmheConfig:
    """Configuration of :class:`CascadeNmhe` (defaults: thesis §3.4.2.2; TOML-loadable).

    Attributes
    ----------
    backend : OCP backend
    hpipm_mode : HPIPM mode of the acados backend (SPEED: the same estimates as BALANCE on
        ``nmhe/cascade-square``, 0.78 -> 0.67 ms per step)
    casadi_qp : QP solver of the ``casadi-rti`` backend (QRQP: casadi's HPIPM in "speed" mode
        stops at its iteration limit on about half of these QPs)
    vehicle : shipped parameter set whose model (and nominal coefficients) the NMHE uses
    M : window length (measurements); rate_hz : estimator rate, Hz (OCP interval ``1/rate_hz``)
    rk4_steps : RK4 steps per interval
    meas_std : standard deviations of the measured states (12) and inputs (4), state units,
        rad/s and rad; ``W_nu = diag(1/std)``
    state_process_std : process-noise standard deviations of the 12 states per sample
    param_process_std : random-walk standard deviation of ``K_F, K_tau`` per sample, relative
    state_arrival_std : arrival-cost standard deviation of the 12 states
    param_arrival_std : arrival-cost standard deviation of ``K_F, K_tau``, relative
    prior : ``p_L`` at the start, ``[K_F (N s^2), K_tau (N m s^2)]``
    KF_bounds, Ktau_bounds : (3.12), N s^2 and N m s^2
    noise_states : which of ``[x (12); K_F, K_tau]`` carry process noise (default: all 14, as the
        thesis's 14-entry W_omega)
    innovation_gate : outlier threshold, in measurement standard deviations ``meas_std``
        (``inf``: no gating)
    max_rejections : consecutive rejections after which the estimator resets
    max_age_s : gap since the last accepted sample after which it resets, s
    """

    backend: Backend = Backend.CASADI_RTI
    hpipm_mode: HpipmMode = HpipmMode.SPEED
    casadi_qp: QpSolver = QpSolver.QRQP
    vehicle: str = "tricopter-talon"
    M: int = 30
    rate_hz: float = 100.0
    rk4_steps: int = 1
    meas_std: tuple[float, ...] = (*THESIS_MEAS_STD, 0.003, 0.003, 0.003, 0.002)
    state_process_std: tuple[float, ...] = (0.0002,) * 2 + (0.00028,) * 7 + (0.00034,) * 3
    param_process_std: tuple[float, float] = (0.0003, 0.0002)
    state_arrival_std: tuple[float, ...] = (0.1,) * 12
    param_arrival_std: tuple[float, float] = (0.001, 0.001)
    prior: tuple[float, float] = (5e-6, 3e-7)
    KF_bounds: tuple[float, float] = (4.11e-6, 9.59e-6)
    Ktau_bounds: tuple[float, float] = (2.47e-7, 5.75e-7)
    noise_states: tuple[int, ...] = tuple(range(14))
    innovation_gate: float = 12.0
    max_rejections: int = 5
    max_age_s: float = 0.5

    def __post_init__(self) -> None:
        check_gating(self.innovation_gate, self.max_rejections, self.max_age_s)
        require(self.M >= 2, "M", "must be >= 2")
        require(
            len(set(self.noise_states)) == len(self.noise_states)
            and all(0 <= i < 14 for i in self.noise_states)
            and len(self.noise_states) > 0,
            "noise_states",
            "distinct indices into [x (12); K_F, K_tau]",
        )
        require(self.rate_hz > 0, "rate_hz", "must be positive (Hz)")
        require(self.rk4_steps >= 1, "rk4_steps", "must be >= 1")
        for name, n in (
            ("meas_std", 16),
            ("state_process_std", 12),
            ("param_process_std", 2),
            ("state_arrival_std", 12),
            ("param_arrival_std", 2),
        ):
            vals = getattr(self, name)
            require(len(vals) == n and min(vals) > 0, name, f"{n} positive standard deviations")
        for name in ("KF_bounds", "Ktau_bounds"):
            lo, hi = getattr(self, name)
            require(0 < lo < hi, name, "need 0 < lo < hi")
        require(
            self.KF_bounds[0] <= self.prior[0] <= self.KF_bounds[1]
            and self.Ktau_bounds[0] <= self.prior[1] <= self.Ktau_bounds[1],
            "prior",
            "must lie inside KF_bounds and Ktau_bounds",
        )

    @classmethod
    def from_toml(cls, path: str | Path) -> CascadeNmheConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


def scaled_rigid_body(vehicle: VehicleParams) -> ca.Function:
    """``f(x[12], u[4], p[9])`` with ``p[1], p[2]`` in units of the nominal ``K_F, K_tau``."""
    x, u, p = ca.SX.sym("x", 12), ca.SX.sym("u", 4), ca.SX.sym("p", 9)
    scale = ca.vertcat(1.0, vehicle.KF, vehicle.Ktau, *([1.0] * 6))
    xdot = rigid_body_ode(vehicle)(x, u, p * scale)
    return ca.Function("rigid_body_scaled", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def _rk4_step(ode: ca.Function) -> ca.Function:
    """``F(x, u, [p; h])``: one RK4 step of ``ode`` over ``h`` seconds (:func:`rk4` of the
    time-scaled ``h f`` over a unit interval)."""
    x, u = ca.SX.sym("x", ode.size1_in(0)), ca.SX.sym("u", ode.size1_in(1))
    p, h = ca.SX.sym("p", ode.size1_in(2)), ca.SX.sym("h")
    scaled = ca.Function("scaled", [x, u, ca.vertcat(p, h)], [h * ode(x, u, p)])
    return rk4(scaled, 1.0, name="rk4_step")


class CascadeNmhe(MovingHorizonEstimator):
    """12-state NMHE of ``K_F, K_tau`` (§3.4.2.2), a :class:`aerolearn.interfaces.Estimator`.

    The window lifecycle is :class:`~aerolearn.estimation.window.MovingHorizonEstimator`'s; a
    window entry is the 12-state measurement, with the commands between entries kept beside it;
    :meth:`update`'s ``command`` is the one applied since the previous sample (``[Omega_1..3
    (rad/s), mu (rad)]``).
    """

    def __init__(
        self,
        config: CascadeNmheConfig | None = None,
        name: str = "nmhe",
        vehicle: VehicleParams | None = None,
    ) -> None:
        self.config = c = config or CascadeNmheConfig()
        self.name = name
        self.rate_hz = c.rate_hz
        self.names = NAMES
        self.M = c.M
        self.vehicle = v = vehicle or load_vehicle(c.vehicle)
        self.nominal = np.array([v.KF, v.Ktau])
        self.bounds = {"KF": c.KF_bounds, "Ktau": c.Ktau_bounds}
        self.lbp = np.array([c.KF_bounds[0], c.Ktau_bounds[0]])
        self.ubp = np.array([c.KF_bounds[1], c.Ktau_bounds[1]])
        self.prior_p = np.asarray(c.prior, dtype=float)
        self._noise = c.noise_states
        std_o = np.r_[c.state_process_std, c.param_process_std][list(self._noise)]
        std_a = np.r_[c.state_arrival_std, c.param_arrival_std]
        self.desc = mhe_ocp(
            "cascade_nmhe",
            scaled_rigid_body(v),
            c.M,
            1.0 / c.rate_hz,
            (1, 2),
            1.0 / np.asarray(c.meas_std, float),
            1.0 / std_o,
            1.0 / std_a,
            (self.lbp / self.nominal, self.ubp / self.nominal),
            np.array([v.mass, 1.0, 1.0, 0, 0, 0, 0, 0, 0]),
            rk4_steps=c.rk4_steps,
            noise_idx=self._noise,
        )
        if Backend(c.backend) is Backend.CASADI_RTI:
            # casadi's HPIPM (mode "speed") often stops at its iteration limit on this QP
            qp = CasadiRtiOptions(qp_solver=QpSolver(c.casadi_qp))
            self.solver: OcpSolver = CasadiRtiSolver(self.desc, qp)
        else:
            self.solver = build_solver(self.desc, c.backend, c.hpipm_mode)
        self._predict = _rk4_step(scaled_rigid_body(v))
        self._p_model = np.array([v.mass, 1.0, 1.0, 0, 0, 0, 0, 0, 0])
        self._sigma = np.asarray(c.meas_std[STATE], dtype=float)
        self._gate = InnovationGate(c.innovation_gate, c.max_rejections, c.max_age_s, c.M)
        self.reset()

    def _restart_prior(self) -> None:
        """The prior arrival cost (``xbar_L = 0``) and estimate; the commands' window emptied."""
        self._u: deque[np.ndarray] = deque(maxlen=self.M - 1)
        self._xbar = np.zeros(12)
        self._pbar = self.prior_p / self.nominal
        self.estimate = self.prior_p.copy()
        self.xhat = np.zeros(12)

    @overload
    def innovation(
        self, t: float, z: np.ndarray, command: np.ndarray, predicted: Literal[False] = False
    ) -> float: ...

    @overload
    def innovation(
        self, t: float, z: np.ndarray, command: np.ndarray, predicted: Literal[True]
    ) -> tuple[float, np.ndarray]: ...

    def innovation(
        self, t: float, z: np.ndarray, command: np.ndarray, predicted: bool = False
    ) -> float | tuple[float, np.ndarray]:
        """The largest normalised innovation of the 12-state sample ``z`` at ``t`` (s).

        Against the one-step RK4 prediction from the previous sample with ``command`` (the
        actuators applied since then) and the current estimate, in standard deviations
        ``meas_std`` (angles wrapped); 0 without a previous sample. With ``predicted``, also the
        prediction.
        """
        return self._innovation(t, z, command, predicted)

    def _entry(self, meas: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        return meas

    def _predicted(self, t: float, z: np.ndarray, cmd: np.ndarray) -> tuple[float, np.ndarray]:
        prev = self._z[-1]
        assert self._gate.t_last is not None
        p = self._p_model.copy()
        p[1:3] = self.estimate / self.nominal
        h = t - self._gate.t_last
        pred = np.asarray(self._predict(prev, cmd, np.r_[p, h])).reshape(-1)
        d = z - pred
        d[ATT] = (d[ATT] + np.pi) % (2 * np.pi) - np.pi
        return float(np.max(np.abs(d) / self._sigma)), pred

    def _appended(self, z: np.ndarray, cmd: np.ndarray) -> None:
        if self._z:
            self._u.append(cmd)

    def _not_full(self, z: np.ndarray) -> None:
        self.xhat = z.copy()

    def _window_data(
        self, Z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        U = np.array(self._u)
        n = len(Z) - 1
        X0 = np.column_stack([Z, np.tile(self._pbar, (n + 1, 1))])
        U0 = np.column_stack([U, np.zeros((n, len(self._noise)))])
        yref = np.column_stack([Z[:n], U, np.zeros((n, len(self._noise)))])
        return X0, U0, yref, Z[n], np.concatenate([yref[0], self._xbar, self._pbar])

    def _accept(self, X: np.ndarray) -> None:
        lo, hi = self.lbp / self.nominal, self.ubp / self.nominal
        self.estimate = np.clip(X[-1, 12:], lo, hi) * self.nominal
        self.xhat = X[-1, STATE].copy()
        self._xbar, self._pbar = X[1, STATE].copy(), np.clip(X[1, 12:], lo, hi)

    def _reported(self, est: np.ndarray) -> np.ndarray:
        return np.clip(est, self.lbp, self.ubp)

    def _record_extra(self, record: dict[str, float]) -> None:
        for i in range(12):
            record[f"xhat_{i}"] = float(self.xhat[i])
