"""The thesis's closed reference trajectories — circles and the figure-8 — as frozen, validated
dataclasses, with the conventions of :mod:`aerolearn.references.trajectories` (the
:class:`~aerolearn.interfaces.Reference` protocol, analytic derivatives, the position held before
``t_start`` and after ``duration``, :class:`~aerolearn.errors.ConfigError` naming the field).

* :class:`Circle` — horizontal circle, r = 1.5 m, 1 m/s, z = 1.5 m (ch. 3 payload drop);
* :class:`TwoHeightCircle` — circle r = 1 m whose z alternates high/low (ch. 3, 4 ground effect);
* :class:`SlantedCircle` — circle r = 1 m in a tilted plane (ch. 3 wind gust);
* :class:`FigureEight` — lemniscate of Gerono, 2.6 m × 1.3 m (ch. 4 mass variation).

Speeds and periods the thesis does not state (slanted circle 0.5 m/s, figure-8 12 s per lap) are
choices of aerolearn; every one is a field. The two-height circle's 0.42 m/s (a 15-s lap) is read
off Fig. 3.9, whose climbs come at about 15 s and 30 s.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.interfaces import MAX_REFERENCE_SPEED_M_S
from aerolearn.references._common import (
    TWO_PI,
    Kinematics,
    Started,
    _TimedReference,
    check_finite,
    check_nonneg,
    check_positive,
    check_start,
    check_vec,
    constant_yaw,
    ramp_profile,
    set_field,
    smoothstep,
)


def _resolve_duration(
    obj: Started, laps: float | None, duration: float | None, lap_time: float, extra: float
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
    check_start(ref)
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
        check_start(self)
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
        check_start(self)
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
