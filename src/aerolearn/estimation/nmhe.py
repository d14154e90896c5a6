"""NMHE of thesis §3.4.1.2: moving-horizon estimation of mass and disturbance forces (3.2), (3.7).

Equivalent formulation on aerolearn's world-frame model: the thesis estimates body velocities
``u, v, w`` with ``p, q, r`` fed as data; here the states are the world-frame velocities
``[vx, vy, vz]`` (the same Newton equation, rotated, needs no body rates), the measured inputs are
``[phi, theta, psi, F_z]`` (measured attitude, commanded thrust) and the parameters are ``[m, Fx,
Fy]`` (or ``m`` alone). The OCP is built by :func:`aerolearn.ocp.mhe_ocp` (parameters as augmented
states with a random-walk process noise, see there); weights come from covariances by (3.3),
``W = Sigma^{-1/2}``, with the thesis's numbers as defaults (``psi`` gets the weight of ``phi``). The thesis prints
``W_nu = diag(22.36^2, ...)^(-1/2)``; read literally (``W = diag(1/22.36, ...)``) the measurements
would weigh ~500x less than the arrival cost and the estimator would hardly learn, so the listed
numbers are taken as the inverse standard deviations: ``W_nu = diag(22.36, ...)``, ``W_omega =
diag(0.633, ..., 0.316, ...)``, ``P_L = diag(0.1, 0.1, 0.1, 0.0316, 0.1, 0.1)``; use
:func:`aerolearn.ocp.covariance_weight` to derive weights from covariances instead.
The arrival cost ``(xbar_L, pbar_L)`` starts at ``(0, [1.85, 0.1, 0.1])`` and is updated with
the estimate of the second window node after each solve. Until ``M`` samples have arrived the
prior is returned. Non-finite samples are skipped; the estimate stays finite and inside (3.7).

Gating (:class:`NmheConfig` ``innovation_gate``, ``max_rejections``, ``max_age_s``; the
:class:`~aerolearn.estimation.gating.InnovationGate` that the cascade NMHE shares), once the
estimator has settled (``M`` successful window solves after a start or reset): a sample
whose velocity departs from the model's one-step prediction (from the previous sample, the
previous inputs and the current estimate), or whose attitude jumps from the previous sample, by
more than ``innovation_gate`` of the measurement standard deviations ``1 / W_meas`` is an outlier
and is rejected (``info["rejected"] = 1``). More than ``max_rejections`` rejections in a row mean
that the data really changed: the estimator resets. So does a gap of more than ``max_age_s`` since
the last accepted sample (a stale window). A reset (``info["reset"] = 1``, counted in
``info["resets"]``) empties the window and restarts from the prior; until the window is full
again the estimate is not to be trusted (``info["trusted"] = 0``) and a controller that reads
``trusted`` (:class:`~aerolearn.control.nmpc.PositionNmpc`) flies its nominal parameters.
A frozen measurement (velocity or attitude unchanged beyond the noise over a window,
:class:`~aerolearn.estimation.gating.FreezeDetector`) is skipped and the estimate is not trusted
while it lasts (``info["frozen"]``; onsets counted in ``info["frozen_detections"]``).
The defaults reject nothing in the shipped experiments' flights.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, overload

import casadi as ca
import numpy as np

from aerolearn.config import (
    from_mapping,
    load_toml,
    require,
    require_vector,
)
from aerolearn.estimation.gating import InnovationGate, check_gating
from aerolearn.estimation.window import MovingHorizonEstimator
from aerolearn.models import TRANS_PARAM_NAMES, to_translational, translational_ode
from aerolearn.models.layout import ATT, VEL
from aerolearn.ocp import Backend, build_solver, mhe_ocp

_PRIOR = {"m": 1.85, "Fx": 0.1, "Fy": 0.1}
_W_ARRIVAL = {"m": 0.0316, "Fx": 0.1, "Fy": 0.1}


@dataclass(frozen=True)
class NmheConfig:
    """Configuration of :class:`Nmhe` (defaults: thesis §3.4.1.2; TOML-loadable).

    Attributes
    ----------
    backend : OCP backend
    M : window length (measurements); rate_hz : estimator rate, Hz (OCP interval ``1/rate_hz``)
    rk4_steps : RK4 steps per interval
    estimate : estimated parameters, ``("m", "Fx", "Fy")`` or ``("m",)``
    W_meas : diagonal measurement weight ``W_nu`` of ``[vx, vy, vz, phi, theta, psi, Fz]``
    W_process : diagonal process-noise weight ``W_omega`` of ``[vx, vy, vz, params...]``
    P_arrival_x : diagonal arrival-cost weight of the velocities (the parameters' are
        0.0316 for ``m`` and 0.1 for ``Fx, Fy``)
    prior_x : ``xbar_L``, m/s
    mass_bounds : bounds of ``m``, kg (3.7: 1.35-2.0)
    force_bound : bound of ``|Fx|, |Fy|``, N (3.7: 4)
    mass_prior : arrival-cost prior of ``m`` and the OCP's nominal mass, kg (3.7: 1.85)
    innovation_gate : outlier threshold, in measurement standard deviations ``1 / W_meas``
        (``inf``: no gating)
    max_rejections : consecutive rejections after which the estimator resets
    max_age_s : gap since the last accepted sample after which it resets, s
    """

    backend: Backend = Backend.CASADI_RTI
    M: int = 40
    rate_hz: float = 30.0
    rk4_steps: int = 2
    estimate: tuple[str, ...] = ("m", "Fx", "Fy")
    W_meas: tuple[float, ...] = (22.36,) * 3 + (31.62,) * 3 + (14.14,)
    W_process: tuple[float, ...] = (0.633,) * 3 + (0.316,) * 3
    P_arrival_x: tuple[float, ...] = (0.1,) * 3
    prior_x: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_bounds: tuple[float, float] = (1.35, 2.0)
    force_bound: float = 4.0
    mass_prior: float = _PRIOR["m"]
    innovation_gate: float = 12.0
    max_rejections: int = 5
    max_age_s: float = 0.5

    def __post_init__(self) -> None:
        require(
            0 < self.mass_bounds[0] < self.mass_bounds[1], "mass_bounds", "need 0 < lo < hi (kg)"
        )
        require(self.force_bound > 0, "force_bound", "must be positive (N)")
        require(self.mass_prior > 0, "mass_prior", "must be positive (kg)")
        check_gating(self.innovation_gate, self.max_rejections, self.max_age_s)
        for f, n in (("W_meas", 7), ("W_process", None), ("P_arrival_x", 3)):
            require_vector(getattr(self, f), n, f)
        require(self.M >= 2, "M", "must be >= 2")
        require(self.rate_hz > 0, "rate_hz", "must be positive (Hz)")
        require(
            self.estimate in (("m", "Fx", "Fy"), ("m",)),
            "estimate",
            'use ["m", "Fx", "Fy"] or ["m"]',
        )
        require(len(self.W_meas) == 7 and min(self.W_meas) > 0, "W_meas", "7 positive values")
        require(len(self.W_process) in (6, 3 + len(self.estimate)), "W_process", "3 + n_est values")
        require(min(self.W_process) > 0, "W_process", "positive values")
        require(len(self.P_arrival_x) == 3 and min(self.P_arrival_x) > 0, "P_arrival_x", "3 values")

    @classmethod
    def from_toml(cls, path: str | Path) -> NmheConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


def velocity_ode() -> ca.Function:
    """``f(v[3], u[4], p[4]) -> vdot``: the velocity part of the translational model."""
    v, u, p = ca.SX.sym("v", 3), ca.SX.sym("u", 4), ca.SX.sym("p", 4)
    xdot = translational_ode()(ca.vertcat(ca.SX.zeros(3), v), u, p)
    return ca.Function("velocity", [v, u, p], [xdot[VEL]], ["x", "u", "p"], ["xdot"])


class Nmhe(MovingHorizonEstimator):
    """NMHE (thesis §3.4.1.2) implementing :class:`aerolearn.interfaces.Estimator`.

    The window lifecycle is :class:`~aerolearn.estimation.window.MovingHorizonEstimator`'s; a
    window entry is ``[v (3), attitude (3), F_z]``.
    """

    def __init__(self, config: NmheConfig | None = None, name: str = "nmhe") -> None:
        self.config = c = config or NmheConfig()
        self.name = name
        self.rate_hz = c.rate_hz
        self.names = c.estimate
        self.M = c.M
        ne = len(c.estimate)
        est_idx = tuple(TRANS_PARAM_NAMES.index(n) for n in c.estimate)
        self.bounds = {
            "m": c.mass_bounds,
            "Fx": (-c.force_bound, c.force_bound),
            "Fy": (-c.force_bound, c.force_bound),
        }
        self.lbp = np.array([self.bounds[n][0] for n in c.estimate])
        self.ubp = np.array([self.bounds[n][1] for n in c.estimate])
        prior = {**_PRIOR, "m": c.mass_prior}
        self.prior_p = np.clip([prior[n] for n in c.estimate], self.lbp, self.ubp)
        W_nu = np.diag(c.W_meas)
        W_om = np.diag(np.r_[c.W_process[:3], c.W_process[3 : 3 + ne]])
        P_L = np.diag(np.r_[c.P_arrival_x, [_W_ARRIVAL[n] for n in c.estimate]])
        nominal = np.array([c.mass_prior, 0.0, 0.0, 0.0])
        self.desc = mhe_ocp(
            f"nmhe{ne}",
            velocity_ode(),
            c.M,
            1.0 / c.rate_hz,
            est_idx,
            W_nu,
            W_om,
            P_L,
            (self.lbp, self.ubp),
            nominal,
            rk4_steps=c.rk4_steps,
        )
        self.solver = build_solver(self.desc, c.backend)
        self._vel = velocity_ode()
        self._nominal, self._est_idx = nominal, list(est_idx)
        self._sigma = 1.0 / np.asarray(c.W_meas[:6], dtype=float)
        # the NMHE reads velocity and attitude (a frozen position or rate is no reason to distrust)
        self._gate = InnovationGate(
            c.innovation_gate,
            c.max_rejections,
            c.max_age_s,
            c.M,
            freeze_groups=("velocity", "attitude"),
        )
        self.reset()

    def _restart_prior(self) -> None:
        self._xbar = np.asarray(self.config.prior_x, dtype=float)
        self._pbar = self.prior_p.copy()
        self.estimate = self.prior_p.copy()

    @overload
    def innovation(self, t: float, z: np.ndarray, predicted: Literal[False] = False) -> float: ...

    @overload
    def innovation(
        self, t: float, z: np.ndarray, predicted: Literal[True]
    ) -> tuple[float, np.ndarray]: ...

    def innovation(
        self, t: float, z: np.ndarray, predicted: bool = False
    ) -> float | tuple[float, np.ndarray]:
        """The largest normalised innovation of sample ``z = [v(3), attitude(3), F_z]`` at ``t``.

        Velocity: against the model's prediction from the previous sample with the current
        estimate; attitude: against the previous sample (angles wrapped). In measurement standard
        deviations ``1 / W_meas``; 0 without a previous sample. With ``predicted``, also the
        predicted sample (velocity predicted, attitude held, ``F_z`` of ``z``).
        """
        return self._innovation(t, z, np.zeros(4), predicted)

    def _entry(self, meas: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        v = to_translational(meas)[VEL]
        return np.concatenate([v, meas[ATT], cmd[3:4]])

    def _predicted(self, t: float, z: np.ndarray, cmd: np.ndarray) -> tuple[float, np.ndarray]:
        prev = self._z[-1]
        assert self._gate.t_last is not None
        dt = t - self._gate.t_last
        p = self._nominal.copy()
        p[self._est_idx] = self.estimate
        u = np.concatenate([prev[3:6], prev[6:7]])
        vdot = np.asarray(self._vel(prev[:3], u, p)).reshape(-1)
        v_pred = prev[:3] + dt * vdot
        dv = z[:3] - v_pred
        da = (z[3:6] - prev[3:6] + np.pi) % (2 * np.pi) - np.pi
        nu = float(np.max(np.abs(np.concatenate([dv, da])) / self._sigma))
        return nu, np.concatenate([v_pred, prev[3:6], z[6:7]])

    def _window_data(
        self, Z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        nx, ne = 3, len(self.names)
        X0 = np.column_stack([Z[:, :3], np.tile(self._pbar, (len(Z), 1))])
        U0 = np.column_stack([Z[:-1, 3:], np.zeros((len(Z) - 1, nx + ne))])
        n = len(Z) - 1
        yref = np.column_stack([Z[:n], np.zeros((n, nx + ne))])
        y0 = np.concatenate([yref[0], self._xbar, self._pbar])
        return X0, U0, yref, Z[n, :3], y0

    def _accept(self, X: np.ndarray) -> None:
        nx = 3
        self.estimate = np.clip(X[-1, nx:], self.lbp, self.ubp)
        self._xbar, self._pbar = X[1, :nx].copy(), np.clip(X[1, nx:], self.lbp, self.ubp)
