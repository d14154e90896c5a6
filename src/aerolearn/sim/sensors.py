"""Measurements: the true 12-state as an estimator would deliver it.

A measurement is the true state sampled at the sensor's rate, delivered after its latency, with
noise that may be coloured, and occasionally lost:

* ``rate_hz`` (None: a fresh sample at every request) — the estimate is produced at the instants
  ``j / rate_hz``; a request at ``t`` gets the latest sample taken at or before ``t - delay_s``
  (the runner visits those instants, so the sampled state is exact);
* ``delay_s`` — the latency between the sample and its delivery, s;
* ``noise_std`` — the noise's standard deviation per state channel (12,);
* ``noise_tau_s`` — the noise's correlation time, s, one for all channels or one per channel: a
  first-order Gauss-Markov process ``n_j = a n_(j-1) + sqrt(1 - a^2) sigma w_j`` with
  ``a = exp(-dt / tau)``, whose stationary standard deviation is ``noise_std`` (0: white noise,
  a fresh draw per sample);
* ``dropout`` — the probability that a requested measurement is lost (:class:`DropoutMode`).

With a rate, every request within one sample period sees the same sample and the same noise
(the controller and the estimator read one estimate stream); without one, every request draws
its own noise, as before.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from aerolearn.config import require


class DropoutMode(enum.Enum):
    """What a dropped measurement looks like to the controller."""

    #: the previous measurement is delivered again
    HOLD = "hold"
    #: a vector of NaN is delivered (tests the controllers' fault handling)
    NAN = "nan"


@dataclass(frozen=True)
class SensorConfig:
    """Measurement model (see the module docstring).

    Attributes
    ----------
    noise_std : standard deviation per state channel (12,), units of the states; all zero = exact
    delay_s : measurement latency, s
    dropout : probability that a measurement is lost
    dropout_mode : what a lost measurement looks like
    rate_hz : rate at which estimates are produced, Hz (None: at every request)
    noise_tau_s : correlation time of the noise, s: one value, or one per state channel (12,)
        (0: white)
    """

    noise_std: tuple[float, ...] = (0.0,) * 12
    delay_s: float = 0.0
    dropout: float = 0.0
    dropout_mode: DropoutMode = DropoutMode.HOLD
    rate_hz: float | None = None
    noise_tau_s: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        require(len(self.noise_std) == 12, "sensors.noise_std", "needs 12 entries, one per state")
        require(all(s >= 0 for s in self.noise_std), "sensors.noise_std", "must be >= 0")
        require(0 <= self.delay_s <= 1.0, "sensors.delay_s", "must be in [0, 1] s")
        require(0 <= self.dropout < 1, "sensors.dropout", "must be in [0, 1)")
        require(
            self.rate_hz is None or (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 10_000),
            "sensors.rate_hz",
            "must be in (0, 10000] Hz (or unset: a sample at every request)",
        )
        taus = self.noise_tau_s if isinstance(self.noise_tau_s, tuple) else (self.noise_tau_s,)
        require(
            len(taus) in (1, 12) and all(math.isfinite(v) and 0 <= v <= 600 for v in taus),
            "sensors.noise_tau_s",
            "one value or 12 (one per state channel), each in [0, 600] s",
        )

    @property
    def taus(self) -> np.ndarray:
        """The correlation time of each state channel (12,), s."""
        return np.broadcast_to(np.asarray(self.noise_tau_s, dtype=float), (12,)).copy()

    @property
    def period_s(self) -> float | None:
        """Sample period, s (None without a rate)."""
        return None if self.rate_hz is None else 1.0 / self.rate_hz


#: the cascade study's measurement noise (W_nu of §3.4.2.2, standard deviations)
CASCADE_NOISE = (0.032,) * 3 + (0.045,) * 3 + (0.022,) * 3 + (0.224,) * 3


class Sensor:
    """Stateful measurement source for one run.

    Parameters
    ----------
    cfg : the measurement model
    rng : this run's random stream of the sensor
    tick : the runner's event grid, s: the sample period is rounded to a whole number of ticks
        (at least one), so that every sample instant is a visited tick (None: exact period)
    """

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator, tick: float | None = None):
        self.cfg = cfg
        self.period_s = cfg.period_s
        if self.period_s is not None and tick is not None:
            self.period_s = max(1, round(self.period_s / tick)) * tick
        self.rng = rng
        self._std = np.asarray(cfg.noise_std, dtype=float)
        self._noisy = bool(np.any(self._std > 0))
        self._keep = cfg.delay_s > 0 or cfg.rate_hz is not None
        self._history: deque[tuple[float, np.ndarray]] = deque()
        self._last: np.ndarray | None = None
        self._noise = np.zeros(12)
        self._sample: tuple[int, np.ndarray] | None = None  # (index, noisy sample) with a rate
        self._noise_t: float | None = None  # time of the last coloured-noise sample
        self._tau = cfg.taus
        self._coloured = bool(np.any(self._tau > 0))

    @property
    def needs_every_visit(self) -> bool:
        """Whether a measurement depends on which ticks the runner visited: with a delay and no
        rate, it is the latest *recorded* state before ``t - delay_s``. With a rate, a sample is
        the state at a sample instant (a visited tick) whatever else was visited."""
        return self._keep and self.period_s is None

    def record(self, t: float, x: np.ndarray) -> None:
        """Remember the true state at ``t`` (for delayed or sampled measurements)."""
        if self._keep:
            self._history.append((t, x.copy()))
            horizon = self.cfg.delay_s + (self.period_s or 0.0)
            while len(self._history) > 2 and self._history[1][0] <= t - horizon - 1e-9:
                self._history.popleft()

    def _state_at(self, ts: float, x: np.ndarray) -> np.ndarray:
        """The latest recorded true state at or before ``ts`` (``x`` when nothing is kept)."""
        if not self._keep or not self._history:
            return x
        src = self._history[0][1]
        for ti, xi in self._history:
            if ti <= ts + 1e-9:
                src = xi
            else:
                break
        return src

    def _draw(self, ts: float) -> np.ndarray:
        """The noise of a sample taken at ``ts``."""
        if not self._noisy:
            return np.zeros(12)
        w = self.rng.standard_normal(12) * self._std
        if not self._coloured:
            return w
        if self._noise_t is None:
            self._noise = w  # the stationary distribution from the first sample
        else:
            dt = max(ts - self._noise_t, 0.0)
            with np.errstate(divide="ignore"):
                a = np.where(
                    self._tau > 0, np.exp(-dt / np.where(self._tau > 0, self._tau, 1.0)), 0.0
                )
            self._noise = a * self._noise + np.sqrt(1.0 - a * a) * w
        self._noise_t = ts
        return self._noise.copy()

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        """The measurement available at ``t`` given the true state ``x`` now."""
        period = self.period_s
        if period is None:
            ts = t - self.cfg.delay_s
            z = self._state_at(ts, x) + self._draw(ts) if self._noisy else self._state_at(ts, x)
            z = np.array(z, dtype=float)
        else:
            j = math.floor((t - self.cfg.delay_s) / period + 1e-9)
            if self._sample is None or self._sample[0] != j:
                ts = j * period
                self._sample = (j, self._state_at(ts, x) + self._draw(ts))
            z = self._sample[1].copy()
        if self.cfg.dropout > 0 and self.rng.random() < self.cfg.dropout:
            if self.cfg.dropout_mode is DropoutMode.NAN:
                return np.full(12, np.nan)
            if self._last is not None:
                return self._last.copy()
        self._last = z
        return z
