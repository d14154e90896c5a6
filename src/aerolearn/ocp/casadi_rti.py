"""CasADi-only real-time iteration: Gauss-Newton SQP, one structured QP per sample (HPIPM).

The whole multiple-shooting linearization (Gauss-Newton Hessian ``J^T W J``, gradient, dynamics
Jacobians and residuals) is a single SX :class:`casadi.Function` of the iterate and of all run-time
data (parameters, references, weights), optionally code-generated and compiled with gcc into the
cache (:mod:`aerolearn.ocp.cache`). The decision vector is ordered ``[x_0, u_0, x_1, ..., x_N]``
and the dynamics rows ``F(x_k, u_k, p_k) - x_{k+1}`` follow the stages, which is the OCP structure
that HPIPM (``casadi.conic("hpipm")``) exploits. ``x_0`` stays a QP variable whose bounds carry the
measured state, so the preparation phase does everything except the QP solve.
"""

from __future__ import annotations

import enum
import math
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from aerolearn.errors import BackendUnavailableError, ConfigError
from aerolearn.ocp.acados import hpipm_owner
from aerolearn.ocp.cache import compiled_function
from aerolearn.ocp.info import SolveStatus
from aerolearn.ocp.problem import Backend, HpipmMode, InitialState, OcpDescription
from aerolearn.ocp.solver import OcpSolver


class QpSolver(enum.Enum):
    """QP solver used by the CasADi RTI (plugins of ``casadi.conic``)."""

    HPIPM = "hpipm"
    QRQP = "qrqp"
    OSQP = "osqp"


@dataclass(frozen=True)
class CasadiRtiOptions:
    """Options of the CasADi RTI backend.

    Attributes
    ----------
    qp_solver : preferred QP solver; when its plugin is missing the others are tried in order
    compile : code-generate and gcc-compile the linearization (cached by problem hash)
    qp_max_iter : QP iteration limit
    hpipm_mode : HPIPM's mode
    """

    qp_solver: QpSolver = QpSolver.HPIPM
    compile: bool = True
    qp_max_iter: int = 100
    hpipm_mode: HpipmMode = HpipmMode.SPEED

    def __post_init__(self) -> None:
        if not isinstance(self.qp_solver, QpSolver):
            raise ConfigError("qp_solver: expected a QpSolver")
        if self.qp_max_iter < 1:
            raise ConfigError("qp_max_iter: must be >= 1")
        if not isinstance(self.hpipm_mode, HpipmMode):
            raise ConfigError("hpipm_mode: expected an HpipmMode")


def _stage_slices(desc: OcpDescription) -> tuple[list[slice], list[slice]]:
    nx, nu = desc.nx, desc.nu
    xs = [slice(k * (nx + nu), k * (nx + nu) + nx) for k in range(desc.N + 1)]
    us = [slice(k * (nx + nu) + nx, (k + 1) * (nx + nu)) for k in range(desc.N)]
    return xs, us


def linearization(desc: OcpDescription) -> ca.Function:
    """``lin(w, P, Yref, yref_0, yref_e, W, W_0, W_e) -> (H, g, A, b, J)`` of the whole OCP.

    ``H`` is the Gauss-Newton Hessian, ``g`` the gradient, ``A`` the dynamics Jacobian, ``b`` the
    negated dynamics residual (so that the QP rows read ``A dw = b``) and ``J`` the cost at ``w``.
    """
    N, nx, nu, npar = desc.N, desc.nx, desc.nu, desc.np
    nw = N * (nx + nu) + nx
    w = ca.SX.sym("w", nw)
    P = ca.SX.sym("P", npar, N + 1)
    Y = ca.SX.sym("Y", desc.ny, N)
    y0 = ca.SX.sym("y0", desc.ny_0)
    ye = ca.SX.sym("ye", desc.ny_e)
    W = ca.SX.sym("W", desc.ny, desc.ny)
    W0 = ca.SX.sym("W0", desc.ny_0, desc.ny_0)
    We = ca.SX.sym("We", desc.ny_e, desc.ny_e)
    F = desc.discrete()
    xs, us = _stage_slices(desc)
    res, wts, dyn = [], [], []
    for k in range(N):
        xk, uk = w[xs[k]], w[us[k]]
        if k == 0:
            res.append(desc.stage_residual_0()(xk, uk, P[:, 0]) - y0)
            wts.append(W0)
        else:
            res.append(desc.residual(xk, uk, P[:, k]) - Y[:, k])
            wts.append(W)
        dyn.append(F(xk, uk, P[:, k]) - w[xs[k + 1]])
    res.append(desc.residual_e(w[xs[N]], P[:, N]) - ye)
    wts.append(We)
    r = ca.vertcat(*res)
    Jr = ca.jacobian(r, w)
    Wb = ca.diagcat(*wts)
    # W is symmetric: J^T W J is assembled blockwise so the sparsity stays block diagonal
    H = ca.mtimes([Jr.T, Wb, Jr])
    g = ca.mtimes([Jr.T, Wb, r])
    cost = 0.5 * ca.dot(r, ca.mtimes(Wb, r))
    c = ca.vertcat(*dyn)
    A = ca.jacobian(c, w)
    return ca.Function(
        f"{desc.name}_lin",
        [w, P, Y, y0, ye, W, W0, We],
        [H, g, A, -c, cost],
        ["w", "P", "Y", "y0", "ye", "W", "W0", "We"],
        ["H", "g", "A", "b", "J"],
    )


def _make_qp(
    qp: QpSolver,
    H: ca.Sparsity,
    A: ca.Sparsity,
    max_iter: int,
    hpipm_mode: HpipmMode = HpipmMode.SPEED,
) -> ca.Function:
    opts: dict = {"error_on_fail": False, "print_time": False}
    if qp is QpSolver.HPIPM:
        opts["hpipm"] = {"iter_max": max_iter, "mode": hpipm_mode.value}
    elif qp is QpSolver.OSQP:
        opts["osqp"] = {
            "verbose": False,
            "max_iter": 50 * max_iter,
            "eps_abs": 1e-8,
            "eps_rel": 1e-8,
            "polish": True,
        }
        opts["warm_start_primal"] = True
    else:
        opts["print_iter"] = False
        opts["print_header"] = False
        opts["max_iter"] = 10 * max_iter
    return ca.conic(f"qp_{qp.value}", qp.value, {"h": H, "a": A}, opts)


class CasadiRtiSolver(OcpSolver):
    """RTI in CasADi alone (see the module docstring)."""

    backend = Backend.CASADI_RTI

    def __init__(self, desc: OcpDescription, options: CasadiRtiOptions | None = None) -> None:
        super().__init__(desc)
        self.options = options or CasadiRtiOptions()
        lin = linearization(desc)
        if self.options.compile:
            lin = compiled_function(lin, desc.structure_hash("casadi-rti-lin"))
        self._lin = lin
        H_sp, A_sp = lin.sparsity_out(0), lin.sparsity_out(2)
        order = [self.options.qp_solver] + [q for q in QpSolver if q is not self.options.qp_solver]
        self._qp, self.qp_solver = None, None
        for q in order:
            if q is QpSolver.HPIPM and hpipm_owner() == "other":
                # acados' libhpipm.so is loaded and would serve casadi's plugin (same soname)
                warnings.warn(
                    "casadi-rti: acados is loaded in this process; using a fallback QP "
                    "solver instead of hpipm",
                    RuntimeWarning,
                    stacklevel=2,
                )
                continue
            if ca.has_conic(q.value):
                self._qp = _make_qp(
                    q, H_sp, A_sp, self.options.qp_max_iter, self.options.hpipm_mode
                )
                self.qp_solver = q
                break
        if self._qp is None:
            raise BackendUnavailableError(
                "casadi-rti: no QP solver plugin (hpipm/osqp/qrqp) in casadi"
            )
        self._xs, self._us = _stage_slices(desc)
        nw = lin.size1_in(0)
        self._lbw = np.empty(nw)
        self._ubw = np.empty(nw)
        self._lam_x = np.zeros(nw)
        self._lam_a = np.zeros(lin.size1_out(2))
        self._lin_out = None

    def _w(self) -> np.ndarray:
        d = self.desc
        parts = []
        for k in range(d.N):
            parts += [self.X[k], self.U[k]]
        parts.append(self.X[d.N])
        return np.concatenate(parts)

    def _reset_backend(self) -> None:
        self._lam_x[:] = 0.0
        self._lam_a[:] = 0.0
        self._lin_out = None

    def _prepare(self) -> None:
        d = self.desc
        w = self._w()
        out = self._lin(
            w, self.P.T, self.yref.T, self.yref_0, self.yref_e, self.W, self.W_0, self.W_e
        )
        for k in range(d.N + 1):
            self._lbw[self._xs[k]] = self.lbx
            self._ubw[self._xs[k]] = self.ubx
            if k < d.N:
                self._lbw[self._us[k]] = self.lbu
                self._ubw[self._us[k]] = self.ubu
        lbw, ubw = self._lbw - w, self._ubw - w
        self._lin_out = (w, out, lbw, ubw)

    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        d = self.desc
        if self._lin_out is None:
            self._prepare()
        w, (H, g, A, b, J), lbw, ubw = self._lin_out
        self._lin_out = None
        if d.initial_state is InitialState.FIXED:
            s = self._xs[0]
            lbw[s] = ubw[s] = self.x0 - w[s]
        sol = self._qp(
            h=H, g=g, a=A, lba=b, uba=b, lbx=lbw, ubx=ubw, lam_x0=self._lam_x, lam_a0=self._lam_a
        )
        stats = self._qp.stats()
        dw = np.asarray(sol["x"]).ravel()
        if not stats.get("success", False):
            return SolveStatus.QP_FAILURE, math.nan, math.nan, 1
        if not np.all(np.isfinite(dw)):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        w_new = w + dw
        cost = float(J) + float(sol["cost"])
        if not math.isfinite(cost):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        self._lam_a = np.asarray(sol["lam_a"]).ravel()
        kkt = max(float(np.max(np.abs(np.asarray(b)))), float(np.max(np.abs(np.asarray(H @ dw)))))
        for k in range(d.N):
            self.X[k] = w_new[self._xs[k]]
            self.U[k] = w_new[self._us[k]]
        self.X[d.N] = w_new[self._xs[d.N]]
        return SolveStatus.SUCCESS, kkt, cost, 1
