"""The least-squares multiple-shooting OCP description shared by NMPC and NMHE (thesis §2.2).

An :class:`OcpDescription` is a frozen, backend-independent statement of

.. math::

    \\min_{x_{0..N}, u_{0..N-1}} \\tfrac12 \\sum_{k=0}^{N-1} \\|y_k(x_k, u_k, p_k) - y^r_k\\|^2_{W_k}
        + \\tfrac12 \\|y_e(x_N, p_N) - y^r_N\\|^2_{W_e}

    \\text{s.t.}\\; x_{k+1} = F(x_k, u_k, p_k),\\; x_0 = \\hat x_0 \\text{ (fixed) or free},\\;
        \\underline x \\le x_k \\le \\overline x,\\; \\underline u \\le u_k \\le \\overline u,

where ``F`` is ``rk4_steps`` RK4 steps of the continuous dynamics ``f(x, u, p)`` over ``Ts``,
``W_0`` replaces ``W`` at stage 0 when an initial residual ``y_0`` is given (the NMHE's arrival
cost lives there), and ``p_k`` are online parameters (data, not decision variables). Every backend
minimises exactly this function (acados' scaling of the stage cost by ``Ts`` is undone inside the
acados backend). NMPC (3.1) and NMHE (3.2) are instances built by :mod:`aerolearn.ocp.builders`.
"""

from __future__ import annotations

import enum
import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from aerolearn.errors import ConfigError


class HpipmMode(enum.Enum):
    """HPIPM's interior-point mode (both acados and casadi's HPIPM plugin take it)."""

    #: fewest safeguards, absolute tolerances only
    SPEED_ABS = "speed_abs"
    SPEED = "speed"
    #: acados' default
    BALANCE = "balance"
    ROBUST = "robust"


class Backend(enum.Enum):
    """Solver backend for an OCP."""

    ACADOS = "acados"
    CASADI_RTI = "casadi-rti"
    IPOPT = "ipopt"


class InitialState(enum.Enum):
    """Whether ``x_0`` is fixed to the measured state (NMPC) or a decision variable (NMHE)."""

    FIXED = "fixed"
    FREE = "free"


def _as_matrix(value: np.ndarray | tuple | list, n: int, where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}: expected a finite ({n},) diagonal or ({n}, {n}) matrix")
    if not np.allclose(arr, arr.T) or np.min(np.linalg.eigvalsh(arr)) < -1e-12:
        raise ConfigError(f"{where}: weight matrix must be symmetric positive semi-definite")
    return arr


def _as_bounds(lb, ub, n: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full(n, -np.inf) if lb is None else np.asarray(lb, dtype=float).reshape(-1)
    hi = np.full(n, np.inf) if ub is None else np.asarray(ub, dtype=float).reshape(-1)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ConfigError(f"{where}: bounds must have shape ({n},)")
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
        raise ConfigError(f"{where}: bounds must satisfy lower <= upper and contain no NaN")
    return lo, hi


#: input names of the horizon data, in the order of :meth:`HorizonSymbols.args`
HORIZON_DATA_NAMES = ("P", "Y", "y0", "ye", "W", "W0", "We")


@dataclass(frozen=True)
class HorizonSymbols:
    """The run-time data of a whole horizon as symbols (``casadi.SX`` or ``casadi.MX``), as every
    backend that builds the horizon itself takes them (:meth:`OcpDescription.horizon_symbols`).

    Attributes
    ----------
    P : ``(np, N + 1)`` online parameters of the stages
    Y : ``(ny, N)`` stage references (column 0 unused when stage 0 has its own ``y0``)
    y0, ye : stage-0 ``(ny_0,)`` and terminal ``(ny_e,)`` references
    W, W0, We : stage ``(ny, ny)``, stage-0 ``(ny_0, ny_0)`` and terminal ``(ny_e, ny_e)`` weights
    """

    P: Any
    Y: Any
    y0: Any
    ye: Any
    W: Any
    W0: Any
    We: Any

    def args(self) -> list[Any]:
        """The symbols in the order of :data:`HORIZON_DATA_NAMES`."""
        return [self.P, self.Y, self.y0, self.ye, self.W, self.W0, self.We]


@dataclass(frozen=True, eq=False)
class OcpDescription:
    """A least-squares multiple-shooting OCP; see the module docstring for the formula.

    Attributes
    ----------
    name : identifier (letters, digits, underscore); names generated code
    f : CasADi ``Function f(x[nx], u[nu], p[np]) -> xdot[nx]``, continuous dynamics
    N : number of shooting intervals
    Ts : shooting interval, s
    residual : ``Function y(x, u, p) -> (ny,)``, stage residual
    residual_e : ``Function y_e(x, p) -> (ny_e,)``, terminal residual
    W, W_e : stage and terminal weights, ``(ny,)`` diagonal or ``(ny, ny)``
    residual_0, W_0 : optional stage-0 residual ``y_0(x, u, p)`` and its weight (arrival cost)
    rk4_steps : RK4 steps per shooting interval
    lbx, ubx : state bounds ``(nx,)`` (``-inf``/``inf`` where unbounded), applied at stages 1..N
        (and at 0 when the initial state is free)
    lbu, ubu : input bounds ``(nu,)``
    lbp, ubp : admissible range of the online parameters ``(np,)``; values outside are rejected
    p0 : default online parameter ``(np,)``
    initial_state : :class:`InitialState`
    x_guess, u_guess : default initial guess ``(nx,)``, ``(nu,)`` for every stage
    """

    name: str
    f: ca.Function
    N: int
    Ts: float
    residual: ca.Function
    residual_e: ca.Function
    W: np.ndarray
    W_e: np.ndarray
    residual_0: ca.Function | None = None
    W_0: np.ndarray | None = None
    rk4_steps: int = 2
    lbx: np.ndarray | None = None
    ubx: np.ndarray | None = None
    lbu: np.ndarray | None = None
    ubu: np.ndarray | None = None
    lbp: np.ndarray | None = None
    ubp: np.ndarray | None = None
    p0: np.ndarray | None = None
    initial_state: InitialState = InitialState.FIXED
    x_guess: np.ndarray | None = None
    u_guess: np.ndarray | None = None
    _dims: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ConfigError(f"name: {self.name!r} must be an identifier")
        if not isinstance(self.f, ca.Function) or self.f.n_in() != 3 or self.f.n_out() != 1:
            raise ConfigError("f: expected a CasADi Function f(x, u, p) -> xdot")
        if not (isinstance(self.N, int) and self.N >= 1):
            raise ConfigError(f"N: must be a positive integer, got {self.N!r}")
        if not (self.Ts > 0 and np.isfinite(self.Ts)):
            raise ConfigError(f"Ts: must be positive (s), got {self.Ts!r}")
        if not (isinstance(self.rk4_steps, int) and self.rk4_steps >= 1):
            raise ConfigError(f"rk4_steps: must be a positive integer, got {self.rk4_steps!r}")
        nx, nu, npar = (self.f.size1_in(i) for i in range(3))
        if self.f.size1_out(0) != nx:
            raise ConfigError("f: output size must equal the state size")
        ny = self._check_fun(self.residual, "residual", (nx, nu, npar))
        ny_e = self._check_fun(self.residual_e, "residual_e", (nx, npar))
        if (self.residual_0 is None) != (self.W_0 is None):
            raise ConfigError("residual_0, W_0: give both or neither")
        ny_0 = ny
        if self.residual_0 is not None:
            ny_0 = self._check_fun(self.residual_0, "residual_0", (nx, nu, npar))
        set_ = object.__setattr__
        set_(self, "W", _as_matrix(self.W, ny, "W"))
        set_(self, "W_e", _as_matrix(self.W_e, ny_e, "W_e"))
        set_(self, "W_0", self.W if self.W_0 is None else _as_matrix(self.W_0, ny_0, "W_0"))
        for a, b, n in (("lbx", "ubx", nx), ("lbu", "ubu", nu), ("lbp", "ubp", npar)):
            lo, hi = _as_bounds(getattr(self, a), getattr(self, b), n, f"{a}/{b}")
            set_(self, a, lo)
            set_(self, b, hi)
        for name, n in (("p0", npar), ("x_guess", nx), ("u_guess", nu)):
            v = getattr(self, name)
            v = np.zeros(n) if v is None else np.asarray(v, dtype=float).reshape(-1)
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{name}: expected a finite ({n},) vector")
            set_(self, name, v)
        if not isinstance(self.initial_state, InitialState):
            raise ConfigError("initial_state: expected an InitialState")
        self._dims.update(nx=nx, nu=nu, np=npar, ny=ny, ny_e=ny_e, ny_0=ny_0)

    @staticmethod
    def _check_fun(fun: ca.Function, where: str, sizes: tuple[int, ...]) -> int:
        if not isinstance(fun, ca.Function) or fun.n_in() != len(sizes) or fun.n_out() != 1:
            raise ConfigError(f"{where}: expected a CasADi Function of {len(sizes)} inputs")
        for i, n in enumerate(sizes):
            if fun.size1_in(i) != n or fun.size2_in(i) != 1:
                raise ConfigError(f"{where}: input {i} must be a ({n},) column")
        return int(fun.size1_out(0))

    @property
    def nx(self) -> int:
        """Number of states."""
        return self._dims["nx"]

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self._dims["nu"]

    @property
    def np(self) -> int:
        """Number of online parameters."""
        return self._dims["np"]

    @property
    def ny(self) -> int:
        """Stage residual size."""
        return self._dims["ny"]

    @property
    def ny_e(self) -> int:
        """Terminal residual size."""
        return self._dims["ny_e"]

    @property
    def ny_0(self) -> int:
        """Stage-0 residual size."""
        return self._dims["ny_0"]

    @property
    def has_residual_0(self) -> bool:
        """Whether stage 0 has its own residual."""
        return self.residual_0 is not None

    def stage_residual_0(self) -> ca.Function:
        """The residual used at stage 0 (``residual_0`` or ``residual``)."""
        return self.residual if self.residual_0 is None else self.residual_0

    def stage_symbols(self, sym: Any = ca.SX) -> tuple[Any, Any, Any]:
        """``(x, u, p)``: one stage's state ``(nx,)``, input ``(nu,)`` and online parameter
        ``(np,)`` symbols of type ``sym`` (``casadi.SX`` or ``casadi.MX``), named ``x, u, p``."""
        return sym.sym("x", self.nx), sym.sym("u", self.nu), sym.sym("p", self.np)

    def horizon_symbols(self, sym: Any = ca.SX) -> HorizonSymbols:
        """The horizon's run-time data as symbols of type ``sym`` (see :class:`HorizonSymbols`),
        named as :data:`HORIZON_DATA_NAMES`."""
        N = self.N
        return HorizonSymbols(
            P=sym.sym("P", self.np, N + 1),
            Y=sym.sym("Y", self.ny, N),
            y0=sym.sym("y0", self.ny_0),
            ye=sym.sym("ye", self.ny_e),
            W=sym.sym("W", self.ny, self.ny),
            W0=sym.sym("W0", self.ny_0, self.ny_0),
            We=sym.sym("We", self.ny_e, self.ny_e),
        )

    def horizon_residuals(
        self, xs: Sequence[Any], us: Sequence[Any], h: HorizonSymbols
    ) -> list[tuple[Any, Any]]:
        """The ``N + 1`` weighted residuals ``(y_k - y^r_k, W_k)`` of the whole horizon (stage
        0's own residual and weight, stages ``1..N-1``, the terminal one), for the stage states
        ``xs`` (``N + 1``) and inputs ``us`` (``N``): the cost is ``1/2 sum r^T W r``."""
        N = self.N
        out: list[tuple[Any, Any]] = []
        for k in range(N):
            if k == 0:
                out.append((self.stage_residual_0()(xs[0], us[0], h.P[:, 0]) - h.y0, h.W0))
            else:
                out.append((self.residual(xs[k], us[k], h.P[:, k]) - h.Y[:, k], h.W))
        out.append((self.residual_e(xs[N], h.P[:, N]) - h.ye, h.We))
        return out

    def discrete(self) -> ca.Function:
        """``F(x, u, p) -> x+``: ``rk4_steps`` RK4 steps over ``Ts``."""
        sx = [ca.SX.sym(n, self.f.size1_in(i)) for i, n in enumerate(("x", "u", "p"))]
        h = self.Ts / self.rk4_steps
        xk = sx[0]
        for _ in range(self.rk4_steps):
            k1 = self.f(xk, sx[1], sx[2])
            k2 = self.f(xk + h / 2 * k1, sx[1], sx[2])
            k3 = self.f(xk + h / 2 * k2, sx[1], sx[2])
            k4 = self.f(xk + h * k3, sx[1], sx[2])
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function(f"{self.name}_F", sx, [xk], ["x", "u", "p"], ["xf"])

    def structure_hash(self, extra: str = "") -> str:
        """Hash of everything that changes generated code (not the run-time data)."""
        h = hashlib.sha256()
        funs = [self.f, self.residual, self.residual_e]
        if self.residual_0 is not None:
            funs.append(self.residual_0)
        for fun in funs:
            h.update(fun.serialize().encode())
        h.update(
            repr((self.name, self.N, self.Ts, self.rk4_steps, self.initial_state.value)).encode()
        )
        for b in (self.lbx, self.ubx, self.lbu, self.ubu):
            assert b is not None  # resolved to an array in __post_init__
            h.update(np.isfinite(b).tobytes())
        h.update(extra.encode())
        return h.hexdigest()[:16]
