"""Piecewise-linear reference paths: the square (ch. 3 cascade study) and the chalk-wall survey.

A polyline with sharp corners has no finite velocity if flown at constant speed through the
corners. Here each straight segment is flown rest-to-rest: the speed rises from 0 to ``speed`` over
``ramp`` s (quintic smoothstep, so the acceleration is continuous), cruises, and falls back to 0 at
the next corner. Velocity and acceleration are therefore finite and continuous everywhere, the path
is exactly the polyline, and the cruise speed is exactly ``speed``. Each segment of length ``L``
takes ``L / speed + ramp`` s (the ramp is shortened to ``L / speed`` on short segments).
``ramp = 0`` flies every segment at constant speed (velocity jumps at the corners).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.references._common import (
    Kinematics,
    _TimedReference,
    check_finite,
    check_nonneg,
    check_positive,
    check_vec,
    constant_yaw,
    ramp_profile,
    set_field,
)


@dataclass(frozen=True)
class _Polyline:
    """Timing of a rest-to-rest flight along the vertices ``V`` (m+1, 3)."""

    V: np.ndarray
    u: np.ndarray  # (m, 3) unit directions
    T: np.ndarray  # (m,) segment times, s
    Tr: np.ndarray  # (m,) ramp times, s
    c: np.ndarray  # (m,) segment start times (relative), s
    speed: float

    @classmethod
    def build(cls, vertices: np.ndarray, speed: float, ramp: float) -> _Polyline:
        V = np.asarray(vertices, dtype=float)
        d = np.diff(V, axis=0)
        L = np.linalg.norm(d, axis=1)
        keep = L > 1e-12
        if not np.any(keep):
            raise ConfigError("vertices: the path has zero length")
        V = np.vstack([V[:1], V[1:][keep]])
        d, L = d[keep], L[keep]
        Tr = np.minimum(ramp, L / speed)
        T = L / speed + Tr
        c = np.concatenate([[0.0], np.cumsum(T)[:-1]])
        return cls(V=V, u=d / L[:, None], T=T, Tr=Tr, c=c, speed=speed)

    @property
    def total_time(self) -> float:
        return float(np.sum(self.T))

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.c, tau, side="right") - 1, 0, len(self.T) - 1)
        local = np.clip(tau - self.c[k], 0.0, self.T[k])
        s, ds, dds = ramp_profile(local, self.T[k], self.speed, self.Tr[k])
        u = self.u[k]
        return self.V[k] + s[:, None] * u, ds[:, None] * u, dds[:, None] * u


@dataclass(frozen=True)
class Square(_TimedReference):
    """A horizontal square flown corner to corner (ch. 3 cascade study, 1.5 m side).

    Starts at the corner ``center + (-side/2, -side/2)`` and visits the corners counter-clockwise
    (clockwise if ``clockwise``), ``laps`` times, stopping smoothly at each corner (see the module
    docstring). ``duration = t_start + 4 laps (side / speed + ramp)``.

    Parameters
    ----------
    side : m
    center : (2,) x-y centre, m
    z : height, m
    speed : cruise speed along each side, m/s
    laps : number of laps (integer >= 1)
    ramp : speed ramp time at each end of each side, s
    yaw : rad
    t_start : time the motion starts, s
    clockwise : visit the corners clockwise
    """

    if TYPE_CHECKING:  # set in __post_init__ (a derived value, not a dataclass field)
        _path: _Polyline = field(init=False, repr=False, compare=False)

    side: float = 1.5
    center: tuple[float, float] = (0.0, 0.0)
    z: float = 1.0
    speed: float = 0.5
    laps: int = 1
    ramp: float = 1.0
    yaw: float = 0.0
    t_start: float = 0.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        set_field(self, "side", check_positive(self.side, "side"))
        set_field(self, "center", check_vec(self.center, 2, "center"))
        set_field(self, "z", check_finite(self.z, "z"))
        set_field(self, "speed", check_positive(self.speed, "speed"))
        if isinstance(self.laps, bool) or not isinstance(self.laps, int) or self.laps < 1:
            raise ConfigError(f"laps: expected an integer >= 1, got {self.laps!r}")
        set_field(self, "ramp", check_nonneg(self.ramp, "ramp"))
        set_field(self, "yaw", check_finite(self.yaw, "yaw"))
        set_field(self, "t_start", check_nonneg(self.t_start, "t_start"))
        if not isinstance(self.clockwise, bool):
            raise ConfigError(f"clockwise: expected true or false, got {self.clockwise!r}")
        h = 0.5 * self.side
        corners = [(-h, -h), (h, -h), (h, h), (-h, h)]
        if self.clockwise:
            corners = [corners[0], *corners[:0:-1]]
        loop = [*corners * self.laps, corners[0]]
        V = np.array([(self.center[0] + x, self.center[1] + y, self.z) for x, y in loop])
        path = _Polyline.build(V, self.speed, self.ramp)
        set_field(self, "_path", path)
        set_field(self, "duration", self.t_start + path.total_time)

    @property
    def corners(self) -> np.ndarray:
        """The visited vertices, (4 laps + 1, 3), m."""
        return self._path.V.copy()

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        pos, vel, acc = self._path.evaluate(t - self.t_start)
        return pos, vel, acc, constant_yaw(t, self.yaw)


@dataclass(frozen=True)
class WallSurvey(_TimedReference):
    """A lawnmower survey parallel to a wall (§5.1, §5.5: chalk quarry, 0.5 m/s, 4.5 m away).

    The robot faces the wall (``yaw = wall_yaw``), whose surface lies ``wall_distance`` m ahead of
    the survey plane. Horizontal passes of length ``width`` along the wall at heights ``z_min``,
    ``z_min + row_spacing``, ... up to ``z_max`` are joined by vertical climbs of ``row_spacing``;
    the first pass starts at ``(origin, z_min)`` and runs to the robot's left. Corners are flown
    rest-to-rest (see the module docstring). In the thesis the yaw is additionally corrected from
    two distance sensors at ±10°; that correction belongs to the sensor model, not the reference.

    Parameters
    ----------
    speed : cruise speed, m/s
    wall_distance : distance from the survey plane to the wall, m
    origin : (2,) x-y start of the first pass, m
    wall_yaw : heading that faces the wall, rad
    width : length of each horizontal pass, m
    z_min, z_max : lowest and highest pass heights, m
    row_spacing : vertical distance between passes, m
    ramp : speed ramp time at each end of each segment, s
    t_start : time the motion starts, s
    """

    if TYPE_CHECKING:  # set in __post_init__ (a derived value, not a dataclass field)
        _path: _Polyline = field(init=False, repr=False, compare=False)

    speed: float = 0.5
    wall_distance: float = 4.5
    origin: tuple[float, float] = (0.0, 0.0)
    wall_yaw: float = 0.0
    width: float = 6.0
    z_min: float = 1.5
    z_max: float = 3.5
    row_spacing: float = 1.0
    ramp: float = 1.0
    t_start: float = 0.0

    def __post_init__(self) -> None:
        set_field(self, "speed", check_positive(self.speed, "speed"))
        set_field(self, "wall_distance", check_positive(self.wall_distance, "wall_distance"))
        set_field(self, "origin", check_vec(self.origin, 2, "origin"))
        set_field(self, "wall_yaw", check_finite(self.wall_yaw, "wall_yaw"))
        set_field(self, "width", check_positive(self.width, "width"))
        set_field(self, "z_min", check_positive(self.z_min, "z_min"))
        set_field(self, "z_max", check_positive(self.z_max, "z_max"))
        if self.z_max < self.z_min:
            raise ConfigError(f"z_max: {self.z_max} m is below z_min = {self.z_min} m")
        set_field(self, "row_spacing", check_positive(self.row_spacing, "row_spacing"))
        set_field(self, "ramp", check_nonneg(self.ramp, "ramp"))
        set_field(self, "t_start", check_nonneg(self.t_start, "t_start"))
        rows = math.floor((self.z_max - self.z_min) / self.row_spacing + 1e-9) + 1
        o = np.array([self.origin[0], self.origin[1], 0.0])
        left = self.width * self.tangent
        verts = []
        for i in range(rows):
            z = self.z_min + i * self.row_spacing
            a, b = (o, o + left) if i % 2 == 0 else (o + left, o)
            up = np.array([0.0, 0.0, z])
            verts += [a + up, b + up]
        path = _Polyline.build(np.array(verts), self.speed, self.ramp)
        set_field(self, "_path", path)
        set_field(self, "duration", self.t_start + path.total_time)

    @property
    def facing(self) -> np.ndarray:
        """Unit vector from the robot towards the wall (horizontal)."""
        return np.array([math.cos(self.wall_yaw), math.sin(self.wall_yaw), 0.0])

    @property
    def tangent(self) -> np.ndarray:
        """Unit vector along the wall, to the robot's left when facing it."""
        return np.array([-math.sin(self.wall_yaw), math.cos(self.wall_yaw), 0.0])

    @property
    def wall_point(self) -> np.ndarray:
        """A point of the wall surface (ahead of the first pass's start at z_min), m."""
        return np.array([self.origin[0], self.origin[1], self.z_min]) + (
            self.wall_distance * self.facing
        )

    @property
    def vertices(self) -> np.ndarray:
        """The corners of the survey path, (k, 3), m."""
        return self._path.V.copy()

    def _kinematics(self, t: np.ndarray) -> Kinematics:
        pos, vel, acc = self._path.evaluate(t - self.t_start)
        return pos, vel, acc, constant_yaw(t, self.wall_yaw)
