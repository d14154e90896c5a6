"""Shared machinery of the reference trajectories: validation, time handling and smooth profiles.

Every concrete reference is a frozen dataclass that mixes in :class:`_TimedReference` and implements
``_kinematics(t)`` for times already clamped to ``[t_start, duration]``. The mix-in takes care of
the protocol methods (:meth:`evaluate`, :meth:`window`), of input validation and of the hold
behaviour: before ``t_start`` and after ``duration`` the position is held at its boundary value and
velocity and acceleration are zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from aerolearn.errors import ConfigError, ShapeError
from aerolearn.interfaces import RefSample

Kinematics = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

#: one turn, rad
TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------------------- checks
def check_finite(value: Any, field: str) -> float:
    """Return ``value`` as a float, raising :class:`ConfigError` naming ``field`` if not finite."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{field}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{field}: must be finite, got {v!r}")
    return v


def check_positive(value: Any, field: str) -> float:
    """A finite number ``> 0``."""
    v = check_finite(value, field)
    if v <= 0.0:
        raise ConfigError(f"{field}: must be > 0, got {v!r}")
    return v


def check_nonneg(value: Any, field: str) -> float:
    """A finite number ``>= 0``."""
    v = check_finite(value, field)
    if v < 0.0:
        raise ConfigError(f"{field}: must be >= 0, got {v!r}")
    return v


def check_vec(value: Any, n: int, field: str) -> tuple[float, ...]:
    """A finite vector of length ``n``, returned as a tuple of floats."""
    try:
        seq = list(value)
    except TypeError:
        raise ConfigError(f"{field}: expected {n} numbers, got {value!r}") from None
    if len(seq) != n:
        raise ConfigError(f"{field}: expected {n} numbers, got {len(seq)}")
    return tuple(check_finite(v, f"{field}[{i}]") for i, v in enumerate(seq))


def set_field(obj: object, name: str, value: Any) -> None:
    """Assign an attribute of a frozen dataclass during ``__post_init__`` (normalisation, caches)."""
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------------------- profiles
def smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep ``S(x) = 6x^5 - 15x^4 + 10x^3`` on ``x`` clipped to [0, 1].

    Returns ``(S, dS/dx, d2S/dx2)``; ``S`` goes 0 -> 1 with zero first and second derivatives at
    both ends (the minimum-jerk rest-to-rest profile).
    """
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def ramp_profile(
    tau: np.ndarray, T: np.ndarray | float, v: float, Tr: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Progress along a path at cruise rate ``v`` with smooth start and stop ramps.

    The rate rises from 0 to ``v`` over ``Tr`` following the quintic smoothstep, cruises, and falls
    back to 0 over the last ``Tr`` of the total time ``T`` (``T >= 2 Tr``). The distance covered is
    ``v (T - Tr)``. With ``Tr = 0`` the rate is ``v`` throughout.

    Parameters
    ----------
    tau : (n,) local time since the start, s, within [0, T]
    T : total time, s (scalar or per sample)
    v : cruise rate (m/s for an arc length, rad/s for an angle)
    Tr : ramp time, s (scalar or per sample)

    Returns
    -------
    s, ds, dds : (n,) progress, its first and second time derivatives
    """
    tau = np.asarray(tau, dtype=float)
    T = np.broadcast_to(np.asarray(T, dtype=float), tau.shape)
    Tr = np.broadcast_to(np.asarray(Tr, dtype=float), tau.shape)
    safe = np.where(Tr > 0.0, Tr, 1.0)
    up = (tau < Tr) & (Tr > 0.0)
    down = (tau > T - Tr) & (Tr > 0.0) & ~up
    # cruise
    s = v * (0.5 * Tr + (tau - Tr))
    ds = np.full_like(tau, v)
    dds = np.zeros_like(tau)
    # ramp up: s = v Tr I(x), I = x^6 - 3x^5 + 2.5x^4 (integral of the smoothstep)
    x = tau / safe
    integ = x**4 * (2.5 + x * (-3.0 + x))
    S, dS, _ = smoothstep(x)
    s = np.where(up, v * Tr * integ, s)
    ds = np.where(up, v * S, ds)
    dds = np.where(up, v * dS / safe, dds)
    # ramp down (mirror image)
    y = (T - tau) / safe
    integ_y = y**4 * (2.5 + y * (-3.0 + y))
    Sy, dSy, _ = smoothstep(y)
    total = v * (T - Tr)
    s = np.where(down, total - v * Tr * integ_y, s)
    ds = np.where(down, v * Sy, ds)
    dds = np.where(down, -v * dSy / safe, dds)
    return s, ds, dds


# ------------------------------------------------------------------------------------------ times
def as_times(t: np.ndarray | float) -> np.ndarray:
    """Times as a finite 1-D float array (a scalar gives one sample)."""
    arr = np.asarray(t, dtype=float)
    if arr.ndim > 1:
        raise ShapeError(f"t: expected a scalar or a 1-D array, got shape {arr.shape}")
    arr = np.atleast_1d(arr)
    if not np.all(np.isfinite(arr)):
        raise ShapeError("t: times must be finite")
    return arr


class _TimedReference:
    """Mix-in implementing the :class:`~aerolearn.interfaces.Reference` protocol.

    Subclasses have ``duration`` (s; a dataclass field, or a plain attribute set in
    ``__post_init__`` where it is derived from other fields, so that it never appears in a config
    mapping) and optionally a ``t_start`` field (s), and implement :meth:`_kinematics` on times
    within ``[t_start, duration]``.
    """

    duration: float

    @property
    def _t_begin(self) -> float:
        return float(getattr(self, "t_start", 0.0))

    def _kinematics(self, t: np.ndarray) -> Kinematics:  # pragma: no cover - abstract
        raise NotImplementedError

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """Evaluate the reference at times ``t``.

        Parameters
        ----------
        t : float or (n,) array
            Times, s. A scalar gives ``n = 1``. Outside ``[t_start, duration]`` the position is
            held at its boundary value and velocity and acceleration are zero.

        Returns
        -------
        RefSample
            ``pos`` (n, 3) m, ``vel`` (n, 3) m/s, ``acc`` (n, 3) m/s^2, ``yaw`` (n,) rad.
        """
        times = as_times(t)
        tc = np.clip(times, self._t_begin, self.duration)
        pos, vel, acc, yaw = self._kinematics(tc)
        outside = ((times < self._t_begin) | (times > self.duration))[:, None]
        vel = np.where(outside, 0.0, vel)
        acc = np.where(outside, 0.0, acc)
        return RefSample(t=times, pos=pos, vel=vel, acc=acc, yaw=yaw)

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """Evaluate at ``t0 + k dt`` for ``k = 0..n-1`` (a predictive controller's horizon).

        Parameters
        ----------
        t0 : first time, s
        dt : spacing, s (> 0)
        n : number of samples (>= 1)
        """
        t0 = check_finite(t0, "t0")
        dt = check_positive(dt, "dt")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ConfigError(f"n: expected an integer >= 1, got {n!r}")
        return self.evaluate(t0 + dt * np.arange(int(n)))


def constant_yaw(t: np.ndarray, yaw: float) -> np.ndarray:
    """A constant yaw reference of the length of ``t``, rad."""
    return np.full(t.shape, float(yaw))


def hold_kinematics(t: np.ndarray, point: Sequence[float], yaw: float) -> Kinematics:
    """A fixed point: position ``point`` (m), zero velocity and acceleration."""
    n = t.shape[0]
    pos = np.tile(np.asarray(point, dtype=float), (n, 1))
    zeros = np.zeros((n, 3))
    return pos, zeros, zeros.copy(), constant_yaw(t, yaw)


class Started(Protocol):
    """A reference with a start time (s) and a constant yaw (rad), as the checks below read."""

    @property
    def t_start(self) -> float: ...

    @property
    def yaw(self) -> float: ...


def check_start(obj: Started) -> None:
    """Validate ``t_start`` (s, >= 0) and ``yaw`` (rad, finite) in place."""
    set_field(obj, "t_start", check_nonneg(obj.t_start, "t_start"))
    set_field(obj, "yaw", check_finite(obj.yaw, "yaw"))
