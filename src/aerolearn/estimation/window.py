"""What every moving-horizon estimator does with a solved window."""

from __future__ import annotations

import numpy as np

from aerolearn.ocp import OcpSolver, SolveInfo, SolveStatus


def solve_window(solver: OcpSolver) -> tuple[SolveInfo, np.ndarray | None]:
    """Solve the window (free initial state) and return ``(info, X)``.

    A failed or non-finite solve is never returned as good: the solver's memory is reset and
    ``X`` is None, with a typed status (``NAN_DETECTED`` when the solver itself reported success).
    """
    info = solver.solve(None)
    X = solver.solution[0] if info.ok else None
    if X is not None and np.all(np.isfinite(X)):
        return info, X
    solver.reset()
    if info.ok:
        info = SolveInfo(
            SolveStatus.NAN_DETECTED,
            time_prep_ms=info.time_prep_ms,
            time_feedback_ms=info.time_feedback_ms,
        )
    return info, None
