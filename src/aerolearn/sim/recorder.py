"""The flight's log rows, preallocated, one per controller event."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from aerolearn.interfaces import (
    EstimateOutput,
    RefSample,
)
from aerolearn.log import TRUTH_NAMES, Log


class Recorder:
    """Preallocated log rows, one per controller event."""

    def __init__(self, n_log: int):
        self.n_log = n_log
        self.rows: dict[str, np.ndarray] = {
            "t": np.full(n_log, np.nan),
            "state": np.full((n_log, 12), np.nan),
            "meas": np.full((n_log, 12), np.nan),
            "ref_pos": np.full((n_log, 3), np.nan),
            "ref_vel": np.full((n_log, 3), np.nan),
            "ref_yaw": np.full(n_log, np.nan),
            "command": np.full((n_log, 4), np.nan),
            "actuators": np.full((n_log, 4), np.nan),
            "truth": np.full((n_log, len(TRUTH_NAMES)), np.nan),
        }
        self.est_rows: np.ndarray | None = None
        self.est_names: tuple[str, ...] = ()
        self.ctrl_cols: dict[str, np.ndarray] = {}
        self.est_cols: dict[str, np.ndarray] = {}
        #: per row: the step's measured computation time (ms, NaN where the controller did not
        #: run or was not timed), the time until its command applied (ms, whole ticks, NaN where
        #: skipped) and whether the event was skipped (1.0) because the controller was busy
        self.compute = {
            "compute_ms": np.full(n_log, np.nan),
            "compute_latency_ms": np.full(n_log, np.nan),
            "compute_skipped": np.zeros(n_log),
        }
        self.n = 0

    @property
    def full(self) -> bool:
        return self.n >= self.n_log

    def first_estimate(self, estimate: EstimateOutput) -> None:
        """Allocate the estimate's columns from its names (the first estimate only)."""
        if self.est_rows is None:
            self.est_names = tuple(estimate.names)
            self.est_rows = np.full((self.n_log, len(self.est_names)), np.nan)

    @staticmethod
    def _put(cols: dict[str, np.ndarray], info: Mapping[str, float], i: int, n_log: int) -> None:
        for key, val in info.items():
            if key not in cols:
                cols[key] = np.full(n_log, np.nan)
            cols[key][i] = val

    def record(
        self,
        t: float,
        x: np.ndarray,
        meas: np.ndarray,
        ref: RefSample,
        cmd: np.ndarray,
        actuators: np.ndarray,
        truth: tuple[float, ...],
        info: Mapping[str, float],
        estimate: EstimateOutput | None,
    ) -> None:
        """Write the next row: time ``t`` (s), true state, measurement, reference sample, command,
        actuators, the true effects (:data:`~aerolearn.log.TRUTH_NAMES`), the controller's info
        and the estimate (None: none yet)."""
        i, r = self.n, self.rows
        r["t"][i] = t
        r["state"][i] = x
        r["meas"][i] = meas
        r["ref_pos"][i] = ref.pos[0]
        r["ref_vel"][i] = ref.vel[0]
        r["ref_yaw"][i] = ref.yaw[0]
        r["command"][i] = cmd
        r["actuators"][i] = actuators
        r["truth"][i] = truth
        self._put(self.ctrl_cols, info, i, self.n_log)
        if estimate is not None and self.est_rows is not None:
            self.est_rows[i] = estimate.params
            self._put(self.est_cols, estimate.info, i, self.n_log)
        self.n += 1

    def timing(self, compute_ms: float, latency_ms: float, skipped: bool) -> None:
        """The computation timing of the row just recorded."""
        i, c = self.n - 1, self.compute
        c["compute_ms"][i] = compute_ms
        c["compute_latency_ms"][i] = latency_ms
        c["compute_skipped"][i] = 1.0 if skipped else 0.0

    def to_log(self, meta: dict[str, Any]) -> Log:
        """The :class:`~aerolearn.log.Log` of the rows written so far, with ``meta``."""
        n, r = self.n, self.rows
        ctrl = {k: v[:n] for k, v in self.ctrl_cols.items()}
        ctrl.update({k: v[:n] for k, v in self.compute.items()})
        return Log(
            **{k: v[:n] for k, v in r.items()},
            estimate=(self.est_rows[:n] if self.est_rows is not None else np.zeros((n, 0))),
            ctrl=ctrl,
            est={k: v[:n] for k, v in self.est_cols.items()},
            meta=meta,
        )
