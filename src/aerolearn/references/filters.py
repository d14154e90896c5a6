"""Filtered velocity references (thesis ch. 4, footnote 2: "the position derivatives are filtered").

:func:`filtered_velocity` wraps any reference: the position and yaw are unchanged; the velocity is
the backward-difference derivative of the position sampled every ``dt`` s, passed through a
first-order low-pass filter with time constant ``tau`` s, and the acceleration is the derivative of
that filtered velocity. This mimics what an on-board implementation that differentiates a position
setpoint stream produces: a smooth velocity that lags the true derivative by about ``tau``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.interfaces import Reference, RefSample
from aerolearn.references._common import (
    _TimedReference,
    as_times,
    check_nonneg,
    check_positive,
    set_field,
)


@dataclass(frozen=True)
class FilteredVelocity(_TimedReference):
    """A reference whose velocity is a first-order filtered numeric derivative of its position.

    The filter runs once at construction on the grid ``k dt``, ``k = 0..K`` covering
    ``[0, duration + 10 tau]``; :meth:`evaluate` interpolates it linearly. After ``duration`` the
    filtered velocity decays to zero with time constant ``tau`` (the position is held).

    Parameters
    ----------
    reference : the reference to wrap
    tau : filter time constant, s (>= 0; 0 gives the raw backward difference)
    dt : differentiation step, s (> 0)
    """

    reference: Reference
    tau: float = 0.1
    dt: float = 0.01

    if TYPE_CHECKING:  # set in __post_init__ (derived values, not dataclass fields)
        _grid: np.ndarray = field(init=False, repr=False, compare=False)
        _vel: np.ndarray = field(init=False, repr=False, compare=False)
        _acc: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.reference, Reference):
            raise ConfigError(
                f"reference: expected a Reference, got {type(self.reference).__name__}"
            )
        set_field(self, "tau", check_nonneg(self.tau, "tau"))
        set_field(self, "dt", check_positive(self.dt, "dt"))
        set_field(self, "duration", float(self.reference.duration))
        K = int(np.ceil((self.duration + 10.0 * self.tau) / self.dt)) + 1
        grid = self.dt * np.arange(K + 1)
        p = self.reference.evaluate(grid).pos
        d = np.empty_like(p)
        d[1:] = np.diff(p, axis=0) / self.dt
        d[0] = d[1]
        # lazy: importing scipy.signal costs about 1 s of CPU, paid by every process that imports
        # aerolearn.references (each `aerolearn` command) though only this filter needs it
        from scipy.signal import lfilter

        alpha = self.dt / (self.tau + self.dt)
        v, _ = lfilter([alpha], [1.0, alpha - 1.0], d, axis=0, zi=((1.0 - alpha) * d[:1]))
        a = np.gradient(v, self.dt, axis=0)
        set_field(self, "_grid", grid)
        set_field(self, "_vel", v)
        set_field(self, "_acc", a)

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """Position and yaw of the wrapped reference; filtered velocity and its derivative.

        Parameters
        ----------
        t : float or (n,) times, s

        Returns
        -------
        RefSample
        """
        times = as_times(t)
        base = self.reference.evaluate(times)
        g = self._grid
        vel = np.column_stack([np.interp(times, g, self._vel[:, i]) for i in range(3)])
        acc = np.column_stack([np.interp(times, g, self._acc[:, i]) for i in range(3)])
        return RefSample(t=times, pos=base.pos, vel=vel, acc=acc, yaw=base.yaw)


def filtered_velocity(reference: Reference, tau: float = 0.1, dt: float = 0.01) -> FilteredVelocity:
    """Wrap ``reference`` so that its velocity is a filtered numeric derivative of its position.

    Parameters
    ----------
    reference : any :class:`~aerolearn.interfaces.Reference`
    tau : first-order filter time constant, s
    dt : differentiation step, s

    Returns
    -------
    FilteredVelocity
    """
    return FilteredVelocity(reference=reference, tau=tau, dt=dt)
