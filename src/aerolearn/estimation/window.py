"""The moving-horizon estimator's lifecycle, which both NMHEs specialise.

:class:`MovingHorizonEstimator` owns the window of the last ``M`` samples, the arrival cost
``(xbar_L, pbar_L)``, the estimate and the :class:`~aerolearn.estimation.gating.InnovationGate`,
and runs every sample through the same steps (:meth:`MovingHorizonEstimator.update`):

1. shapes checked (a wrong shape raises :class:`~aerolearn.errors.ShapeError`);
2. a non-finite measurement or command is **skipped** (``skipped = 1``): it never enters the
   window, which is kept, and the estimate is held (SPEC §9: "NMHE skips non-finite measurements
   and keeps a finite, bounded estimate"). A lost sample is a gap, like a frozen one: if the
   gap grows past ``max_age_s`` the gate's age limit resets the estimator (step 4);
3. a frozen sample (:class:`~aerolearn.estimation.gating.FreezeDetector`) is skipped the same way
   and the estimate is not trusted while the freeze lasts;
4. the gate's age limit: a stale window resets the estimator to its prior;
5. the innovation test against the model's one-step prediction (an outlier is replaced by the
   prediction; too many in a row reset the estimator);
6. the window entry is appended; once ``M`` samples are in, the window is solved
   (:func:`solve_window`), and on success the estimate and the arrival cost are taken from it
   and the solver is shifted; a failed solve keeps the previous estimate and re-primes the
   initial guess at the next solve.

A subclass says what a window entry is (:meth:`~MovingHorizonEstimator._entry`), how a sample is
predicted (:meth:`~MovingHorizonEstimator._predicted`), what the window's OCP data are
(:meth:`~MovingHorizonEstimator._window_data`) and what a solved window gives
(:meth:`~MovingHorizonEstimator._accept`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque

import numpy as np

from aerolearn.errors import ShapeError
from aerolearn.estimation.gating import InnovationGate
from aerolearn.interfaces import EstimateOutput
from aerolearn.ocp import OcpSolver, SolveInfo, SolveStatus
from aerolearn.ocp.solver import ClosesSolvers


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


class MovingHorizonEstimator(ClosesSolvers, ABC):
    """The window, arrival cost, gating and reset lifecycle of a moving-horizon estimator.

    A subclass sets ``name``, ``rate_hz``, ``names``, ``solver``, ``prior_p`` (the prior
    estimate, physical units), ``lbp``, ``ubp`` (its bounds) and ``_gate``, then calls
    :meth:`reset`; it implements the hooks named in the module docstring.

    Attributes
    ----------
    M : window length (samples)
    estimate : the current estimate, physical units, inside ``[lbp, ubp]``
    """

    name: str
    rate_hz: float
    names: tuple[str, ...]
    solver: OcpSolver
    prior_p: np.ndarray
    lbp: np.ndarray
    ubp: np.ndarray
    estimate: np.ndarray
    M: int
    _gate: InnovationGate
    _xbar: np.ndarray
    _pbar: np.ndarray

    # ---- the hooks -------------------------------------------------------------------------

    @abstractmethod
    def _restart_prior(self) -> None:
        """Set the arrival cost ``_xbar, _pbar``, the estimate and any extra state to the prior."""

    @abstractmethod
    def _entry(self, meas: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """The window entry of the finite 12-state ``meas`` and the command ``cmd`` (4,)."""

    @abstractmethod
    def _predicted(self, t: float, z: np.ndarray, cmd: np.ndarray) -> tuple[float, np.ndarray]:
        """``(innovation, predicted entry)`` of entry ``z`` at ``t`` (s), with the window's last
        entry as the previous sample (called only when the window has one)."""

    def _appended(self, z: np.ndarray, cmd: np.ndarray) -> None:
        """Called after ``z`` went into the window (e.g. to keep the commands beside it)."""

    @abstractmethod
    def _window_data(
        self, Z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(X0, U0, yref, yref_e, y0)`` of the full window ``Z``: the initial guess (used when
        the solver is not primed) and the references of :meth:`OcpSolver.set_reference`."""

    @abstractmethod
    def _accept(self, X: np.ndarray) -> None:
        """Take the estimate and the arrival cost from the solved window's states ``X``."""

    def _not_full(self, z: np.ndarray) -> None:
        """Called when ``z`` went into a window that is not full yet."""

    def _reported(self, est: np.ndarray) -> np.ndarray:
        """The estimate to report, from the finite ``est`` (default: ``est`` itself)."""
        return est

    def _record_extra(self, record: dict[str, float]) -> None:
        """Add keys to a sample's info ``record`` after the estimate's (default: none)."""

    # ---- the lifecycle ---------------------------------------------------------------------

    def reset(self) -> None:
        """Empty the window and restart from the prior (and forget the gating's history)."""
        self._restart()
        self._gate.clear()

    def _restart(self) -> None:
        """The reset path: empty window, prior arrival cost and estimate, solver warm start gone."""
        self.solver.reset()
        self._z: deque[np.ndarray] = deque(maxlen=self.M)
        self._restart_prior()
        self._primed = False
        self._gate.restarted()  # it must settle again before the gate rejects anything

    def _reset_event(self) -> None:
        self._restart()
        self._gate.reset_event()

    def _innovation(
        self, t: float, z: np.ndarray, cmd: np.ndarray, predicted: bool
    ) -> float | tuple[float, np.ndarray]:
        """The largest normalised innovation of entry ``z`` at ``t`` (0 without a previous
        sample); with ``predicted``, also the predicted entry (``z`` without one)."""
        if not self._z or self._gate.t_last is None:
            return (0.0, z) if predicted else 0.0
        nu, pred = self._predicted(t, z, cmd)
        return (nu, pred) if predicted else nu

    def update(self, t: float, measurement: np.ndarray, command: np.ndarray) -> EstimateOutput:
        """Fold in the 12-state ``measurement`` at ``t`` (s) and the ``command`` (4,)."""
        meas = np.asarray(measurement, dtype=float)
        cmd = np.asarray(command, dtype=float)
        if meas.shape != (12,) or cmd.shape != (4,):
            raise ShapeError(
                f"measurement/command: expected (12,) and (4,), got {meas.shape}, {cmd.shape}"
            )
        if not (np.all(np.isfinite(meas)) and np.all(np.isfinite(cmd))):
            # a lost sample: skipped, the window kept (a long gap resets through the age limit)
            return self._output(SolveInfo(SolveStatus.INVALID_INPUT), skipped=True)
        if self._gate.frozen_sample(t, meas):
            # values stopped changing: skipped (the window is kept), not trusted while it lasts
            return self._output(SolveInfo(SolveStatus.INVALID_INPUT), skipped=True)
        z = self._entry(meas, cmd)
        if self._gate.begin(t):
            self._reset_event()  # a stale window: its samples no longer lie on the OCP's grid
        first = not self._z or self._gate.t_last is None
        nu, z_pred = (0.0, z) if first else self._predicted(t, z, cmd)
        z = self._gate.screen(t, nu, z, z_pred, self._reset_event)
        self._appended(z, cmd)
        self._z.append(z)
        if len(self._z) < self.M:
            self._not_full(z)
            return self._output(SolveInfo(SolveStatus.SUCCESS), skipped=False)
        X0, U0, yref, yref_e, y0 = self._window_data(np.array(self._z))
        if not self._primed:
            self.solver.set_initial_guess(X0, U0)
            self._primed = True
        self.solver.set_reference(yref, yref_e, y0)
        info, X = solve_window(self.solver)
        if X is None:
            self._primed = False
            return self._output(info, skipped=False)
        self._gate.solved()
        self._accept(X)
        self.solver.shift()
        return self._output(info, skipped=False)

    def _output(self, info: SolveInfo, skipped: bool) -> EstimateOutput:
        record = info.as_dict()
        record["skipped"] = 1.0 if skipped else 0.0
        record["ready"] = 1.0 if len(self._z) >= self.M else 0.0
        record |= self._gate.record()
        record["trusted"] = 0.0 if record["frozen"] else record["ready"]
        est = self.estimate if np.all(np.isfinite(self.estimate)) else self.prior_p.copy()
        est = self._reported(est)
        for i, n in enumerate(self.names):
            record[f"est_{n}"] = float(est[i])
        self._record_extra(record)
        return EstimateOutput(params=est.copy(), names=self.names, info=record)
