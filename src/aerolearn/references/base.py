"""The reference protocol shared by every trajectory."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

#: no multirotor flies at the speed of sound (its rotor tips would be supersonic long before), m/s;
#: a reference asking for it is refused before any flight
MAX_REFERENCE_SPEED_M_S = 343.0


@dataclass(frozen=True)
class RefSample:
    """A reference evaluated at ``n`` times.

    Attributes
    ----------
    t : (n,) s
    pos : (n, 3) world position, m
    vel : (n, 3) world velocity, m/s
    acc : (n, 3) world acceleration, m/s^2
    yaw : (n,) rad
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray


@runtime_checkable
class Reference(Protocol):
    """A time-parametrised reference trajectory."""

    @property
    def duration(self) -> float:
        """Total duration of the reference, s (a field or a value derived at construction)."""

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """Evaluate at times ``t`` (s); scalars give ``n = 1``."""

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """Evaluate at ``t0 + k*dt`` for ``k = 0..n-1`` (a predictive controller's horizon)."""
