"""The thesis's reference trajectories at fixed points, between setpoints and hovering up and down,
as frozen, validated dataclasses.

Every class implements :class:`~aerolearn.interfaces.Reference`: ``duration`` (s),
``evaluate(t)`` and ``window(t0, dt, n)``. Velocities and accelerations are the analytic time
derivatives of the position. Before ``t_start`` (where a class has one) and after ``duration`` the
position is held at its boundary value with zero velocity and acceleration. Invalid values raise
:class:`~aerolearn.errors.ConfigError` naming the field.

* :class:`Hover` — a fixed point (ch. 6: (0, 0, 1.2) m);
* :class:`MoveToSetpoint` — quintic (minimum-jerk) move from a start to a goal, or a step (ch. 6);
* :class:`SequentialSetpoints` — setpoints held ``dwell`` s each, 0.6–1.2 m apart (ch. 6; see
  :func:`random_setpoints`);
* :class:`SinusoidalHover` — hover with sinusoidal z, ±0.5 m (ch. 3, 4 wind gust).

The sinusoid's period (10 s), which the thesis does not state, is a choice of aerolearn (a field).
The circles and the figure-8 (:class:`~aerolearn.references.circles.Circle`,
:class:`~aerolearn.references.circles.TwoHeightCircle`,
:class:`~aerolearn.references.circles.SlantedCircle`,
:class:`~aerolearn.references.circles.FigureEight`) live in :mod:`aerolearn.references.circles`;
piecewise-linear paths (:class:`~aerolearn.references.paths.Square`,
:class:`~aerolearn.references.paths.WallSurvey`) in :mod:`aerolearn.references.paths`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.references._common import (
    TWO_PI,
    Kinematics,
    _TimedReference,
    check_finite,
    check_nonneg,
    check_positive,
    check_start,
    check_vec,
    constant_yaw,
    hold_kinematics,
    set_field,
    smoothstep,
)


# ------------------------------------------------------------------------------------ fixed points
@dataclass(frozen=True)
class Hover(_TimedReference):
    """Hold a point.

    Parameters
    ----------
    point : (3,) position, m (ch. 6 hover: (0, 0, 1.2))
    duration : s, > 0
    yaw : rad
    """

    point: tuple[float, float, float] = (0.0, 0.0, 1.2)
    duration: float = 10.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "point", check_vec(self.point, 3, "point"))
        set_field(self, "duration", check_positive(self.duration, "duration"))
        set_field(self, "yaw", check_finite(self.yaw, "yaw"))

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        return hold_kinematics(t, self.point, self.yaw)


@dataclass(frozen=True)
class MoveToSetpoint(_TimedReference):
    """Hold ``start`` until ``t_start``, move to ``goal`` in ``move_time``, then hold ``goal``.

    The move follows the quintic smoothstep (minimum jerk, zero velocity and acceleration at both
    ends). ``move_time = 0`` gives a step at ``t_start`` (ch. 6 "move to a setpoint as fast as
    possible"); its velocity reference is then zero.

    Parameters
    ----------
    start, goal : (3,) positions, m
    duration : total duration, s (>= t_start + move_time)
    t_start : time the move begins, s
    move_time : duration of the move, s (>= 0)
    yaw : rad
    """

    start: tuple[float, float, float] = (0.0, 0.0, 1.2)
    goal: tuple[float, float, float] = (1.0, 0.0, 1.2)
    duration: float = 10.0
    t_start: float = 1.0
    move_time: float = 2.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "start", check_vec(self.start, 3, "start"))
        set_field(self, "goal", check_vec(self.goal, 3, "goal"))
        check_start(self)
        set_field(self, "move_time", check_nonneg(self.move_time, "move_time"))
        set_field(self, "duration", check_positive(self.duration, "duration"))
        if self.duration < self.t_start + self.move_time:
            raise ConfigError(
                f"duration: {self.duration} s is shorter than t_start + move_time = "
                f"{self.t_start + self.move_time} s"
            )

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        a, b = np.asarray(self.start), np.asarray(self.goal)
        if self.move_time == 0.0:
            S = (t > self.t_start).astype(float)
            dS = ddS = np.zeros_like(t)
        else:
            S, dS, ddS = smoothstep((t - self.t_start) / self.move_time)
            dS, ddS = dS / self.move_time, ddS / self.move_time**2
        d = b - a
        return (
            a + S[:, None] * d,
            dS[:, None] * d,
            ddS[:, None] * d,
            constant_yaw(t, self.yaw),
        )


@dataclass(frozen=True)
class SequentialSetpoints(_TimedReference):
    """Setpoints held in turn, ``dwell`` s each (ch. 6 "follow sequential setpoints").

    Setpoint ``k`` is the reference on ``[k dwell, (k+1) dwell)``; the change from setpoint
    ``k-1`` to ``k`` happens at ``k dwell`` as a step (``transition = 0``, as in the thesis) or as
    a quintic move lasting ``transition`` s. ``duration = len(points) * dwell``. Use
    :func:`random_setpoints` for setpoints 0.6–1.2 m apart.

    Parameters
    ----------
    points : sequence of (3,) positions, m (at least one)
    dwell : time per setpoint, s (> 0)
    transition : duration of each move, s (0 <= transition <= dwell)
    yaw : rad
    """

    points: tuple[tuple[float, float, float], ...] = (
        (0.0, 0.0, 1.2),
        (1.0, 0.0, 1.2),
        (1.0, 0.8, 1.5),
        (0.0, 0.0, 1.2),
    )
    dwell: float = 5.0
    transition: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        try:
            pts = list(self.points)
        except TypeError:
            raise ConfigError(
                f"points: expected a list of [x, y, z], got {self.points!r}"
            ) from None
        if not pts:
            raise ConfigError("points: at least one setpoint is needed")
        set_field(self, "points", tuple(check_vec(p, 3, f"points[{i}]") for i, p in enumerate(pts)))
        set_field(self, "dwell", check_positive(self.dwell, "dwell"))
        set_field(self, "transition", check_nonneg(self.transition, "transition"))
        if self.transition > self.dwell:
            raise ConfigError(f"transition: {self.transition} s exceeds dwell = {self.dwell} s")
        set_field(self, "yaw", check_finite(self.yaw, "yaw"))
        set_field(self, "duration", len(self.points) * self.dwell)

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        P = np.asarray(self.points)
        k = np.clip(np.floor(t / self.dwell).astype(int), 0, len(P) - 1)
        tau = t - k * self.dwell
        prev = P[np.maximum(k - 1, 0)]
        d = P[k] - prev
        if self.transition == 0.0:
            S = np.ones_like(t)
            dS = ddS = np.zeros_like(t)
        else:
            S, dS, ddS = smoothstep(tau / self.transition)
            dS, ddS = dS / self.transition, ddS / self.transition**2
        return (
            prev + S[:, None] * d,
            dS[:, None] * d,
            ddS[:, None] * d,
            constant_yaw(t, self.yaw),
        )


def random_setpoints(
    n: int,
    seed: int = 0,
    start: tuple[float, float, float] = (0.0, 0.0, 1.2),
    min_step: float = 0.6,
    max_step: float = 1.2,
    low: tuple[float, float, float] = (-1.5, -1.5, 0.6),
    high: tuple[float, float, float] = (1.5, 1.5, 2.0),
) -> tuple[tuple[float, float, float], ...]:
    """Seeded setpoints, consecutive ones ``min_step``–``max_step`` m apart, inside a box.

    Parameters
    ----------
    n : number of setpoints including ``start`` (>= 1)
    seed : random seed
    start : first setpoint, m
    min_step, max_step : distance between consecutive setpoints, m (thesis ch. 6: 0.6–1.2 m)
    low, high : (3,) corners of the allowed box, m

    Returns
    -------
    tuple of (x, y, z) tuples, m
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"n: expected an integer >= 1, got {n!r}")
    lo, hi = np.asarray(check_vec(low, 3, "low")), np.asarray(check_vec(high, 3, "high"))
    p = np.asarray(check_vec(start, 3, "start"))
    dmin, dmax = check_positive(min_step, "min_step"), check_positive(max_step, "max_step")
    if dmin > dmax:
        raise ConfigError(f"min_step: {dmin} exceeds max_step = {dmax}")
    if np.any(lo >= hi) or np.any(p < lo) or np.any(p > hi):
        raise ConfigError("low/high: need low < high with start inside the box")
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float]] = [(float(p[0]), float(p[1]), float(p[2]))]
    for i in range(1, n):
        for _ in range(10_000):
            d = rng.normal(size=3)
            q = p + rng.uniform(dmin, dmax) * d / np.linalg.norm(d)
            if np.all(q >= lo) and np.all(q <= hi):
                break
        else:
            raise ConfigError(f"low/high: box too small to place setpoint {i} {dmin}-{dmax} m away")
        p = q
        out.append((float(p[0]), float(p[1]), float(p[2])))
    return tuple(out)


@dataclass(frozen=True)
class SinusoidalHover(_TimedReference):
    """Hover at ``point`` with ``z(t) = z0 + amplitude sin(2 pi (t - t_start) / period)``.

    Chapters 3 and 4 (wind gust): hover at (0, 0, 1.3) m with z varying by ±0.5 m.

    Parameters
    ----------
    point : (3,) centre of the oscillation, m
    amplitude : m (> 0)
    period : s (> 0)
    duration : s (> t_start)
    t_start : start of the oscillation, s
    yaw : rad
    """

    point: tuple[float, float, float] = (0.0, 0.0, 1.3)
    amplitude: float = 0.5
    period: float = 10.0
    duration: float = 30.0
    t_start: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "point", check_vec(self.point, 3, "point"))
        set_field(self, "amplitude", check_positive(self.amplitude, "amplitude"))
        set_field(self, "period", check_positive(self.period, "period"))
        check_start(self)
        set_field(self, "duration", check_positive(self.duration, "duration"))
        if self.duration <= self.t_start:
            raise ConfigError(f"duration: {self.duration} s must exceed t_start = {self.t_start} s")

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        w = TWO_PI / self.period
        ph = w * (t - self.t_start)
        n = t.shape[0]
        pos = np.tile(np.asarray(self.point), (n, 1))
        vel, acc = np.zeros((n, 3)), np.zeros((n, 3))
        pos[:, 2] += self.amplitude * np.sin(ph)
        vel[:, 2] = self.amplitude * w * np.cos(ph)
        acc[:, 2] = -self.amplitude * w**2 * np.sin(ph)
        return pos, vel, acc, constant_yaw(t, self.yaw)
