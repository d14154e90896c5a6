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

Before any of this the gate asks its :class:`FreezeDetector` whether the sample is *frozen* (values
unchanged beyond the sensor's noise over a window while the timestamps stay fresh): a frozen
sample is skipped (it never enters the window) and the estimate is not to be trusted
(``frozen = 1``) until the values change again; the window then restarts through the age limit
when the freeze lasted longer than ``max_age_s``.

The gate keeps the counters and the per-sample event record (``rejected``, ``reset``,
``innovation``, the cumulative ``resets``, ``frozen`` and the cumulative ``frozen_detections``)
that the estimators log.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

import numpy as np

from aerolearn.config import require, require_int, require_positive
from aerolearn.models.layout import GROUPS, N_STATE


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


#: the channel groups of the 12-state a frozen sensor is judged by (name -> state indices)
FREEZE_GROUPS: dict[str, tuple[int, ...]] = {
    name: tuple(range(N_STATE))[s] for name, s in GROUPS.items()
}


def check_freeze(window_s: float, min_samples: int, ratio: float, floor: float) -> None:
    """Validate frozen-measurement settings; :class:`~aerolearn.errors.ConfigError` names the field."""
    require_positive(window_s, "freeze_window_s", "s")
    require_int(min_samples, "freeze_min_samples", 1)
    require(0 < ratio < 1, "freeze_ratio", "must be in (0, 1)")
    require_positive(floor, "freeze_floor", "state units")


class FreezeDetector:
    """Frozen measurements: a channel group whose values stopped changing beyond the sensor's noise.

    A real sensor's consecutive samples differ at least by its noise; a frozen one (a stuck
    driver, a hung bus that keeps delivering the last value with fresh timestamps) repeats them.
    Per channel the detector keeps the typical sample-to-sample change ``s`` (an exponential
    average, weight 0.1, of ``|z_k - z_(k-1)|`` over the samples that were not stuck: the noise,
    or the motion on a noise-free sensor). A channel is *stuck* at a sample whose change is at
    most ``ratio * s``; a group of :data:`FREEZE_GROUPS` is *frozen* once every one of its channels
    has been stuck for ``window_s`` and at least ``min_samples`` samples, and one of them at least
    had ``s >= floor`` before (a group whose noise-free channels all converged to rest is never
    judged; a channel that never changed, such as an exact zero, counts as stuck). It stays
    frozen until one of its channels changes again by more than that. Non-finite samples are
    not judged.

    Parameters
    ----------
    window_s : how long a group must stay stuck, s
    min_samples : and for at least this many samples
    ratio : a change of at most ``ratio`` times the typical change is "unchanged"
    floor : typical change below which a channel is not judged, state units (m, m/s, rad, rad/s)
    """

    def __init__(
        self,
        window_s: float = 0.15,
        min_samples: int = 4,
        ratio: float = 1e-3,
        floor: float = 1e-7,
    ) -> None:
        check_freeze(window_s, min_samples, ratio, floor)
        self.window_s, self.min_samples = float(window_s), int(min_samples)
        self.ratio, self.floor = float(ratio), float(floor)
        self.groups = tuple(FREEZE_GROUPS.values())
        self.names = tuple(FREEZE_GROUPS)
        self.reset()

    def reset(self) -> None:
        """Forget everything (scales, streaks, the detection count)."""
        self._prev: np.ndarray | None = None
        self._scale = np.zeros(12)
        self._stuck = np.zeros(12, dtype=int)
        self._since = np.full(12, math.nan)
        self._frozen = np.zeros(len(self.groups), dtype=bool)
        #: onsets so far (a sample with a frozen group after one with none)
        self.detections = 0

    @property
    def frozen_groups(self) -> np.ndarray:
        """Which group (order of :data:`FREEZE_GROUPS`) is frozen now (bool array)."""
        return self._frozen.copy()

    @property
    def frozen(self) -> bool:
        """Whether any group is frozen now."""
        return bool(np.any(self._frozen))

    def since(self, group: int) -> float:
        """Time of the first stuck sample of ``group``'s current streak, s (NaN: not stuck)."""
        idx = list(self.groups[group])
        return float(np.max(self._since[idx]))

    def update(self, t: float, z: np.ndarray) -> np.ndarray:
        """Judge the 12-state sample ``z`` at ``t`` (s); returns :attr:`frozen_groups`."""
        z = np.asarray(z, dtype=float)
        if z.shape != (12,) or not np.all(np.isfinite(z)):
            return self.frozen_groups
        if self._prev is None:
            self._prev = z.copy()
            return self.frozen_groups
        dz = np.abs(z - self._prev)
        self._prev = z.copy()
        stuck = dz <= self.ratio * self._scale
        moving = ~stuck
        self._scale[moving] = np.where(
            self._scale[moving] > 0, 0.9 * self._scale[moving] + 0.1 * dz[moving], dz[moving]
        )
        self._since[moving] = math.nan
        self._stuck[moving] = 0
        start = stuck & (self._stuck == 0)
        self._since[start] = t
        self._stuck[stuck] += 1
        judged = self._scale >= self.floor
        before = bool(np.any(self._frozen))
        for g, idx in enumerate(self.groups):
            ix = list(idx)
            if self._frozen[g]:
                self._frozen[g] = bool(np.all(stuck[ix]))
                continue
            long_enough = np.all(self._stuck[ix] >= self.min_samples) and np.all(
                t - self._since[ix] >= self.window_s - 1e-9
            )
            if bool(long_enough and np.any(judged[ix])):
                self._frozen[g] = True
        if not before and np.any(self._frozen):
            self.detections += 1
        return self.frozen_groups


class InnovationGate:
    """Innovation test, stale-sample age limit and reset bookkeeping (see the module docstring).

    Parameters
    ----------
    threshold : outlier threshold, measurement standard deviations (``inf``: no gating)
    max_rejections : consecutive rejections after which the estimator resets
    max_age_s : gap since the last accepted sample after which it resets, s
    settle : successful window solves after a (re)start before the gate rejects anything
    freeze : the frozen-measurement detector (None: a default :class:`FreezeDetector`)
    freeze_groups : names of the :data:`FREEZE_GROUPS` the estimator reads (a frozen group it does
        not read is no reason to distrust it); default: all
    """

    def __init__(
        self,
        threshold: float,
        max_rejections: int,
        max_age_s: float,
        settle: int,
        freeze: FreezeDetector | None = None,
        freeze_groups: tuple[str, ...] | None = None,
    ) -> None:
        check_gating(threshold, max_rejections, max_age_s)
        self.threshold = float(threshold)
        self.max_rejections = int(max_rejections)
        self.max_age_s = float(max_age_s)
        self.settle = int(settle)
        self.freeze = freeze if freeze is not None else FreezeDetector()
        names = tuple(FREEZE_GROUPS) if freeze_groups is None else tuple(freeze_groups)
        unknown = [n for n in names if n not in FREEZE_GROUPS]
        require(
            not unknown,
            "freeze_groups",
            f"unknown group(s) {unknown}; known: {list(FREEZE_GROUPS)}",
        )
        self._freeze_idx = [list(FREEZE_GROUPS).index(n) for n in names]
        self.clear()

    def frozen_sample(self, t: float, sample: np.ndarray) -> bool:
        """Whether the 12-state ``sample`` at ``t`` (s) is frozen in a group the estimator reads
        (see :class:`FreezeDetector`); the estimator then skips it and is not trusted."""
        groups = self.freeze.update(t, sample)
        self.frozen_now = bool(np.any(groups[self._freeze_idx]))
        return self.frozen_now

    def clear(self) -> None:
        """Forget everything (a full estimator reset): counters, last sample time, event."""
        self.freeze.reset()
        self.frozen_now = False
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
        """This sample's event record (``rejected``, ``reset``, ``innovation``, ``resets``,
        ``frozen``, ``frozen_detections``); the event is then cleared."""
        rec = {
            **self._event,
            "resets": float(self.resets),
            "frozen": 1.0 if self.frozen_now else 0.0,
            "frozen_detections": float(self.freeze.detections),
        }
        self._event = self._fresh()
        return rec
