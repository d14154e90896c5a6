"""Measurement gating shared by the moving-horizon estimators (one implementation for all).

An estimator computes, for each new sample, its largest normalised *innovation* (how far the
sample departs from the model's prediction, in measurement standard deviations) and asks an
:class:`InnovationGate` what to do with it:

* once the estimator has *settled* (``settle`` successful window solves after a start or reset;
  gating against the first solves from a poor prior would replace good samples by bad
  predictions), a sample above ``threshold`` is an outlier and is rejected: the estimator puts
  its prediction in the window instead, which keeps the window on its time grid;
* more than ``max_rejections`` rejections in a row mean that the data really changed, and a gap
  of more than ``max_age_s`` since the last accepted sample means a stale window: the estimator
  resets (empties its window and restarts from its prior) and is not to be trusted until the
  window is full again.

The gate keeps the counters and the per-sample event record (``rejected``, ``reset``,
``innovation``, the cumulative ``resets``) that the estimators log.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

import numpy as np

from aerolearn.config import require, require_int, require_positive


class Verdict(enum.Enum):
    """What to do with a sample."""

    ACCEPT = "accept"
    #: an outlier: replace it by the model's prediction
    REJECT = "reject"
    #: too many outliers in a row: reset the estimator and start again from this sample
    RESET = "reset"


def check_gating(threshold: float, max_rejections: int, max_age_s: float) -> None:
    """Validate gating settings; :class:`~aerolearn.errors.ConfigError` names the field."""
    require(
        isinstance(threshold, int | float) and threshold > 0 and not math.isnan(threshold),
        "innovation_gate",
        "must be positive (std devs; inf: no gating)",
    )
    require_int(max_rejections, "max_rejections", 0)
    require_positive(max_age_s, "max_age_s", "s")


class InnovationGate:
    """Innovation test, stale-sample age limit and reset bookkeeping (see the module docstring).

    Parameters
    ----------
    threshold : outlier threshold, measurement standard deviations (``inf``: no gating)
    max_rejections : consecutive rejections after which the estimator resets
    max_age_s : gap since the last accepted sample after which it resets, s
    settle : successful window solves after a (re)start before the gate rejects anything
    """

    def __init__(
        self, threshold: float, max_rejections: int, max_age_s: float, settle: int
    ) -> None:
        check_gating(threshold, max_rejections, max_age_s)
        self.threshold = float(threshold)
        self.max_rejections = int(max_rejections)
        self.max_age_s = float(max_age_s)
        self.settle = int(settle)
        self.clear()

    def clear(self) -> None:
        """Forget everything (a full estimator reset): counters, last sample time, event."""
        self.resets = 0
        self.rejected_in_row = 0
        self.solves = 0
        self.t_last: float | None = None
        self._event = self._fresh()

    @staticmethod
    def _fresh() -> dict[str, float]:
        return {"rejected": 0.0, "reset": 0.0, "innovation": 0.0}

    def begin(self, t: float) -> bool:
        """Start judging the sample at ``t`` (s); True when the window is stale (reset it)."""
        self._event = self._fresh()
        return self.t_last is not None and t - self.t_last > self.max_age_s

    def judge(self, innovation: float) -> Verdict:
        """The verdict on the current sample, whose largest normalised innovation is given."""
        self._event["innovation"] = float(innovation)
        if self.solves >= self.settle and innovation > self.threshold:
            self.rejected_in_row += 1
            if self.rejected_in_row <= self.max_rejections:
                self._event["rejected"] = 1.0
                return Verdict.REJECT
            return Verdict.RESET
        return Verdict.ACCEPT

    def screen(
        self,
        t: float,
        innovation: float,
        sample: np.ndarray,
        predicted: np.ndarray,
        reset: Callable[[], None],
    ) -> np.ndarray:
        """The sample that goes into the window at ``t`` (s), after :meth:`judge`.

        A rejected ``sample`` is replaced by the model's ``predicted`` one (the window keeps its
        time grid); a RESET verdict calls ``reset`` (the data really changed: the estimator starts
        again from it). Records the sample with :meth:`sampled`.
        """
        verdict = self.judge(innovation)
        if verdict is Verdict.REJECT:
            sample = predicted
        elif verdict is Verdict.RESET:
            reset()
        self.sampled(t)
        return sample

    def reset_event(self) -> None:
        """Record that the estimator reset (after :meth:`begin`'s stale window or a RESET)."""
        self.resets += 1
        self.rejected_in_row = 0
        self.solves = 0
        self._event["reset"] = 1.0

    def restarted(self) -> None:
        """The estimator restarted from its prior: it must settle again before gating."""
        self.solves = 0

    def sampled(self, t: float) -> None:
        """The current sample (or its replacement) went into the window at ``t`` (s)."""
        if not self._event["rejected"]:
            self.rejected_in_row = 0
        self.t_last = t

    def solved(self) -> None:
        """One more successful window solve."""
        self.solves += 1

    def record(self) -> dict[str, float]:
        """This sample's event record (``rejected``, ``reset``, ``innovation``, ``resets``);
        the event is then cleared."""
        rec = {**self._event, "resets": float(self.resets)}
        self._event = self._fresh()
        return rec
