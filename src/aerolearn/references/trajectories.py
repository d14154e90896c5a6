"""The thesis's reference trajectories as frozen, validated dataclasses.

Every class implements :class:`~aerolearn.interfaces.Reference`: ``duration`` (s),
``evaluate(t)`` and ``window(t0, dt, n)``. Velocities and accelerations are the analytic time
derivatives of the position. Before ``t_start`` (where a class has one) and after ``duration`` the
position is held at its boundary value with zero velocity and acceleration. Invalid values raise
:class:`~aerolearn.errors.ConfigError` naming the field.

* :class:`Hover` — a fixed point (ch. 6: (0, 0, 1.2) m);
* :class:`MoveToSetpoint` — quintic (minimum-jerk) move from a start to a goal, or a step (ch. 6);
* :class:`SequentialSetpoints` — setpoints held ``dwell`` s each, 0.6–1.2 m apart (ch. 6; see
  :func:`random_setpoints`);
* :class:`SinusoidalHover` — hover with sinusoidal z, ±0.5 m (ch. 3, 4 wind gust);
* :class:`Circle` — horizontal circle, r = 1.5 m, 1 m/s, z = 1.5 m (ch. 3 payload drop);
* :class:`TwoHeightCircle` — circle r = 1 m whose z alternates high/low (ch. 3, 4 ground effect);
* :class:`SlantedCircle` — circle r = 1 m in a tilted plane (ch. 3 wind gust);
* :class:`FigureEight` — lemniscate of Gerono, 2.6 m × 1.3 m (ch. 4 mass variation).

Speeds and periods the thesis does not state (slanted circle 0.5 m/s, figure-8 12 s per lap,
sinusoid period 10 s) are choices of aerolearn; every one is a field. The two-height circle's
0.42 m/s (a 15-s lap) is read off Fig. 3.9, whose climbs come at about 15 s and 30 s.

Piecewise-linear paths (:class:`~aerolearn.references.paths.Square`,
:class:`~aerolearn.references.paths.WallSurvey`) live in :mod:`aerolearn.references.paths`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.interfaces import MAX_REFERENCE_SPEED_M_S
from aerolearn.references._common import (
    Kinematics,
    _TimedReference,
    check_finite,
    check_nonneg,
    check_positive,
    check_vec,
    constant_yaw,
    hold_kinematics,
    ramp_profile,
    set_field,
    smoothstep,
)

TWO_PI = 2.0 * math.pi


class _Started(Protocol):
    """A reference with a start time (s) and a constant yaw (rad), as the checks below read."""

    @property
    def t_start(self) -> float: ...

    @property
    def yaw(self) -> float: ...


def _check_start(obj: _Started) -> None:
    set_field(obj, "t_start", check_nonneg(obj.t_start, "t_start"))
    set_field(obj, "yaw", check_finite(obj.yaw, "yaw"))


def _resolve_duration(
    obj: _Started, laps: float | None, duration: float | None, lap_time: float, extra: float
) -> None:
    """Set ``laps`` and ``duration`` (= t_start + laps * lap_time + extra) from whichever is given."""
    t_start = obj.t_start
    if laps is None and duration is None:
        laps = 1.0
    if laps is not None:
        laps = check_positive(laps, "laps")
    if duration is not None:
        duration = check_positive(duration, "duration")
        implied = (duration - t_start - extra) / lap_time
        if implied <= 0.0:
            raise ConfigError(
                f"duration: {duration} s leaves no time for motion after t_start = {t_start} s "
                f"and ramps of {extra} s in total"
            )
        if laps is not None and not math.isclose(laps, implied, rel_tol=1e-9, abs_tol=1e-9):
            raise ConfigError(
                f"laps/duration: give one of them (laps = {laps} implies duration = "
                f"{t_start + laps * lap_time + extra} s, got {duration} s)"
            )
        laps = implied
    else:
        assert laps is not None  # given, or 1.0 when neither was
        duration = t_start + laps * lap_time + extra
    set_field(obj, "laps", float(laps))
    set_field(obj, "duration", float(duration))


def _circle(
    center: np.ndarray, e1: np.ndarray, e2: np.ndarray, r: float, phi, dphi, ddphi
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration on the circle ``c + r (cos phi e1 + sin phi e2)``."""
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    radial = c * e1 + s * e2
    tangent = -s * e1 + c * e2
    pos = center + r * radial
    vel = r * dphi[:, None] * tangent
    acc = r * ddphi[:, None] * tangent - r * (dphi**2)[:, None] * radial
    return pos, vel, acc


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
        _check_start(self)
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
        _check_start(self)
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


# ------------------------------------------------------------------------------------------ circles
def _circle_phase(
    ref: Circle | SlantedCircle, t: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angle, rate, angular acceleration of a circle flown at ``ref.speed`` with ramps."""
    sign = -1.0 if ref.clockwise else 1.0
    assert ref.duration is not None  # resolved from laps in __post_init__
    s, ds, dds = ramp_profile(t - ref.t_start, ref.duration - ref.t_start, ref.speed, ref.ramp)
    return (
        ref.start_angle + sign * s / radius,
        sign * ds / radius,
        sign * dds / radius,
    )


def _check_reachable_speed(speed: float, field: str) -> None:
    """Refuse a reference speed (m/s) that no multirotor can reach."""
    if speed >= MAX_REFERENCE_SPEED_M_S:
        raise ConfigError(
            f"{field}: {speed:g} m/s is a speed no multirotor can reach (the speed of sound is "
            f"{MAX_REFERENCE_SPEED_M_S:g} m/s)"
        )


def _check_ramps_fit(ref: Circle | SlantedCircle | FigureEight, motion: str) -> None:
    """Refuse a motion shorter than its ramps, naming what makes it short (``motion``)."""
    ramp = ref.ramp
    assert ref.duration is not None  # resolved by _resolve_duration before this check
    moving = ref.duration - ref.t_start
    if moving < 2.0 * ramp:
        raise ConfigError(
            f"ramp: the motion ({motion}) takes {moving - ramp:.3g} s, less than the ramp of "
            f"{ramp:g} s (ramping up and down needs {2 * ramp:g} s of the {moving:.3g} s in "
            "motion): fly more laps or a longer duration, lower the speed, or shorten the ramp"
        )


def _check_circle_common(ref: Circle | SlantedCircle) -> None:
    set_field(ref, "radius", check_positive(ref.radius, "radius"))
    set_field(ref, "speed", check_positive(ref.speed, "speed"))
    _check_reachable_speed(ref.speed, "speed")
    set_field(ref, "start_angle", check_finite(ref.start_angle, "start_angle"))
    set_field(ref, "ramp", check_nonneg(ref.ramp, "ramp"))
    if not isinstance(ref.clockwise, bool):
        raise ConfigError(f"clockwise: expected true or false, got {ref.clockwise!r}")
    _check_start(ref)
    lap_time = TWO_PI * ref.radius / ref.speed
    _resolve_duration(ref, ref.laps, ref.duration, lap_time, ref.ramp)
    _check_ramps_fit(
        ref,
        f"{ref.laps:g} laps of {TWO_PI * ref.radius:.3g} m at {ref.speed:g} m/s, "
        f"{lap_time:.3g} s a lap",
    )


@dataclass(frozen=True)
class Circle(_TimedReference):
    """A horizontal circle flown at constant speed (ch. 3 payload drop: r = 1.5 m, 1 m/s, z = 1.5 m).

    Position ``(cx + r cos phi, cy + r sin phi, z)`` with ``phi = start_angle ± s / r`` and ``s``
    the arc length flown since ``t_start``. With ``ramp > 0`` the speed rises smoothly from 0 over
    ``ramp`` s (quintic smoothstep) and falls back to 0 over the last ``ramp`` s, so the circle can
    start from and end at rest; otherwise the speed jumps to ``speed`` at ``t_start``. To start at
    a given point ``q``, choose ``center = q - r (cos a, sin a)`` and ``start_angle = a``.

    Give ``laps`` or ``duration`` (neither: one lap); the other is derived:
    ``duration = t_start + laps 2 pi r / speed + ramp``.

    Parameters
    ----------
    radius : m
    speed : cruise speed along the circle, m/s
    center : (2,) x-y centre, m
    z : height, m
    laps : number of laps (may be fractional)
    duration : total duration, s
    start_angle : angle of the starting point, rad
    yaw : constant yaw, rad
    t_start : time the motion starts (the start point is held before), s
    ramp : speed ramp time at each end, s
    clockwise : fly clockwise (seen from above) instead of counter-clockwise
    """

    radius: float = 1.5
    speed: float = 1.0
    center: tuple[float, float] = (0.0, 0.0)
    z: float = 1.5
    laps: float | None = None
    duration: float | None = None  # type: ignore[assignment]
    start_angle: float = 0.0
    yaw: float = 0.0
    t_start: float = 0.0
    ramp: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        set_field(self, "center", check_vec(self.center, 2, "center"))
        set_field(self, "z", check_finite(self.z, "z"))
        _check_circle_common(self)

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        phi, dphi, ddphi = _circle_phase(self, t, self.radius)
        c = np.array([self.center[0], self.center[1], self.z])
        pos, vel, acc = _circle(
            c, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), self.radius, phi, dphi, ddphi
        )
        return pos, vel, acc, constant_yaw(t, self.yaw)


@dataclass(frozen=True)
class SlantedCircle(_TimedReference):
    """A circle in a tilted plane (ch. 3 wind gust, r = 1 m).

    The plane is the horizontal plane rotated by ``tilt`` about the y axis and then by
    ``tilt_azimuth`` about the world z axis: with ``R = Rz(tilt_azimuth) Ry(tilt)``, the position
    is ``center + r (cos phi R e_x + sin phi R e_y)``, so z varies by ``± r sin(tilt)``. Timing
    (``laps``/``duration``, ``ramp``, ``t_start``) as in :class:`Circle`.

    Parameters
    ----------
    radius : m
    speed : m/s
    center : (3,) centre, m
    tilt : inclination of the plane, rad (|tilt| < pi/2)
    tilt_azimuth : direction of the tilt axis, rad
    laps, duration, start_angle, yaw, t_start, ramp, clockwise : see :class:`Circle`
    """

    radius: float = 1.0
    speed: float = 0.5
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    tilt: float = 0.3
    tilt_azimuth: float = 0.0
    laps: float | None = None
    duration: float | None = None  # type: ignore[assignment]
    start_angle: float = 0.0
    yaw: float = 0.0
    t_start: float = 0.0
    ramp: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        set_field(self, "center", check_vec(self.center, 3, "center"))
        set_field(self, "tilt", check_finite(self.tilt, "tilt"))
        if abs(self.tilt) >= math.pi / 2:
            raise ConfigError(f"tilt: |tilt| must be < pi/2 rad, got {self.tilt}")
        set_field(self, "tilt_azimuth", check_finite(self.tilt_azimuth, "tilt_azimuth"))
        _check_circle_common(self)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """The in-plane unit vectors ``(R e_x, R e_y)``."""
        ct, st = math.cos(self.tilt), math.sin(self.tilt)
        ca, sa = math.cos(self.tilt_azimuth), math.sin(self.tilt_azimuth)
        e1 = np.array([ca * ct, sa * ct, -st])
        e2 = np.array([-sa, ca, 0.0])
        return e1, e2

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        phi, dphi, ddphi = _circle_phase(self, t, self.radius)
        e1, e2 = self.basis()
        pos, vel, acc = _circle(np.asarray(self.center), e1, e2, self.radius, phi, dphi, ddphi)
        return pos, vel, acc, constant_yaw(t, self.yaw)


class HeightSection(enum.Enum):
    """How long each high or low section of a :class:`TwoHeightCircle` lasts."""

    HALF_LAP = "half-lap"
    LAP = "lap"


@dataclass(frozen=True)
class TwoHeightCircle(_TimedReference):
    """A circle whose height alternates between ``z_high`` and ``z_low`` (ground effect).

    The x-y motion is a constant-speed circle from ``t_start``. The flight is split into
    ``2 n_low + 1`` sections of half a lap or a lap each (``section``), alternately high and low,
    starting and ending high: areas I, III, V high and II, IV low for ``n_low = 2`` (Fig. 4.7). Each
    height change is a quintic transition of ``transition`` s centred on the section boundary.
    :meth:`low_sections` gives the time intervals at the low height.

    Defaults are ch. 3 (0.7 m ↔ 0.15 m); :meth:`chapter4` gives 0.8 m ↔ 0.125 m.

    Parameters
    ----------
    radius : m
    speed : m/s
    center : (2,) x-y centre, m
    z_high, z_low : heights, m (0 < z_low < z_high)
    section : length of each section (half lap or lap)
    n_low : number of low sections (>= 1)
    transition : duration of each height change, s (0 <= transition < section time)
    start_angle, yaw, t_start, clockwise : see :class:`Circle`
    """

    radius: float = 1.0
    # one lap per 15 s: Fig. 3.9's climbs are at ~15 s and ~30 s (half a lap per section)
    speed: float = 0.42
    center: tuple[float, float] = (0.0, 0.0)
    z_high: float = 0.7
    z_low: float = 0.15
    section: HeightSection = HeightSection.HALF_LAP
    n_low: int = 2
    transition: float = 2.0
    start_angle: float = 0.0
    yaw: float = 0.0
    t_start: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        set_field(self, "radius", check_positive(self.radius, "radius"))
        set_field(self, "speed", check_positive(self.speed, "speed"))
        set_field(self, "center", check_vec(self.center, 2, "center"))
        set_field(self, "z_high", check_positive(self.z_high, "z_high"))
        set_field(self, "z_low", check_positive(self.z_low, "z_low"))
        if self.z_low >= self.z_high:
            raise ConfigError(f"z_low: {self.z_low} m must be below z_high = {self.z_high} m")
        try:
            set_field(self, "section", HeightSection(self.section))
        except ValueError:
            raise ConfigError(f"section: {self.section!r} is not 'half-lap' or 'lap'") from None
        if isinstance(self.n_low, bool) or not isinstance(self.n_low, int) or self.n_low < 1:
            raise ConfigError(f"n_low: expected an integer >= 1, got {self.n_low!r}")
        set_field(self, "transition", check_nonneg(self.transition, "transition"))
        if self.transition >= self.section_time:
            raise ConfigError(
                f"transition: {self.transition} s must be shorter than a section "
                f"({self.section_time:.3f} s)"
            )
        set_field(self, "start_angle", check_finite(self.start_angle, "start_angle"))
        if not isinstance(self.clockwise, bool):
            raise ConfigError(f"clockwise: expected true or false, got {self.clockwise!r}")
        _check_start(self)
        set_field(self, "duration", self.t_start + (2 * self.n_low + 1) * self.section_time)

    @classmethod
    def chapter4(cls, **overrides) -> TwoHeightCircle:
        """The ch. 4 (SL-FLC) variant: 0.8 m ↔ 0.125 m."""
        return cls(**{"z_high": 0.8, "z_low": 0.125, **overrides})

    @property
    def section_time(self) -> float:
        """Duration of one high or low section, s."""
        frac = 0.5 if HeightSection(self.section) is HeightSection.HALF_LAP else 1.0
        return frac * TWO_PI * self.radius / self.speed

    def _boundaries(self) -> np.ndarray:
        j = np.arange(1, 2 * self.n_low + 1)
        return self.t_start + j * self.section_time

    def low_sections(self, include_transitions: bool = False) -> list[tuple[float, float]]:
        """Time intervals ``(t0, t1)`` (s) of the low sections (areas II, IV, ...).

        Parameters
        ----------
        include_transitions : if true, the intervals run from the start of the descent to the end
            of the climb; otherwise (default) only the times spent fully at ``z_low``.
        """
        b = self._boundaries()
        h = 0.5 * self.transition * (-1.0 if include_transitions else 1.0)
        return [(float(b[2 * k] + h), float(b[2 * k + 1] - h)) for k in range(self.n_low)]

    def _height(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b = self._boundaries()
        tr = self.transition
        frac = np.zeros_like(t)
        dfrac = np.zeros_like(t)
        ddfrac = np.zeros_like(t)
        for j, bj in enumerate(b):
            sign = 1.0 if j % 2 == 0 else -1.0  # even index: descent, odd: climb
            if tr == 0.0:
                frac += sign * (t >= bj)
                continue
            S, dS, ddS = smoothstep((t - (bj - 0.5 * tr)) / tr)
            frac += sign * S
            dfrac += sign * dS / tr
            ddfrac += sign * ddS / tr**2
        dz = self.z_low - self.z_high
        return self.z_high + dz * frac, dz * dfrac, dz * ddfrac

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        sign = -1.0 if self.clockwise else 1.0
        w = sign * self.speed / self.radius
        phi = self.start_angle + w * (t - self.t_start)
        pos, vel, acc = _circle(
            np.array([self.center[0], self.center[1], 0.0]),
            np.array([1.0, 0.0, 0.0]),
            np.array([0.0, 1.0, 0.0]),
            self.radius,
            phi,
            np.full_like(t, w),
            np.zeros_like(t),
        )
        pos[:, 2], vel[:, 2], acc[:, 2] = self._height(t)
        return pos, vel, acc, constant_yaw(t, self.yaw)


# -------------------------------------------------------------------------------------- figure 8
@dataclass(frozen=True)
class FigureEight(_TimedReference):
    """A figure-8 (lemniscate of Gerono), ch. 4 mass variation: 2.6 m × 1.3 m.

    ``x = cx + (length/2) sin phi``, ``y = cy + (width/2) sin 2phi``, flown with the phase rate
    ``2 pi / period`` (ramped as in :class:`Circle` when ``ramp > 0``). It starts at the centre,
    heading along +x (+y component too), and spans ``length`` along x and ``width`` along y.

    Parameters
    ----------
    length : extent along x, m
    width : extent along y, m
    center : (2,) x-y centre, m
    z : height, m
    period : time per lap at cruise rate, s
    laps, duration, yaw, t_start, ramp : see :class:`Circle` (``duration = t_start + laps period
        + ramp``)
    """

    length: float = 2.6
    width: float = 1.3
    center: tuple[float, float] = (0.0, 0.0)
    z: float = 1.0
    period: float = 12.0
    laps: float | None = None
    duration: float | None = None  # type: ignore[assignment]
    yaw: float = 0.0
    t_start: float = 0.0
    ramp: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "length", check_positive(self.length, "length"))
        set_field(self, "width", check_positive(self.width, "width"))
        set_field(self, "center", check_vec(self.center, 2, "center"))
        set_field(self, "z", check_finite(self.z, "z"))
        set_field(self, "period", check_positive(self.period, "period"))
        set_field(self, "ramp", check_nonneg(self.ramp, "ramp"))
        _check_start(self)
        _resolve_duration(self, self.laps, self.duration, self.period, self.ramp)
        _check_ramps_fit(self, f"{self.laps:g} laps of {self.period:g} s")

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        w = TWO_PI / self.period
        assert self.duration is not None  # resolved from laps in __post_init__
        phi, dphi, ddphi = ramp_profile(
            t - self.t_start, self.duration - self.t_start, w, self.ramp
        )
        a, b = 0.5 * self.length, 0.5 * self.width
        n = t.shape[0]
        p, dp, ddp = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        p[:, 0] = self.center[0] + a * np.sin(phi)
        p[:, 1] = self.center[1] + b * np.sin(2 * phi)
        p[:, 2] = self.z
        dp[:, 0] = a * np.cos(phi)
        dp[:, 1] = 2 * b * np.cos(2 * phi)
        ddp[:, 0] = -a * np.sin(phi)
        ddp[:, 1] = -4 * b * np.sin(2 * phi)
        vel = dp * dphi[:, None]
        acc = ddp * (dphi**2)[:, None] + dp * ddphi[:, None]
        return p, vel, acc, constant_yaw(t, self.yaw)
