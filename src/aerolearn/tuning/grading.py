"""Grading of a weight set's flights (thesis §6.4.3): Table 6.1, sub-grades (6.5), grade (6.6),
tolerance decay (6.8), and the user's flight character (thesis §7.2).

Criteria of one flight (13 of them, in :data:`CRITERIA` order), computed from the true state
sampled at the controller rate (50 Hz):

* ``e_a``   mean absolute position error along axis ``a``, m;
* ``de_a``  mean absolute error of the world velocity against the reference velocity, m/s;
* ``j_a``   mean absolute jerk: second difference / dt^2 of the world velocity smoothed by a
  ``jerk_smooth_s`` moving average (so that sample-to-sample jitter of the commands does not
  swamp the jerk of the motion), m/s^3;
* ``ess_a`` steady-state error: mean over the flight's segments of ``|mean e_a|`` over the last
  ``ss_window_s`` of each segment, m;
* ``t_s``   settling time: mean over the segments of the time from the segment's start (the step
  of the reference) after which ``||e||`` stays inside ``settle_band_m``, s (a hover is one
  segment from t = 0, so a hover that never leaves the band has ``t_s = 0``).

Sub-grade (6.5): ``G_c = min(c_tol,init / c, G_max)`` if ``c <= c_tol`` else ``-G_max``. Grade
(6.6): ``(1/n) sum_c w_c G_c`` with ``n = 13`` if every sub-grade is positive, else ``-G_max``;
the character weights ``w_c`` average 1 (all 1 for the thesis's neutral character). Decay (6.8):
``c_tol = exp(-N_w / 50) c_tol,init`` with ``N_w`` the positively graded sets in the lookup table.
"""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.models.layout import VEL_ATT


class FlightMode(enum.Enum):
    """The three flight configurations of thesis §6.4.3."""

    HOVER = "hover"
    MOVE = "move-to-setpoint"
    SEQUENTIAL = "sequential-setpoints"


#: the 13 criteria, in order
CRITERIA: tuple[str, ...] = (
    "e_x",
    "e_y",
    "e_z",
    "de_x",
    "de_y",
    "de_z",
    "j_x",
    "j_y",
    "j_z",
    "ess_x",
    "ess_y",
    "ess_z",
    "t_s",
)

#: Table 6.1: initial tolerances per flight mode (m, m/s, m/s^3, m, s in CRITERIA order)
TABLE_6_1: dict[FlightMode, tuple[float, ...]] = {
    FlightMode.HOVER: (0.15, 0.15, 0.15, 0.025, 0.025, 0.03, 0.5, 0.5, 1.0, 0.15, 0.15, 0.15, 1.5),
    FlightMode.MOVE: (0.3, 0.3, 0.3, 0.4, 0.4, 0.45, 2.0, 2.0, 3.0, 0.15, 0.15, 0.15, 4.5),
    FlightMode.SEQUENTIAL: (0.35, 0.35, 0.35, 0.5, 0.5, 0.55, 2.0, 2.0, 3.0, 0.15, 0.15, 0.15, 4.5),
}

#: indices of the criteria that are means over the flight (checked while flying)
MEAN_CRITERIA = slice(0, 9)


class FlightCharacter(enum.Enum):
    """What the user asks of the tuned flight (thesis §7.2): reweights the criteria."""

    #: the thesis: every criterion weighs the same
    NEUTRAL = "neutral"
    #: favour small tracking error and settling time, tolerate jerk
    AGILE = "agile"
    #: favour small jerk and velocity error, tolerate slower settling
    SMOOTH = "smooth"


_CHARACTER_RAW: dict[FlightCharacter, tuple[float, ...]] = {
    FlightCharacter.NEUTRAL: (1.0,) * 13,
    FlightCharacter.AGILE: (2.0,) * 3 + (1.0,) * 3 + (0.2,) * 3 + (1.0,) * 3 + (3.0,),
    FlightCharacter.SMOOTH: (0.5,) * 3 + (2.0,) * 3 + (3.0,) * 3 + (1.0,) * 3 + (0.2,),
}


def character_weights(character: FlightCharacter) -> np.ndarray:
    """The 13 criterion weights of a flight character, scaled to average 1 (dimensionless)."""
    w = np.asarray(_CHARACTER_RAW[character], dtype=float)
    return w * (w.size / w.sum())


@dataclass(frozen=True)
class GradingConfig:
    """How flights are graded.

    Attributes
    ----------
    g_max : maximum sub-grade G_max (thesis 100)
    decay : N_w scale of the tolerance decay (6.8) (thesis 50)
    settle_band_m : band of ``||e||`` that counts as settled, m (default: the 0.15 m
        steady-state tolerance of Table 6.1)
    ss_window_s : window at the end of each segment for the steady-state error, s
    jerk_smooth_s : moving-average window of the velocity before the jerk, s
    character : flight character (criterion weights)
    kappa : uniform factor on every tolerance of Table 6.1 (1: the thesis's table; the difficulty
        knob that ``tuning/calibrate`` fixes on random draws alone, issue #22)
    """

    g_max: float = 100.0
    decay: float = 50.0
    settle_band_m: float = 0.15
    ss_window_s: float = 1.0
    jerk_smooth_s: float = 0.2
    character: FlightCharacter = FlightCharacter.NEUTRAL
    kappa: float = 1.0

    def __post_init__(self) -> None:
        require(math.isfinite(self.kappa) and self.kappa > 0, "kappa", "must be positive")
        require(self.g_max > 0, "g_max", "must be positive")
        require(self.decay > 0, "decay", "must be positive (sets)")
        require(self.settle_band_m > 0, "settle_band_m", "must be positive (m)")
        require(self.ss_window_s > 0, "ss_window_s", "must be positive (s)")


def table_tolerances(mode: FlightMode, config: GradingConfig | None = None) -> np.ndarray:
    """The initial tolerances of ``mode``: Table 6.1 times ``config.kappa`` (units of
    :data:`CRITERIA`)."""
    k = (config or GradingConfig()).kappa
    return k * np.asarray(TABLE_6_1[mode], dtype=float)


def decayed_tolerances(tol_init: np.ndarray, n_positive: int, decay: float = 50.0) -> np.ndarray:
    """Current tolerances (6.8): ``exp(-n_positive / decay) * tol_init`` (units of ``tol_init``)."""
    require(n_positive >= 0, "n_positive", "must be >= 0")
    return math.exp(-n_positive / decay) * np.asarray(tol_init, dtype=float)


def sub_grades(
    values: np.ndarray, tol_init: np.ndarray, tol: np.ndarray, g_max: float = 100.0
) -> np.ndarray:
    """Sub-grades (6.5) of criterion values ``values`` (dimensionless, in ``[-g_max, g_max]``).

    ``c <= c_tol``: ``min(c_tol,init / c, g_max)`` (``c = 0`` gives ``g_max``); else ``-g_max``;
    a non-finite value is graded ``-g_max``.
    """
    c = np.asarray(values, dtype=float)
    ti = np.asarray(tol_init, dtype=float)
    ok = np.isfinite(c) & (c <= np.asarray(tol, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(c > 0, ti / np.where(c > 0, c, 1.0), g_max)
    return np.where(ok, np.minimum(ratio, g_max), -g_max)


def grade(subs: np.ndarray, weights: np.ndarray | None = None, g_max: float = 100.0) -> float:
    """Grade (6.6): ``(1/n) sum w_c G_c`` if every sub-grade is positive, else ``-g_max``."""
    g = np.asarray(subs, dtype=float)
    if not np.all(g > 0):
        return -float(g_max)
    w = np.ones_like(g) if weights is None else np.asarray(weights, dtype=float)
    return float(np.sum(w * g) / g.size)


def world_velocity(state: np.ndarray) -> np.ndarray:
    """World-frame velocities (n, 3) of 12-states (n, 12) (m/s), ZYX Euler angles."""
    x = np.atleast_2d(np.asarray(state, dtype=float))
    ph, th, ps = x[:, 6], x[:, 7], x[:, 8]
    u, v, w = x[:, 3], x[:, 4], x[:, 5]
    cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    vx = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
    vy = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
    vz = -st * u + sf * ct * v + cf * ct * w
    return np.column_stack([vx, vy, vz])


def world_velocity_row(state: np.ndarray) -> np.ndarray:
    """World-frame velocity (3,) of one 12-state (m/s): :func:`world_velocity` in scalar
    arithmetic (the same operations in the same order, without the array overhead)."""
    u, v, w, ph, th, ps = (float(a) for a in state[VEL_ATT])
    cf, sf, ct, st = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    return np.array(
        [
            ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w,
            ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w,
            -st * u + sf * ct * v + cf * ct * w,
        ]
    )


def criteria(
    dt: float,
    pos: np.ndarray,
    vel: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    segment_starts: tuple[int, ...] = (0,),
    settle_band_m: float = 0.1,
    ss_window_s: float = 1.0,
    jerk_smooth_s: float = 0.2,
) -> np.ndarray:
    """The 13 criteria (see the module docstring) of one complete flight.

    Parameters
    ----------
    dt : sample interval, s
    pos, vel : (n, 3) true position (m) and world velocity (m/s)
    ref_pos, ref_vel : (n, 3) reference position (m) and velocity (m/s)
    segment_starts : sample indices where a segment (a reference step) begins; the first must be 0
    settle_band_m : settled band of ``||e||``, m
    ss_window_s : steady-state window, s
    jerk_smooth_s : velocity moving-average window before the jerk, s

    Returns
    -------
    (13,) criteria in :data:`CRITERIA` order (m, m/s, m/s^3, m, s)
    """
    e = np.asarray(pos, float) - np.asarray(ref_pos, float)
    de = np.asarray(vel, float) - np.asarray(ref_vel, float)
    n = e.shape[0]
    out = np.empty(13)
    out[0:3] = np.mean(np.abs(e), axis=0)
    out[3:6] = np.mean(np.abs(de), axis=0)
    v = np.asarray(vel, float)
    ws = max(1, round(jerk_smooth_s / dt))
    if n >= ws + 2:
        kern = np.ones(ws) / ws
        v = np.column_stack([np.convolve(v[:, a], kern, mode="valid") for a in range(3)])
        out[6:9] = np.mean(np.abs(np.diff(v, 2, axis=0)), axis=0) / dt**2
    else:
        out[6:9] = 0.0
    bounds = [*segment_starts, n]
    w = max(1, round(ss_window_s / dt))
    ess, ts = [], []
    norm = np.linalg.norm(e, axis=1)
    for a, b in itertools.pairwise(bounds):
        if b <= a:
            continue
        ess.append(np.abs(np.mean(e[max(a, b - w) : b], axis=0)))
        outside = np.nonzero(norm[a:b] > settle_band_m)[0]
        ts.append(0.0 if outside.size == 0 else (outside[-1] + 1) * dt)
        if outside.size and outside[-1] == b - a - 1:
            ts[-1] = math.inf  # never settled inside the segment
    if len(segment_starts) > 1:
        # segment 0 of sequential setpoints starts at rest on its setpoint; settling counts steps
        ts = ts[1:] or ts
    out[9:12] = np.mean(ess, axis=0)
    out[12] = float(np.mean(ts))
    return out


@dataclass(frozen=True)
class ModeGrade:
    """The grading of one flight mode.

    Attributes
    ----------
    mode : flight mode
    criteria : (13,) criterion values (see :data:`CRITERIA`)
    sub_grades : (13,) sub-grades (6.5)
    grade : grade (6.6), ``-g_max`` when failed
    reason : why it failed ("" if positive): "tolerance", "fly-away", "crash", "stopped-early"
    """

    mode: FlightMode
    criteria: np.ndarray
    sub_grades: np.ndarray
    grade: float
    reason: str = ""

    def as_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict (values in the units of :data:`CRITERIA`)."""
        return {
            "mode": self.mode.value,
            "criteria": [float(v) for v in self.criteria],
            "sub_grades": [float(v) for v in self.sub_grades],
            "grade": float(self.grade),
            "reason": self.reason,
        }


def grade_mode(
    mode: FlightMode,
    values: np.ndarray,
    n_positive: int,
    config: GradingConfig | None = None,
    reason: str = "",
) -> ModeGrade:
    """Grade criterion values of ``mode`` against the decayed Table 6.1 tolerances (times
    ``config.kappa``).

    ``reason`` non-empty (a fly-away, a crash, an early stop) forces the grade ``-g_max``.
    """
    cfg = config or GradingConfig()
    tol_init = table_tolerances(mode, cfg)
    tol = decayed_tolerances(tol_init, n_positive, cfg.decay)
    subs = sub_grades(values, tol_init, tol, cfg.g_max)
    g = grade(subs, character_weights(cfg.character), cfg.g_max)
    if reason:
        return ModeGrade(mode, np.asarray(values, float), subs, -cfg.g_max, reason)
    return ModeGrade(mode, np.asarray(values, float), subs, g, "" if g > 0 else "tolerance")


class RunningCheck:
    """Stops a flight as soon as its grade is certain to be negative.

    The mean criteria ``e`` and ``de`` of an ``n_total``-sample flight are at least
    ``(sum so far) / n_total``: once that exceeds the current tolerance the sub-grade is negative
    (the smoothed jerk is only graded at the end).

    Parameters
    ----------
    tol : (13,) current tolerances
    n_total : samples in the complete flight
    dt : sample interval, s
    """

    def __init__(self, tol: np.ndarray, n_total: int, dt: float) -> None:
        self.limit = np.asarray(tol, float)[MEAN_CRITERIA][0:6] * n_total
        self.sums = np.zeros(6)
        self.dt = dt

    def update(self, e: np.ndarray, de: np.ndarray) -> bool:
        """Add one sample (position error m, velocity error m/s).

        Returns True while the flight may still grade positively.
        """
        self.sums[0:3] += np.abs(e)
        self.sums[3:6] += np.abs(de)
        return bool(np.all(self.sums <= self.limit))
