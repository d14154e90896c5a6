"""Fully converged solve of the same OCP with IPOPT (the reference for the RTI backends)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.ocp.info import SolveStatus
from aerolearn.ocp.problem import Backend, InitialState, OcpDescription
from aerolearn.ocp.solver import OcpSolver


@dataclass(frozen=True)
class IpoptOptions:
    """Options of the IPOPT backend.

    Attributes
    ----------
    tol : IPOPT convergence tolerance
    max_iter : iteration limit
    """

    tol: float = 1e-10
    max_iter: int = 500

    def __post_init__(self) -> None:
        if not (self.tol > 0 and self.max_iter >= 1):
            raise ConfigError("tol/max_iter: must be positive")


class IpoptSolver(OcpSolver):
    """Exact (converged) multiple-shooting NLP solve; ``prepare()`` does nothing."""

    backend = Backend.IPOPT

    def __init__(self, desc: OcpDescription, options: IpoptOptions | None = None) -> None:
        super().__init__(desc)
        self.options = options or IpoptOptions()
        d = desc
        N, nx, nu = d.N, d.nx, d.nu
        Xs = ca.SX.sym("X", nx, N + 1)
        Us = ca.SX.sym("U", nu, N)
        x0 = ca.SX.sym("x0", nx)
        h = d.horizon_symbols(ca.SX)
        F = d.discrete()
        J: ca.SX | int = 0  # the cost, a CasADi expression once the first stage is added
        g: list[ca.SX] = []
        if d.initial_state is InitialState.FIXED:
            g.append(Xs[:, 0] - x0)
        xs, us = [Xs[:, k] for k in range(N + 1)], [Us[:, k] for k in range(N)]
        for r, Wk in d.horizon_residuals(xs, us, h):
            J += 0.5 * ca.dot(r, ca.mtimes(Wk, r))
        g += [F(xs[k], us[k], h.P[:, k]) - xs[k + 1] for k in range(N)]
        w = ca.veccat(Xs, Us)
        par = ca.veccat(x0, *h.args())
        nlp: dict[str, ca.SX | int] = {"x": w, "f": J, "g": ca.vertcat(*g), "p": par}
        opts: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {
                "print_level": 0,
                "tol": self.options.tol,
                "max_iter": self.options.max_iter,
                "sb": "yes",
            },
        }
        self._nlp_def, self._opts = nlp, opts
        self._nlp = ca.nlpsol(f"{d.name}_ipopt", "ipopt", nlp, opts)
        self._ng = int(self._nlp.size1_out("g"))
        self._lam_g = np.zeros(self._ng)

    def _reset_backend(self) -> None:
        self._lam_g[:] = 0.0

    def _close_backend(self) -> None:
        """Drop the IPOPT ``nlpsol`` function (CasADi frees it and IPOPT's memory)."""
        for name in ("_nlp", "_nlp_def"):
            self.__dict__.pop(name, None)

    def set_time_limit(self, ms: float | None) -> bool:
        """IPOPT's ``max_wall_time`` (s) becomes ``ms / 1000`` (the ``nlpsol`` is rebuilt once);
        a solve stopped by it returns its last iterate with ``MAX_ITER``."""
        super().set_time_limit(ms)
        self._check_open()
        opts = {**self._opts, "ipopt": dict(self._opts["ipopt"])}
        if ms is None:
            opts["ipopt"].pop("max_wall_time", None)
        else:
            opts["ipopt"]["max_wall_time"] = ms / 1e3
        self._opts = opts
        self._nlp = ca.nlpsol(f"{self.desc.name}_ipopt", "ipopt", self._nlp_def, opts)
        return True

    def _prepare(self) -> None:
        return None

    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        d = self.desc
        w0 = np.concatenate([self.X.ravel(), self.U.ravel()])
        lbw = np.concatenate([np.tile(self.lbx, d.N + 1), np.tile(self.lbu, d.N)])
        ubw = np.concatenate([np.tile(self.ubx, d.N + 1), np.tile(self.ubu, d.N)])
        if d.initial_state is InitialState.FIXED:
            # x_0 = x0 is an equality constraint; do not bound x_0 by the state bounds (as (3.1d))
            lbw[: d.nx], ubw[: d.nx] = -np.inf, np.inf
        par = np.concatenate(
            [
                self.x0,
                self.P.ravel(),
                self.yref.ravel(),
                self.yref_0,
                self.yref_e,
                self.W.ravel(order="F"),
                self.W_0.ravel(order="F"),
                self.W_e.ravel(order="F"),
            ]
        )
        sol = self._nlp(x0=w0, p=par, lbx=lbw, ubx=ubw, lbg=0, ubg=0, lam_g0=self._lam_g)
        stats = self._nlp.stats()
        w = np.asarray(sol["x"]).ravel()
        iters = int(stats.get("iter_count", 0))
        if not np.all(np.isfinite(w)):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, iters
        rs = stats.get("return_status", "")
        if not stats.get("success", False):
            status = (
                SolveStatus.MAX_ITER
                if rs
                in (
                    "Maximum_Iterations_Exceeded",
                    "Maximum_WallTime_Exceeded",
                    "Maximum_CpuTime_Exceeded",
                )
                else SolveStatus.QP_FAILURE
            )
            if status is SolveStatus.QP_FAILURE:
                return status, math.nan, math.nan, iters
        else:
            status = SolveStatus.SUCCESS
        n_x = d.nx * (d.N + 1)
        self.X = w[:n_x].reshape(d.N + 1, d.nx)
        self.U = w[n_x:].reshape(d.N, d.nu)
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        kkt = float(np.max(np.abs(g))) if g.size else 0.0
        return status, kkt, float(sol["f"]), iters
