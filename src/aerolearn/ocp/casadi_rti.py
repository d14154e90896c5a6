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

import enum
import hashlib
import math
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse

from aerolearn.errors import BackendUnavailableError, ConfigError, SolverError
from aerolearn.ocp.acados_loader import hpipm_owner
from aerolearn.ocp.cache import compiled_function
from aerolearn.ocp.info import SolveStatus
from aerolearn.ocp.problem import (
    HORIZON_DATA_NAMES,
    Backend,
    HpipmMode,
    InitialState,
    OcpDescription,
)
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
    N, nx, nu = desc.N, desc.nx, desc.nu
    nw = N * (nx + nu) + nx
    w = ca.SX.sym("w", nw)
    h = desc.horizon_symbols(ca.SX)
    F = desc.discrete()
    xs, us = _stage_slices(desc)
    terms = desc.horizon_residuals([w[i] for i in xs], [w[i] for i in us], h)
    res, wts = [r for r, _ in terms], [Wk for _, Wk in terms]
    dyn = [F(w[xs[k]], w[us[k]], h.P[:, k]) - w[xs[k + 1]] for k in range(N)]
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
        [w, *h.args()],
        [H, g, A, -c, cost],
        ["w", *HORIZON_DATA_NAMES],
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
    nx, nu = desc.nx, desc.nu
    x, u, p = desc.stage_symbols(ca.MX)
    xn = ca.MX.sym("xn", nx)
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
    N, nx, nu = desc.N, desc.nx, desc.nu
    sf = stage_functions(desc)
    H_sp, A_sp = qp_sparsity(desc, sf)
    w = ca.MX.sym("w", N * (nx + nu) + nx)
    hz = desc.horizon_symbols(ca.MX)
    P, Y, y0, ye, W, W0, We = hz.args()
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
        [w, *hz.args()],
        [ca.densify(ca.vertcat(*v)) for v in (hs, gs, as_, bs, [J])],
        ["w", *HORIZON_DATA_NAMES],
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


class _Buffered:
    """A CasADi function evaluated through :meth:`casadi.Function.buffer`: its inputs and outputs
    are fixed float64 arrays of nonzeros (column-major), so an evaluation is one C call with no
    ``DM`` conversions.

    Parameters
    ----------
    fun : the function
    inputs, outputs : arrays to use for some inputs/outputs by name (others are allocated)
    """

    def __init__(
        self,
        fun: ca.Function,
        inputs: dict[str, np.ndarray] | None = None,
        outputs: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.fun = fun
        self._buf, self._eval = fun.buffer()
        self.inputs: dict[str, np.ndarray] = {}
        self.outputs: dict[str, np.ndarray] = {}
        for i, name in enumerate(fun.name_in()):
            a = (inputs or {}).get(name)
            a = np.zeros(fun.nnz_in(i)) if a is None else a
            if a.dtype != np.float64 or a.size != fun.nnz_in(i) or not a.flags.c_contiguous:
                raise SolverError(f"{fun.name()}: input {name} needs {fun.nnz_in(i)} doubles")
            self.inputs[name] = a
            # casadi's stubs require a size argument; numpy's declare the buffer protocol for
            # Python >= 3.12 only
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, name in enumerate(fun.name_out()):
            a = (outputs or {}).get(name)
            a = np.zeros(fun.nnz_out(i)) if a is None else a
            if a.dtype != np.float64 or a.size != fun.nnz_out(i) or not a.flags.c_contiguous:
                raise SolverError(f"{fun.name()}: output {name} needs {fun.nnz_out(i)} doubles")
            self.outputs[name] = a
            self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]  # as set_arg

    def __call__(self) -> int:
        """Evaluate; return the function's return code (0: success)."""
        self._eval()
        return int(self._buf.ret())

    def stats(self) -> dict:
        """The function's statistics of the last evaluation."""
        return self._buf.stats()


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
            lin = compiled_function(lin, f"{desc.name}-{key}")
        self._H_sp, self._A_sp = H_sp, A_sp
        order = [self.options.qp_solver] + [q for q in QpSolver if q is not self.options.qp_solver]
        qp, self.qp_solver = None, None
        for q in order:
            if q is QpSolver.HPIPM and hpipm_owner() == "other":
                # acados' own libhpipm.so is loaded (its private copy could not be made) and
                # would serve casadi's plugin (same soname)
                warnings.warn(
                    "casadi-rti: acados' libhpipm.so is loaded in this process; using a "
                    "fallback QP solver instead of hpipm",
                    RuntimeWarning,
                    stacklevel=2,
                )
                continue
            if ca.has_conic(q.value):
                qp = _make_qp(q, H_sp, A_sp, self.options.qp_max_iter, self.options.hpipm_mode)
                self.qp_solver = q
                break
        if qp is None:
            raise BackendUnavailableError(
                "casadi-rti: no QP solver plugin (hpipm/osqp/qrqp) in casadi"
            )
        d = desc
        self._xs, self._us = _stage_slices(desc)
        nw = H_sp.size1()
        nz = d.N * (d.nx + d.nu)
        # evaluated through an MX wrapper: casadi 3.8.2's HPIPM plugin called through a
        # FunctionBuffer directly solves, but leaves its first solution in the output buffers
        ins = [ca.MX.sym(n, qp.sparsity_in(i)) for i, n in enumerate(qp.name_in())]
        qp = ca.Function(f"{qp.name()}_call", ins, qp.call(ins), qp.name_in(), qp.name_out())
        # the QP reads the linearization's outputs in place; b serves as both lba and uba
        b = np.zeros(A_sp.size1())
        self._qp = _Buffered(qp, inputs={"lba": b, "uba": b})
        qi = self._qp.inputs
        self._lin = _Buffered(
            lin, outputs={"h": qi["h"], "g": qi["g"], "a": qi["a"], "b": qi["lba"]}
        )
        self._w = self._lin.inputs["w"]
        self._Z = self._w[:nz].reshape(d.N, d.nx + d.nu)
        self._lbw = np.empty(nw)
        self._ubw = np.empty(nw)
        self._lbZ = self._lbw[:nz].reshape(d.N, d.nx + d.nu)
        self._ubZ = self._ubw[:nz].reshape(d.N, d.nx + d.nu)
        # the linearization point of the prepared QP (w may change before the feedback)
        self._w_lin = np.empty(nw)
        # H @ dw (the KKT residual) with scipy, sharing the QP's H nonzeros
        self._Hs = scipy.sparse.csc_matrix(
            (np.zeros(H_sp.nnz()), np.asarray(H_sp.row()), np.asarray(H_sp.colind())),
            shape=H_sp.shape,
        )
        self._Hs.data = qi["h"]
        self._prepared = False

    def _reset_backend(self) -> None:
        self._qp.inputs["lam_x0"][:] = 0.0
        self._qp.inputs["lam_a0"][:] = 0.0
        self._prepared = False

    def _close_backend(self) -> None:
        """Drop the QP and linearization functions and their buffers (CasADi frees them)."""
        for name in ("_qp", "_lin", "_w", "_Hs"):
            self.__dict__.pop(name, None)

    def _prepare(self) -> None:
        d = self.desc
        nx, N, nz = d.nx, d.N, d.N * (d.nx + d.nu)
        self._Z[:, :nx] = self.X[:N]
        self._Z[:, nx:] = self.U
        self._w[nz:] = self.X[N]
        li = self._lin.inputs
        # column-major P (np, N+1) and Y (ny, N) are the row-major (N+1, np) and (N, ny)
        li["P"][:] = self.P.ravel()
        li["Y"][:] = self.yref.ravel()
        li["y0"][:] = self.yref_0
        li["ye"][:] = self.yref_e
        li["W"][:] = self.W.ravel(order="F")
        li["W0"][:] = self.W_0.ravel(order="F")
        li["We"][:] = self.W_e.ravel(order="F")
        self._prepared = False
        if self._lin() != 0:
            raise SolverError(f"{d.name}: linearization failed")
        self._lbZ[:, :nx] = self.lbx
        self._lbZ[:, nx:] = self.lbu
        self._ubZ[:, :nx] = self.ubx
        self._ubZ[:, nx:] = self.ubu
        self._lbw[nz:] = self.lbx
        self._ubw[nz:] = self.ubx
        qi = self._qp.inputs
        np.subtract(self._lbw, self._w, out=qi["lbx"])
        np.subtract(self._ubw, self._w, out=qi["ubx"])
        self._w_lin[:] = self._w
        self._prepared = True

    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        d = self.desc
        if not self._prepared:
            self._prepare()
        self._prepared = False
        qi, qo = self._qp.inputs, self._qp.outputs
        w = self._w_lin
        if d.initial_state is InitialState.FIXED:
            s = self._xs[0]
            qi["lbx"][s] = qi["ubx"][s] = self.x0 - w[s]
        self._qp()
        stats = self._qp.stats()
        dw = qo["x"]
        status = SolveStatus.SUCCESS
        if not stats.get("success", False):
            # as acados' RTI does, HPIPM's iteration limit (its status 1) still yields a usable
            # step; rejecting it would leave the iterate, and so the next QP, where it was
            if self.qp_solver is not QpSolver.HPIPM or stats.get("return_status") != 1:
                return SolveStatus.QP_FAILURE, math.nan, math.nan, 1
            status = SolveStatus.MAX_ITER
        if not np.all(np.isfinite(dw)):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        cost = float(self._lin.outputs["J"][0]) + float(qo["cost"][0])
        if not math.isfinite(cost):
            return SolveStatus.NAN_DETECTED, math.nan, math.nan, 1
        qi["lam_x0"][:] = qo["lam_x"]
        qi["lam_a0"][:] = qo["lam_a"]
        kkt = max(float(np.max(np.abs(qi["lba"]))), float(np.max(np.abs(self._Hs @ dw))))
        N, nx, nz = d.N, d.nx, d.N * (d.nx + d.nu)
        w_new = w + dw
        Z = w_new[:nz].reshape(N, nx + d.nu)
        self.X[:N] = Z[:, :nx]
        self.X[N] = w_new[nz:]
        self.U[:] = Z[:, nx:]
        return status, kkt, cost, 1
