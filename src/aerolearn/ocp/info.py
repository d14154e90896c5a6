"""Typed per-step solver information (status, residual, times, cost)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class SolveStatus(enum.IntEnum):
    """Outcome of one solver call, common to every backend (logged as its int code)."""

    SUCCESS = 0
    #: maximum number of iterations reached (an RTI step always does exactly one: not a failure)
    MAX_ITER = 1
    #: the QP subproblem failed (infeasible, or the QP solver gave up)
    QP_FAILURE = 2
    #: NaN/inf detected in the iterate, the cost or the returned solution
    NAN_DETECTED = 3
    #: an input (state, parameter, reference, bound) was rejected before calling the solver
    INVALID_INPUT = 4
    #: the backend failed in another way (exception, unknown code, injected failure)
    SOLVER_ERROR = 5

    @property
    def ok(self) -> bool:
        """Whether the solution may be applied."""
        return self in (SolveStatus.SUCCESS, SolveStatus.MAX_ITER)


#: keys of :meth:`SolveInfo.as_dict`, in order
INFO_KEYS = (
    "status",
    "kkt",
    "time_prep_ms",
    "time_feedback_ms",
    "solve_time_ms",
    "cost",
    "iterations",
    "fallback",
)


@dataclass(frozen=True)
class SolveInfo:
    """Information about one solver step.

    Attributes
    ----------
    status : :class:`SolveStatus`
    kkt : KKT / residual norm (inf-norm of the stationarity, equality and inequality residuals)
    time_prep_ms : preparation-phase wall time, ms
    time_feedback_ms : feedback-phase wall time, ms (the latency between x0 and u0)
    cost : objective value of the returned iterate (NaN when unavailable)
    iterations : SQP (or interior-point) iterations
    fallback : whether the caller applied a fallback instead of this solution
    """

    status: SolveStatus
    kkt: float = math.nan
    time_prep_ms: float = 0.0
    time_feedback_ms: float = 0.0
    cost: float = math.nan
    iterations: int = 0
    fallback: bool = False

    @property
    def solve_time_ms(self) -> float:
        """Total time (preparation + feedback), ms."""
        return self.time_prep_ms + self.time_feedback_ms

    @property
    def ok(self) -> bool:
        """Whether the solution may be applied."""
        return self.status.ok

    def as_dict(self) -> dict[str, float]:
        """Flat record with the stable keys :data:`INFO_KEYS` (status as its int code)."""
        return {
            "status": float(int(self.status)),
            "kkt": float(self.kkt),
            "time_prep_ms": float(self.time_prep_ms),
            "time_feedback_ms": float(self.time_feedback_ms),
            "solve_time_ms": float(self.solve_time_ms),
            "cost": float(self.cost),
            "iterations": float(self.iterations),
            "fallback": 1.0 if self.fallback else 0.0,
        }
