"""Common run-time interface of every OCP backend (RTI phases, data updates, warm starts).

A solver keeps the run-time data of one :class:`~aerolearn.ocp.problem.OcpDescription`:
references, online parameters, weights, bounds and the current iterate. Setters validate shape
and finiteness and raise :class:`~aerolearn.errors.ShapeError` before anything reaches a solver.
``prepare()`` does everything that does not need the current state (RTI preparation phase),
``feedback(x0)`` everything that does; :meth:`OcpSolver.solve` runs both. A failed step
(non-finite result, QP failure, exception) is reported through :class:`SolveInfo.status` and
leaves the previous iterate in place.

:meth:`OcpSolver.close` (or a ``with`` block) releases the backend's native objects at once (the
acados capsule and library handles, the CasADi functions) instead of whenever the garbage
collector runs; a closed solver raises :class:`~aerolearn.errors.SolverError` when used.
:class:`ClosesSolvers` gives controllers and estimators the same ``close()`` and ``with``.
"""

from __future__ import annotations

import abc
import math
import time

import numpy as np

from aerolearn.errors import ShapeError, SolverError
from aerolearn.ocp.info import SolveInfo, SolveStatus
from aerolearn.ocp.problem import Backend, InitialState, OcpDescription


def as_finite(value: object, shape: tuple[int, ...], where: str) -> np.ndarray:
    """Return ``value`` as a float array of ``shape``; raise :class:`ShapeError` naming ``where``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{where}: not a numeric array") from None
    if arr.shape != shape:
        if arr.size == int(np.prod(shape)) and arr.squeeze().shape == tuple(
            s for s in shape if s != 1
        ):
            arr = arr.reshape(shape)
        else:
            raise ShapeError(f"{where}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ShapeError(f"{where}: contains NaN or inf")
    return arr


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of the small float array ``a`` is finite.

    The same answer as ``np.all(np.isfinite(a))`` at a sixth of its cost for a state vector
    (``np.all`` goes through Python-level wrappers; on the RTI step's hot path it cost ~12 us
    with cold caches against acados' ~0.2 ms).
    """
    return all(map(math.isfinite, a.ravel().tolist()))


def _check_bounds(lo: np.ndarray, hi: np.ndarray, where: str) -> None:
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ShapeError(f"{where}: bounds contain NaN")
    if np.any(lo > hi):
        raise ShapeError(f"{where}: lower bound above upper bound (infeasible)")


class OcpSolver(abc.ABC):
    """Base class of the backends; build one with :func:`aerolearn.ocp.build_solver`."""

    backend: Backend
    #: evaluate the KKT residual and the cost after each feedback (for the solve info); a caller
    #: that never reads them (the tuning sessions' thousands of episodes) turns this off
    late_stats: bool = True

    def __init__(self, desc: OcpDescription) -> None:
        self.desc = desc
        self._fail_next = 0
        self._closed = False
        self._init_data()

    # ------------------------------------------------------------- lifetime
    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has released the backend."""
        return getattr(self, "_closed", False)

    def close(self) -> None:
        """Release the backend's native objects now (idempotent).

        After it, :meth:`prepare`, :meth:`feedback` and :meth:`solve` raise
        :class:`~aerolearn.errors.SolverError`.
        """
        if self.closed:
            return
        self._closed = True
        self._close_backend()

    def __enter__(self) -> OcpSolver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if self.closed:
            raise SolverError(f"{self.desc.name}: the solver was closed")

    # ------------------------------------------------------------------ data
    def _init_data(self) -> None:
        d = self.desc
        # the optional fields of OcpDescription are resolved to arrays in its __post_init__
        assert d.p0 is not None and d.W_0 is not None and d.x_guess is not None
        assert d.u_guess is not None and d.lbx is not None and d.ubx is not None
        assert d.lbu is not None and d.ubu is not None
        self.yref = np.zeros((d.N, d.ny))
        self.yref_0 = np.zeros(d.ny_0)
        self.yref_e = np.zeros(d.ny_e)
        self.P = np.tile(d.p0, (d.N + 1, 1))
        self.W, self.W_0, self.W_e = d.W.copy(), d.W_0.copy(), d.W_e.copy()
        self.lbx, self.ubx = d.lbx.copy(), d.ubx.copy()
        self.lbu, self.ubu = d.lbu.copy(), d.ubu.copy()
        self.X = np.tile(d.x_guess, (d.N + 1, 1))
        self.U = np.tile(d.u_guess, (d.N, 1))
        self.x0 = d.x_guess.copy()
        self._dirty = {"ref", "param", "weight", "bound", "guess"}

    def set_reference(
        self,
        yref: np.ndarray,
        yref_e: np.ndarray | None = None,
        yref_0: np.ndarray | None = None,
    ) -> None:
        """Set stage references ``yref`` (``(ny,)`` for all stages or ``(N, ny)``).

        ``yref_e`` (``(ny_e,)``) is the terminal reference; ``yref_0`` (``(ny_0,)``) the stage-0
        reference when the description has its own stage-0 residual (else ``yref[0]`` is used).
        """
        d = self.desc
        arr = np.asarray(yref, dtype=float)
        if arr.ndim == 1:
            arr = np.tile(as_finite(arr, (d.ny,), "yref"), (d.N, 1))
        self.yref = as_finite(arr, (d.N, d.ny), "yref")
        if yref_e is not None:
            self.yref_e = as_finite(yref_e, (d.ny_e,), "yref_e")
        if yref_0 is not None:
            self.yref_0 = as_finite(yref_0, (d.ny_0,), "yref_0")
        elif not d.has_residual_0:
            self.yref_0 = self.yref[0].copy()
        self._dirty.add("ref")

    def set_parameters(self, p: np.ndarray) -> None:
        """Set online parameters: ``(np,)`` for all stages or ``(N+1, np)``; range ``[lbp, ubp]``."""
        d = self.desc
        if d.np == 0:
            return
        arr = np.asarray(p, dtype=float)
        if arr.ndim == 1:
            arr = np.tile(as_finite(arr, (d.np,), "p"), (d.N + 1, 1))
        arr = as_finite(arr, (d.N + 1, d.np), "p")
        if np.any(arr < d.lbp) or np.any(arr > d.ubp):
            raise ShapeError(f"p: outside the admissible range [{d.lbp}, {d.ubp}]")
        self.P = arr
        self._dirty.add("param")

    def set_weights(
        self,
        W: np.ndarray | None = None,
        W_e: np.ndarray | None = None,
        W_0: np.ndarray | None = None,
    ) -> None:
        """Change the weights at run time (no rebuild); vectors are diagonals."""
        d = self.desc
        for name, val, n in (("W", W, d.ny), ("W_e", W_e, d.ny_e), ("W_0", W_0, d.ny_0)):
            if val is None:
                continue
            arr = np.asarray(val, dtype=float)
            arr = np.diag(arr) if arr.ndim == 1 else arr
            arr = as_finite(arr, (n, n), name)
            if not np.allclose(arr, arr.T) or np.min(np.linalg.eigvalsh(arr)) < -1e-12:
                raise ShapeError(f"{name}: must be symmetric positive semi-definite")
            setattr(self, name, arr)
            if name == "W" and not d.has_residual_0:
                self.W_0 = arr.copy()
        self._dirty.add("weight")

    def set_bounds(
        self,
        lbx: np.ndarray | None = None,
        ubx: np.ndarray | None = None,
        lbu: np.ndarray | None = None,
        ubu: np.ndarray | None = None,
    ) -> None:
        """Change state/input bounds at run time; infinite entries must stay where they were."""
        d = self.desc
        new = {}
        for name, val, n in (
            ("lbx", lbx, d.nx),
            ("ubx", ubx, d.nx),
            ("lbu", lbu, d.nu),
            ("ubu", ubu, d.nu),
        ):
            cur = getattr(self, name)
            if val is None:
                new[name] = cur
                continue
            arr = np.asarray(val, dtype=float).reshape(-1)
            if arr.shape != (n,):
                raise ShapeError(f"{name}: expected shape ({n},), got {arr.shape}")
            if np.any(np.isfinite(arr) != np.isfinite(getattr(d, name))):
                raise ShapeError(f"{name}: which entries are finite must match the description")
            new[name] = arr
        _check_bounds(new["lbx"], new["ubx"], "lbx/ubx")
        _check_bounds(new["lbu"], new["ubu"], "lbu/ubu")
        for k, v in new.items():
            setattr(self, k, v)
        self._dirty.add("bound")

    def set_initial_guess(self, X: np.ndarray | None = None, U: np.ndarray | None = None) -> None:
        """Overwrite the iterate (``X`` ``(N+1, nx)``, ``U`` ``(N, nu)``)."""
        d = self.desc
        if X is not None:
            self.X = as_finite(X, (d.N + 1, d.nx), "X").copy()
        if U is not None:
            self.U = as_finite(U, (d.N, d.nu), "U").copy()
        self._dirty.add("guess")

    def shift(self) -> None:
        """Shift the iterate one stage (warm start of the next sample); the last stage is repeated."""
        self._pull_iterate()
        self.X = np.vstack([self.X[1:], self.X[-1:]])
        self.U = np.vstack([self.U[1:], self.U[-1:]])
        self._dirty.add("guess")

    def set_time_limit(self, ms: float | None) -> bool:
        """Ask the backend to stop one solve after ``ms`` milliseconds (None: no limit).

        Returns whether the backend has such a limit: IPOPT has (``max_wall_time``); acados
        v0.2.2 (the installed wheel; its SQP_RTI does one iteration whose QP is bounded only by
        ``qp_max_iter``) and the casadi-rti QP solvers have none, so a caller measures their solve
        time and counts the overruns (:class:`~aerolearn.control.nmpc.PositionNmpc`'s
        ``solve_budget_ms``).
        """
        if ms is not None and not (ms > 0 and math.isfinite(ms)):
            raise ShapeError(f"time limit: must be a positive number of ms, got {ms!r}")
        return False

    def inject_failure(self, n: int = 1) -> None:
        """Make the next ``n`` feedback calls fail with ``SOLVER_ERROR`` (fault-injection tests)."""
        self._fail_next = int(n)

    def reset(self) -> None:
        """Forget the iterate and the solver memory; run-time data (refs, weights...) is kept."""
        self._check_open()
        d = self.desc
        assert d.x_guess is not None and d.u_guess is not None  # resolved in __post_init__
        self.X = np.tile(d.x_guess, (d.N + 1, 1))
        self.U = np.tile(d.u_guess, (d.N, 1))
        self._dirty.add("guess")
        self._reset_backend()

    # --------------------------------------------------------------- solving
    def prepare(self) -> float:
        """RTI preparation phase (linearization, condensing); returns its wall time in ms."""
        self._check_open()
        t0 = time.perf_counter()
        self._prepare()
        self._t_prep = (time.perf_counter() - t0) * 1e3
        return self._t_prep

    def feedback(self, x0: np.ndarray | None = None) -> SolveInfo:
        """Feedback phase with the current state ``x0`` (``None`` for a free initial state).

        Never raises on a bad state or solver failure: the status says what happened and the
        previous iterate is kept.
        """
        self._check_open()
        d = self.desc
        t_prep = getattr(self, "_t_prep", 0.0)
        self._t_prep = 0.0
        t0 = time.perf_counter()
        if d.initial_state is InitialState.FIXED:
            xa = np.asarray(x0, dtype=float) if x0 is not None else np.full(d.nx, np.nan)
            if xa.shape != (d.nx,) or not all_finite(xa):
                return SolveInfo(SolveStatus.INVALID_INPUT, time_prep_ms=t_prep)
            self.x0 = xa.copy()
        if self._fail_next > 0:
            self._fail_next -= 1
            return SolveInfo(SolveStatus.SOLVER_ERROR, time_prep_ms=t_prep)
        try:
            status, kkt, cost, iters = self._feedback()
        except Exception:
            status, kkt, cost, iters = SolveStatus.SOLVER_ERROR, math.nan, math.nan, 0
        t_fb = (time.perf_counter() - t0) * 1e3
        if status.ok and math.isnan(kkt) and self.late_stats:
            # bookkeeping that is not part of the feedback latency (acados evaluates it on demand)
            kkt, cost = self._late_stats()
        return SolveInfo(status, kkt, t_prep, t_fb, cost, iters)

    def solve(self, x0: np.ndarray | None = None) -> SolveInfo:
        """``prepare()`` followed by ``feedback(x0)``."""
        self._check_open()
        try:
            self.prepare()
        except Exception:
            return SolveInfo(SolveStatus.SOLVER_ERROR)
        return self.feedback(x0)

    def inputs(self) -> np.ndarray:
        """Copy of the current input plan ``U (N, nu)`` (cheaper than :attr:`solution`)."""
        self._pull_iterate()
        return self.U.copy()

    @property
    def solution(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the current iterate ``(X (N+1, nx), U (N, nu))``."""
        self._pull_iterate()
        return self.X.copy(), self.U.copy()

    def objective(self, X: np.ndarray, U: np.ndarray) -> float:
        """The common objective (module docstring of :mod:`aerolearn.ocp.problem`) at ``X, U``."""
        d = self.desc
        J = 0.0
        for k in range(d.N):
            if k == 0:
                r = np.asarray(d.stage_residual_0()(X[0], U[0], self.P[0])).ravel() - self.yref_0
                J += 0.5 * r @ self.W_0 @ r
            else:
                r = np.asarray(d.residual(X[k], U[k], self.P[k])).ravel() - self.yref[k]
                J += 0.5 * r @ self.W @ r
        r = np.asarray(d.residual_e(X[-1], self.P[-1])).ravel() - self.yref_e
        return float(J + 0.5 * r @ self.W_e @ r)

    # -------------------------------------------------------------- backend
    def _pull_iterate(self) -> None:
        """Copy the backend's iterate into ``X, U`` (no-op when they are the master copy)."""
        return None

    def _reset_backend(self) -> None:
        """Reset backend memory (multipliers, QP memory)."""
        return None

    def _close_backend(self) -> None:
        """Free the backend's native objects (called once by :meth:`close`)."""
        return None

    def _late_stats(self) -> tuple[float, float]:
        """``(kkt, cost)`` evaluated after the timed phases (backends that need it)."""
        return math.nan, math.nan

    @abc.abstractmethod
    def _prepare(self) -> None: ...

    @abc.abstractmethod
    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        """Solve with ``self.x0``; update the iterate only on success; return status data."""


class ClosesSolvers:
    """Mixin: ``close()`` and ``with`` for an object that owns solvers.

    ``_solver_attrs`` names the attributes holding :class:`OcpSolver` objects (or None).
    """

    _solver_attrs: tuple[str, ...] = ("solver",)

    def close(self) -> None:
        """Release every owned solver now (see :meth:`OcpSolver.close`); idempotent."""
        for name in self._solver_attrs:
            solver = getattr(self, name, None)
            if solver is not None:
                solver.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
