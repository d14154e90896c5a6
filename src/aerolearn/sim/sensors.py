"""Measurements: the true 12-state with Gaussian noise, optional delay and dropout."""

from __future__ import annotations

import enum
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
    """Measurement model.

    Attributes
    ----------
    noise_std : standard deviation per state channel (12,), units of the states; all zero = exact
    delay_s : measurement delay, s (resolved on the runner's event grid)
    dropout : probability that a measurement is lost
    dropout_mode : what a lost measurement looks like
    """

    noise_std: tuple[float, ...] = (0.0,) * 12
    delay_s: float = 0.0
    dropout: float = 0.0
    dropout_mode: DropoutMode = DropoutMode.HOLD

    def __post_init__(self) -> None:
        require(len(self.noise_std) == 12, "sensors.noise_std", "needs 12 entries, one per state")
        require(all(s >= 0 for s in self.noise_std), "sensors.noise_std", "must be >= 0")
        require(0 <= self.delay_s <= 1.0, "sensors.delay_s", "must be in [0, 1] s")
        require(0 <= self.dropout < 1, "sensors.dropout", "must be in [0, 1)")


#: the cascade study's measurement noise (W_nu of §3.4.2.2, standard deviations)
CASCADE_NOISE = (0.032,) * 3 + (0.045,) * 3 + (0.022,) * 3 + (0.224,) * 3


class Sensor:
    """Stateful measurement source for one run."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self._std = np.asarray(cfg.noise_std, dtype=float)
        self._noisy = bool(np.any(self._std > 0))
        self._history: deque[tuple[float, np.ndarray]] = deque()
        self._last: np.ndarray | None = None

    def record(self, t: float, x: np.ndarray) -> None:
        """Remember the true state at ``t`` (for delayed measurements)."""
        if self.cfg.delay_s > 0:
            self._history.append((t, x.copy()))
            while len(self._history) > 2 and self._history[1][0] <= t - self.cfg.delay_s:
                self._history.popleft()

    def measure(self, t: float, x: np.ndarray) -> np.ndarray:
        """The measurement available at ``t`` given the true state ``x`` now."""
        if self.cfg.delay_s > 0 and self._history:
            src = self._history[0][1]
            for ti, xi in self._history:
                if ti <= t - self.cfg.delay_s + 1e-12:
                    src = xi
        else:
            src = x
        z = src + self.rng.standard_normal(12) * self._std if self._noisy else src.copy()
        if self.cfg.dropout > 0 and self.rng.random() < self.cfg.dropout:
            if self.cfg.dropout_mode is DropoutMode.NAN:
                return np.full(12, np.nan)
            if self._last is not None:
                return self._last.copy()
        self._last = z
        return z
