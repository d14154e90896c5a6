"""CasADi-only real-time iteration: Gauss-Newton SQP, one structured QP per sample (HPIPM).

The multiple-shooting linearization (Gauss-Newton Hessian ``J^T W J``, gradient, dynamics
Jacobians and residuals) is built by stages (:func:`stage_linearization`): one function for
stage 0 (the arrival cost), one for the middle stages, evaluated over the horizon by a serial
:meth:`casadi.Function.map` (a C loop), and one for the terminal stage, so the generated code
does not grow with ``N``. It is code-generated and compiled with gcc into the cache
(:mod:`aerolearn.ocp.cache`) and called through ctypes with preallocated buffers. Its outputs are
the nonzeros of the QP's block-diagonal ``H`` and block-banded ``A``, concatenated stage by stage
(no dense intermediate). The whole-problem function :func:`linearization` is kept as the test
oracle. The decision vector is ordered ``[x_0, u_0, x_1, ..., x_N]`` and the dynamics rows
``F(x_k, u_k, p_k) - x_{k+1}`` follow the stages, which is the OCP structure that HPIPM
(``casadi.conic("hpipm")``) exploits. ``x_0`` stays a QP variable whose bounds carry the
measured state, so the preparation phase does everything except the QP solve.
"""

from __future__ import annotations

import ctypes
import enum
import hashlib
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse

from aerolearn.errors import BackendUnavailableError, ConfigError, SolverError
from aerolearn.ocp.acados import hpipm_owner
from aerolearn.ocp.cache import compiled_library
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
    """Whole-problem SX linearization (the test oracle of :func:`stage_linearization`).

    ``lin(w, P, Yref, yref_0, yref_e, W, W_0, W_e) -> (H, g, A, b, J)``: ``H`` is the
    Gauss-Newton Hessian, ``g`` the gradient, ``A`` the dynamics Jacobian, ``b`` the negated
    dynamics residual (so that the QP rows read ``A dw = b``) and ``J`` the cost at ``w``. Its
    generated code grows with ``N`` (every stage is unrolled); the solver uses
    :func:`stage_linearization`, which gives the same outputs.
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


#: stage functions with more SX instructions than this stay MX graphs of calls to the model's SX
#: functions and their derivatives (small C functions); smaller ones are expanded to one SX
#: function each (faster to evaluate). gcc's time grows faster than linearly with the size of a
#: C function: the cascade NMHE's expanded stages (14k and 20k instructions) took 46 s of CPU
#: and 1 GB at -O2, its MX stages 2 s and 0.1 GB
EXPAND_MAX_INSTRUCTIONS = 8000


def _nz(m: ca.MX) -> ca.MX:
    """The structural nonzeros of ``m`` as a column, in CasADi's column-major order."""
    return m.nz[:] if m.nnz() else ca.MX(0, 1)


def _maybe_expand(fun: ca.Function) -> ca.Function:
    sx = fun.expand()
    return sx if sx.n_instructions() <= EXPAND_MAX_INSTRUCTIONS else fun


@dataclass(frozen=True)
class StageFunctions:
    """The stage functions of the Gauss-Newton linearization and their block sparsities.

    * ``first(x, u, x+, p, y0, W0) -> (h, g, a, b, J)``: stage 0 (``residual_0`` and ``W_0``);
    * ``stage(x, u, x+, p, y, W) -> (h, g, a, b, J)``: stages ``1..N-1``;
    * ``last(x, p, ye, We) -> (h, g, J)``: the terminal stage.

    ``h`` holds the nonzeros of the stage's Gauss-Newton Hessian block ``J_k^T W_k J_k`` (size
    ``nx + nu``, or ``nx`` at the end), ``g`` the gradient ``J_k^T W_k r_k``, ``a`` the nonzeros
    (column-major) of the stage's column block of the dynamics Jacobian (``[-I 0; F_x F_u]``,
    ``[F_x F_u]`` at stage 0; the terminal block ``-I`` is constant), ``b = x+ - F(x, u, p)``
    and ``J = r^T W r / 2``. In CasADi's column-major storage the nonzeros of the block-banded
    ``H`` and ``A`` of the whole QP are the stages' ``h`` and ``a`` one after the other. Each
    function is an SX function, or, above :data:`EXPAND_MAX_INSTRUCTIONS`, an MX graph of calls
    to the model's functions and their derivatives.

    Attributes
    ----------
    first, stage, last : the functions above
    h_first, h_stage, h_last : sparsity of the Hessian blocks
    a_first, a_stage : sparsity of the dynamics Jacobian's column blocks
    """

    first: ca.Function
    stage: ca.Function
    last: ca.Function
    h_first: ca.Sparsity
    h_stage: ca.Sparsity
    h_last: ca.Sparsity
    a_first: ca.Sparsity
    a_stage: ca.Sparsity


def _rk4_mx(desc: OcpDescription, x: ca.MX, u: ca.MX, p: ca.MX) -> ca.MX:
    """:meth:`OcpDescription.discrete` as an MX graph of calls to ``desc.f``."""
    h = desc.Ts / desc.rk4_steps
    xk = x
    for _ in range(desc.rk4_steps):
        k1 = desc.f(xk, u, p)
        k2 = desc.f(xk + h / 2 * k1, u, p)
        k3 = desc.f(xk + h / 2 * k2, u, p)
        k4 = desc.f(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xk


def stage_functions(desc: OcpDescription) -> StageFunctions:
    """Build the :class:`StageFunctions` of ``desc`` (their size does not depend on ``N``)."""
    nx, nu, npar = desc.nx, desc.nu, desc.np
    x, u, xn = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("xn", nx)
    p = ca.MX.sym("p", npar)
    xu = ca.vertcat(x, u)
    fx = _rk4_mx(desc, x, u, p)
    Jf = ca.jacobian(fx, xu)
    b = xn - fx

    def one(name: str, resfun: ca.Function, ny: int, first: bool):
        y = ca.MX.sym("y", ny)
        Wk = ca.MX.sym("W", ny, ny)
        r = resfun(x, u, p) - y
        Jr = ca.jacobian(r, xu)
        H = ca.mtimes([Jr.T, Wk, Jr])
        g = ca.mtimes([Jr.T, Wk, r])
        cost = 0.5 * ca.dot(r, ca.mtimes(Wk, r))
        a = Jf if first else ca.vertcat(ca.horzcat(-ca.MX.eye(nx), ca.MX(nx, nu)), Jf)
        fun = ca.Function(
            name,
            [x, u, xn, p, y, Wk],
            [_nz(H), g, _nz(a), b, cost],
            ["x", "u", "xn", "p", "y", "W"],
            ["h", "g", "a", "b", "J"],
        )
        return _maybe_expand(fun), H.sparsity(), a.sparsity()

    first, h0, a0 = one(f"{desc.name}_stage0", desc.stage_residual_0(), desc.ny_0, True)
    stage, h1, a1 = one(f"{desc.name}_stage", desc.residual, desc.ny, False)
    ye = ca.MX.sym("ye", desc.ny_e)
    We = ca.MX.sym("We", desc.ny_e, desc.ny_e)
    r = desc.residual_e(x, p) - ye
    Jr = ca.jacobian(r, x)
    He = ca.mtimes([Jr.T, We, Jr])
    last = ca.Function(
        f"{desc.name}_stagee",
        [x, p, ye, We],
        [_nz(He), ca.mtimes([Jr.T, We, r]), 0.5 * ca.dot(r, ca.mtimes(We, r))],
        ["x", "p", "ye", "We"],
        ["h", "g", "J"],
    )
    return StageFunctions(first, stage, _maybe_expand(last), h0, h1, He.sparsity(), a0, a1)


def qp_sparsity(desc: OcpDescription, sf: StageFunctions) -> tuple[ca.Sparsity, ca.Sparsity]:
    """Sparsity of the whole QP's ``H`` (block diagonal) and ``A`` (block banded) by stages."""
    N, nx, nu = desc.N, desc.nx, desc.nu
    nw = N * (nx + nu) + nx
    hr, hc, ar, ac = [], [], [], []
    for k in range(N + 1):
        h_sp = sf.h_first if k == 0 else sf.h_last if k == N else sf.h_stage
        r, c = h_sp.get_triplet()
        off = k * (nx + nu)
        hr += [off + i for i in r]
        hc += [off + j for j in c]
        if k < N:
            a_sp = sf.a_first if k == 0 else sf.a_stage
            r, c = a_sp.get_triplet()
            r0 = 0 if k == 0 else (k - 1) * nx
            ar += [r0 + i for i in r]
            ac += [off + j for j in c]
    ar += [(N - 1) * nx + i for i in range(nx)]
    ac += [N * (nx + nu) + i for i in range(nx)]
    return ca.Sparsity.triplet(nw, nw, hr, hc), ca.Sparsity.triplet(N * nx, nw, ar, ac)


def stage_linearization(desc: OcpDescription) -> tuple[ca.Function, ca.Sparsity, ca.Sparsity]:
    """``(lin, H_sp, A_sp)``: the linearization of :func:`linearization`, computed by stages.

    ``lin(w, P, Yref, yref_0, yref_e, W, W_0, W_e) -> (h, g, a, b, J)`` returns the nonzeros
    ``h`` of ``H`` (sparsity ``H_sp``) and ``a`` of ``A`` (sparsity ``A_sp``) as dense columns,
    so that neither the generated code nor its constants grow with ``N``; ``g``, ``b`` and ``J``
    are :func:`linearization`'s (``DM(H_sp, h)`` is its ``H``, to rounding). The stage functions
    of :func:`stage_functions` are evaluated at stage 0, at the end, and over stages
    ``1..N-1`` by one serial :meth:`casadi.Function.map` (a C loop once generated). ``H``'s and
    ``A``'s nonzeros are the stages' outputs one after the other, with no dense intermediate.
    """
    N, nx, nu, npar = desc.N, desc.nx, desc.nu, desc.np
    sf = stage_functions(desc)
    H_sp, A_sp = qp_sparsity(desc, sf)
    w = ca.MX.sym("w", N * (nx + nu) + nx)
    P = ca.MX.sym("P", npar, N + 1)
    Y = ca.MX.sym("Y", desc.ny, N)
    y0 = ca.MX.sym("y0", desc.ny_0)
    ye = ca.MX.sym("ye", desc.ny_e)
    W = ca.MX.sym("W", desc.ny, desc.ny)
    W0 = ca.MX.sym("W0", desc.ny_0, desc.ny_0)
    We = ca.MX.sym("We", desc.ny_e, desc.ny_e)
    Z = ca.reshape(w[: N * (nx + nu)], nx + nu, N)
    X, U = Z[:nx, :], Z[nx:, :]
    xN = w[N * (nx + nu) :]
    Xn = ca.horzcat(X[:, 1:], xN) if N > 1 else xN
    h0, g0, a0, b0, J0 = sf.first(X[:, 0], U[:, 0], Xn[:, 0], P[:, 0], y0, W0)
    he, ge, Je = sf.last(xN, P[:, N], ye, We)
    hs, gs, as_, bs, J = [h0], [g0], [a0], [b0], J0 + Je
    if N > 1:
        # one C loop over stages 1..N-1: W is shared (reduce_in), the costs summed (reduce_out)
        mapped = sf.stage.map(f"{desc.name}_stages", "serial", N - 1, [5], [4])
        hm, gm, am, bm, Jm = mapped(X[:, 1:], U[:, 1:], Xn[:, 1:], P[:, 1:N], Y[:, 1:], W)
        hs.append(ca.vec(hm))
        gs.append(ca.vec(gm))
        as_.append(ca.vec(am))
        bs.append(ca.vec(bm))
        J = J + Jm
    hs.append(he)
    gs.append(ge)
    as_.append(ca.MX(ca.DM.ones(nx) * -1.0))
    fun = ca.Function(
        f"{desc.name}_lin",
        [w, P, Y, y0, ye, W, W0, We],
        [ca.densify(ca.vertcat(*v)) for v in (hs, gs, as_, bs, [J])],
        ["w", "P", "Y", "y0", "ye", "W", "W0", "We"],
        ["h", "g", "a", "b", "J"],
    )
    return fun, H_sp, A_sp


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


def _input_buffers(fun: ca.Function) -> list[np.ndarray]:
    """Dense column-major buffers of ``fun``'s inputs (columns as 1-D arrays)."""
    bufs = []
    for i in range(fun.n_in()):
        n1, n2 = fun.size_in(i)
        bufs.append(np.zeros(n1) if n2 == 1 else np.zeros((n1, n2), order="F"))
    return bufs


class _Direct:
    """A compiled CasADi function called through ctypes with fixed input and output buffers.

    Inputs are copied into column-major float64 buffers, outputs land in preallocated arrays:
    one C call per evaluation, no CasADi ``DM`` conversions.
    """

    def __init__(self, fun: ca.Function, lib: Path) -> None:
        name = fun.name()
        self._lib = ctypes.CDLL(str(lib))
        cint = ctypes.c_longlong
        sz = [cint() for _ in range(4)]
        work = getattr(self._lib, f"{name}_work")
        work.argtypes = [ctypes.POINTER(cint)] * 4
        if work(*(ctypes.byref(v) for v in sz)) != 0:
            raise SolverError(f"{name}: work-size query failed")
        n_arg, n_res, n_iw, n_w = (int(v.value) for v in sz)
        self.inputs = _input_buffers(fun)
        self.outputs = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self._iw = np.zeros(max(n_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(n_w, 1))
        vp = ctypes.c_void_p
        self._arg = (vp * max(n_arg, fun.n_in()))(*(a.ctypes.data for a in self.inputs))
        self._res = (vp * max(n_res, fun.n_out()))(*(r.ctypes.data for r in self.outputs))
        self._fn = getattr(self._lib, name)
        self._fn.argtypes = [vp, vp, vp, vp, ctypes.c_int]
        self._fn.restype = ctypes.c_int
        self._ptrs = (self._arg, self._res, self._iw.ctypes.data, self._w.ctypes.data, 0)
        self._name = name

    def __call__(self) -> list[np.ndarray]:
        if self._fn(*self._ptrs) != 0:
            raise SolverError(f"{self._name}: evaluation failed")
        return self.outputs


class _Interpreted:
    """The same interface as :class:`_Direct` for an uncompiled CasADi function."""

    def __init__(self, fun: ca.Function) -> None:
        self._fun = fun
        self.inputs = _input_buffers(fun)
        self.outputs = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]

    def __call__(self) -> list[np.ndarray]:
        for dst, val in zip(self.outputs, self._fun(*self.inputs), strict=True):
            dst[:] = np.asarray(ca.DM(val).nonzeros())
        return self.outputs


class CasadiRtiSolver(OcpSolver):
    """RTI in CasADi alone (see the module docstring)."""

    backend = Backend.CASADI_RTI

    def __init__(self, desc: OcpDescription, options: CasadiRtiOptions | None = None) -> None:
        super().__init__(desc)
        self.options = options or CasadiRtiOptions()
        lin, H_sp, A_sp = stage_linearization(desc)
        if self.options.compile:
            # keyed by the function itself: any change of the generated code gets a new library
            key = hashlib.sha256(lin.serialize().encode()).hexdigest()[:16]
            lib = compiled_library(lin, f"{desc.name}-{key}")
            self._lin: _Direct | _Interpreted = _Direct(lin, lib)
        else:
            self._lin = _Interpreted(lin)
        self._H_sp, self._A_sp = H_sp, A_sp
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
        d = desc
        self._xs, self._us = _stage_slices(desc)
        nw = H_sp.size1()
        nz = d.N * (d.nx + d.nu)
        self._w = np.empty(nw)
        self._Z = self._w[:nz].reshape(d.N, d.nx + d.nu)
        self._lbw = np.empty(nw)
        self._ubw = np.empty(nw)
        self._lbZ = self._lbw[:nz].reshape(d.N, d.nx + d.nu)
        self._ubZ = self._ubw[:nz].reshape(d.N, d.nx + d.nu)
        self._lam_x = np.zeros(nw)
        self._lam_a = np.zeros(A_sp.size1())
        # H @ dw (the KKT residual) with scipy; its data is refreshed every step
        self._Hs = scipy.sparse.csc_matrix(
            (np.zeros(H_sp.nnz()), np.asarray(H_sp.row()), np.asarray(H_sp.colind())),
            shape=H_sp.shape,
        )
        self._lin_out = None

    def _reset_backend(self) -> None:
        self._lam_x[:] = 0.0
        self._lam_a[:] = 0.0
        self._lin_out = None

    def _prepare(self) -> None:
        d = self.desc
        nx, N = d.nx, d.N
        w = self._w
        self._Z[:, :nx] = self.X[:N]
        self._Z[:, nx:] = self.U
        w[N * (nx + d.nu) :] = self.X[N]
        lin = self._lin
        w_in, P_in, Y_in, y0_in, ye_in, W_in, W0_in, We_in = lin.inputs
        w_in[:] = w
        P_in[:] = self.P.T
        Y_in[:] = self.yref.T
        y0_in[:] = self.yref_0
        ye_in[:] = self.yref_e
        W_in[:] = self.W
        W0_in[:] = self.W_0
        We_in[:] = self.W_e
        h, g, a, b, J = lin()
        self._lbZ[:, :nx] = self.lbx
        self._lbZ[:, nx:] = self.lbu
        self._ubZ[:, :nx] = self.ubx
        self._ubZ[:, nx:] = self.ubu
        self._lbw[N * (nx + d.nu) :] = self.lbx
        self._ubw[N * (nx + d.nu) :] = self.ubx
        lbw, ubw = self._lbw - w, self._ubw - w
        # the QP's data is copied here: the next prepare() may overwrite the buffers
        self._Hs.data[:] = h
        self._lin_out = (
            w.copy(),
            ca.DM(self._H_sp, h),
            g.copy(),
            ca.DM(self._A_sp, a),
            b.copy(),
            float(J[0]),
            lbw,
            ubw,
        )

    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        d = self.desc
        if self._lin_out is None:
            self._prepare()
        w, H, g, A, b, J, lbw, ubw = self._lin_out
        self._lin_out = None
        if d.initial_state is InitialState.FIXED:
            s = self._xs[0]
            lbw[s] = ubw[s] = self.x0 - w[s]
        sol = self._qp(
            h=H, g=g, a=A, lba=b, uba=b, lbx=lbw, ubx=ubw, lam_x0=self._lam_x, lam_a0=self._lam_a
        )
        stats = self._qp.stats()
        dw = sol["x"].full().ravel()
        if not stats.get("success", False):
            return SolveStatus.QP_FAILURE, math.nan, math.nan, 1
        if not np.all(np.isfinite(dw)):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        w_new = w + dw
        cost = J + float(sol["cost"])
        if not math.isfinite(cost):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        self._lam_x = sol["lam_x"].full().ravel()
        self._lam_a = sol["lam_a"].full().ravel()
        kkt = max(float(np.max(np.abs(b))), float(np.max(np.abs(self._Hs @ dw))))
        N, nx = d.N, d.nx
        Z = w_new[: N * (nx + d.nu)].reshape(N, nx + d.nu)
        self.X[:N] = Z[:, :nx]
        self.X[N] = w_new[N * (nx + d.nu) :]
        self.U[:] = Z[:, nx:]
        return SolveStatus.SUCCESS, kkt, cost, 1
