"""Wind disturbances: the thesis's fans (chapters 3 and 4: :class:`FanGust`, :func:`thesis_fans`)
and the outdoor wind of chapter 5 (:class:`OutdoorWind`, (5.22)). Each is a
:class:`~aerolearn.sim.disturbances.Disturbance` with a compiled form (see that module)."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from aerolearn.config import require
from aerolearn.models.dynamics import body_to_world_velocity
from aerolearn.sim.disturbances import (
    AIR_DENSITY,
    Disturbance,
    Effect,
    SymbolicEffect,
    world_velocity_sx,
)


# --------------------------------------------------------------------------- fans
class WindLevel(enum.Enum):
    """The thesis's three fan speed levels (m/s at the hover point)."""

    LEVEL_1 = 1
    LEVEL_2 = 2
    LEVEL_3 = 3

    @property
    def speed_range(self) -> tuple[float, float]:
        """(min, max) wind speed, m/s (thesis Fig. 3.11e)."""
        return {1: (2.4, 3.0), 2: (3.3, 3.7), 3: (3.8, 4.2)}[self.value]


@dataclass(frozen=True)
class Fan:
    """An industrial fan at ``position`` (m) blowing along the unit vector ``direction``."""

    position: tuple[float, float, float]
    direction: tuple[float, float, float]


def thesis_fans(distance: float = 2.5, chapter: int = 3) -> tuple[Fan, ...]:
    """The two fans of ch. 3 (2.5 m away, blowing along +x and -y) or ch. 4 (2.2 m, -x and +y)."""
    s = 1.0 if chapter == 3 else -1.0
    return (
        Fan(position=(-s * distance, 0.0, 1.0), direction=(s, 0.0, 0.0)),
        Fan(position=(0.0, s * distance, 1.0), direction=(0.0, -s, 0.0)),
    )


@dataclass(frozen=True)
class FanGust(Disturbance):
    """Wind from fans: drag ``F = 1/2 rho CdA |v_rel| v_rel`` with ``v_rel = v_wind - v_vehicle``.

    The wind speed of each fan is drawn once per run uniformly in the level's range (the speed at the
    hover point, ``reference_distance`` from the fan), decays as ``reference_distance / d`` along the
    axis (d >= 0.5 m) and as ``exp(-(r/jet_radius)^2)`` across it, and carries turbulence: a seeded
    Ornstein–Uhlenbeck process of relative intensity ``turbulence`` and time constant ``gust_tau``.
    ``speed_range`` (m/s) overrides the level's range (ch. 4 used 4.2–4.8 m/s).
    ``cda`` (m^2) is calibrated so that level 2 (3.5 m/s) gives ~1.5 N per fan at the hover point,
    inside the NMHE's +-4 N bounds (3.7).
    """

    fans: tuple[Fan, ...] = thesis_fans()
    level: WindLevel = WindLevel.LEVEL_2
    cda: float = 0.2
    jet_radius: float = 1.2
    reference_distance: float = 2.5
    turbulence: float = 0.1
    gust_tau: float = 0.5
    t_start: float = 0.0
    speed_range: tuple[float, float] | None = None
    #: this run's realisation (drawn by :meth:`reset`; not part of the configuration)
    _run: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        require(self.cda > 0, "FanGust.cda", "must be positive (m^2)")
        if self.speed_range is not None:
            lo, hi = self.speed_range
            require(
                0 <= lo <= hi,
                "FanGust.speed_range",
                "must be (min, max) with 0 <= min <= max (m/s)",
            )
        require(self.jet_radius > 0, "FanGust.jet_radius", "must be positive (m)")
        require(0 <= self.turbulence < 1, "FanGust.turbulence", "must be in [0, 1)")
        require(self.gust_tau > 0, "FanGust.gust_tau", "must be positive (s)")

    def reset(self, rng: np.random.Generator, duration: float) -> None:
        lo, hi = self.speed_range if self.speed_range is not None else self.level.speed_range
        n = len(self.fans)
        speeds = rng.uniform(lo, hi, size=n)
        # OU turbulence sampled at 100 Hz over the run, interpolated at apply time
        dt = 0.01
        steps = int(duration / dt) + 2
        a = math.exp(-dt / self.gust_tau)
        noise = rng.standard_normal((steps, n)) * math.sqrt(1 - a * a)
        g = np.zeros((steps, n))
        for k in range(1, steps):
            g[k] = a * g[k - 1] + noise[k]
        self._run["speeds"] = speeds
        self._run["gust"] = 1.0 + self.turbulence * g
        self._run["gust_dt"] = dt
        pos = np.array([f.position for f in self.fans], dtype=float)
        d = np.array([f.direction for f in self.fans], dtype=float)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        self._run["pos"] = pos
        self._run["dir"] = d
        # the same numbers as Python floats, for the per-event scalar evaluation
        self._run["fans"] = [
            (float(sp), *(float(v) for v in pi), *(float(v) for v in di))
            for sp, pi, di in zip(speeds, pos, d, strict=True)
        ]

    def wind_velocity(self, t: float, p: np.ndarray) -> np.ndarray:
        """World wind velocity (3,) at time ``t`` (s) and position ``p`` (m)."""
        return np.array(self._wind(t, float(p[0]), float(p[1]), float(p[2])))

    def _wind(self, t: float, px: float, py: float, pz: float) -> tuple[float, float, float]:
        """:meth:`wind_velocity` in scalar arithmetic (a disturbance event costs a few
        microseconds instead of a dozen NumPy calls on two-row arrays); the operations and their
        order are those of the array form, so the result is the same to the last bit."""
        if t < self.t_start:
            return (0.0, 0.0, 0.0)
        run = self._run
        gust = run["gust"]
        k = min(int(t / run["gust_dt"]), gust.shape[0] - 1)
        g = gust[k].tolist()
        ref, jet = self.reference_distance, self.jet_radius
        out: list[float] | None = None
        for i, (sp, ox, oy, oz, dx, dy, dz) in enumerate(run["fans"]):
            rx, ry, rz = px - ox, py - oy, pz - oz
            axial = (rx * dx + rz * dz) + ry * dy  # NumPy's einsum pairs the terms this way
            qx, qy, qz = rx - axial * dx, ry - axial * dy, rz - axial * dz
            radial = math.sqrt(qx * qx + qy * qy + qz * qz)
            speed = sp * g[i] * ref / max(axial, 0.5)
            e = radial / jet
            speed *= math.exp(-(e * e)) * (1.0 if axial > 0 else 0.0)
            if out is None:
                out = [speed * dx, speed * dy, speed * dz]
            else:
                out[0] += speed * dx
                out[1] += speed * dy
                out[2] += speed * dz
        return (0.0, 0.0, 0.0) if out is None else (out[0], out[1], out[2])

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        vw = body_to_world_velocity(x).tolist()
        wx, wy, wz = self._wind(t, float(x[0]), float(x[1]), float(x[2]))
        rx, ry, rz = wx - vw[0], wy - vw[1], wz - vw[2]
        c = 0.5 * AIR_DENSITY * self.cda * math.sqrt(rx * rx + ry * ry + rz * rz)
        f = eff.force
        f[0] += c * rx
        f[1] += c * ry
        f[2] += c * rz

    def run_params(self) -> tuple[float, ...]:
        # the drag factor as apply forms it: (0.5 * rho) * CdA, then times |v_rel|
        head = (
            self.t_start,
            self.reference_distance,
            self.jet_radius,
            0.5 * AIR_DENSITY * self.cda,
        )
        return tuple(float(v) for v in head) + tuple(v for fan in self._run["fans"] for v in fan)

    def run_tables(self) -> tuple[tuple[float, np.ndarray], ...]:
        return ((float(self._run["gust_dt"]), self._run["gust"]),)

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        # _wind and apply, operation for operation
        t_start, ref, jet, drag = p[0], p[1], p[2], p[3]
        g = rows[0]
        out: list[ca.SX] | None = None
        for i in range(len(self.fans)):
            sp, ox, oy, oz, dx, dy, dz = (p[4 + 7 * i + j] for j in range(7))
            rx, ry, rz = x[0] - ox, x[1] - oy, x[2] - oz
            axial = (rx * dx + rz * dz) + ry * dy
            qx, qy, qz = rx - axial * dx, ry - axial * dy, rz - axial * dz
            radial = ca.sqrt(qx * qx + qy * qy + qz * qz)
            speed = sp * g[i] * ref / ca.fmax(axial, 0.5)
            e = radial / jet
            speed = speed * (ca.exp(-(e * e)) * ca.if_else(axial > 0, 1.0, 0.0))
            if out is None:
                out = [speed * dx, speed * dy, speed * dz]
            else:
                out = [out[0] + speed * dx, out[1] + speed * dy, out[2] + speed * dz]
        zero = ca.SX(0.0)
        before = t < t_start
        wind = [zero] * 3 if out is None else [ca.if_else(before, zero, o) for o in out]
        vw = world_velocity_sx(x)
        rx, ry, rz = wind[0] - vw[0], wind[1] - vw[1], wind[2] - vw[2]
        c = drag * ca.sqrt(rx * rx + ry * ry + rz * rz)
        f = eff.force
        eff.force = [f[0] + c * rx, f[1] + c * ry, f[2] + c * rz]


# --------------------------------------------------------------------------- outdoor wind


def wind_shape(
    t: Any,
    period: Any,
    sin: Callable = math.sin,
    cos: Callable = math.cos,
    four: Any = 4,
    three: Any = 3,
    two: Any = 2,
) -> Any:
    """The noise-free shape of the outdoor wind (5.22) at time ``t`` (s) for ``period`` (s):
    ``0.5 sin^4(4 pi t/T) + cos^3(pi t/T) + sin^2(2 pi t/T) + sin(2 pi t/T)`` (dimensionless; the
    force is ``f_m`` times it along ``delta``).

    One formula for the three places that evaluate it: scalars (``math.sin``, ``math.cos``, the
    simulator's Python path), arrays (``numpy.sin``, ``numpy.cos``, the reports) and CasADi
    symbols (``casadi.sin``, ``casadi.cos``, the compiled plant step, which passes the exponents
    as parameters: CasADi writes a constant power as products, Python's ``**`` calls ``pow``).
    """
    return (
        0.5 * sin(4 * math.pi * t / period) ** four
        + cos(math.pi * t / period) ** three
        + sin(2 * math.pi * t / period) ** two
        + sin(2 * math.pi * t / period)
    )


@dataclass(frozen=True)
class OutdoorWind(Disturbance):
    """Outdoor wind force of thesis (5.22)::

        F(t) = delta * { f_m (0.5 sin^4(4 pi t/T) + cos^3(pi t/T) + sin^2(2 pi t/T) + sin(2 pi t/T)) + w }

    with w ~ N(0, sigma_w^2) white noise (drawn per 0.01 s). Thesis Fig. 5.4: delta = [0.5, 0.5, 0],
    f_m = 3 N, T = 10 s, sigma_w = 0.3; sweep f_m in 1-5 N, T in 2-20 s.
    """

    delta: tuple[float, float, float] = (0.5, 0.5, 0.0)
    f_m: float = 3.0
    period: float = 10.0
    sigma_w: float = 0.3
    #: this run's realisation (drawn by :meth:`reset`; not part of the configuration)
    _run: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        require(self.period > 0, "OutdoorWind.period", "must be positive (s)")
        require(self.sigma_w >= 0, "OutdoorWind.sigma_w", "must be >= 0")

    def reset(self, rng: np.random.Generator, duration: float) -> None:
        self._run["noise"] = rng.standard_normal(int(duration / 0.01) + 2) * self.sigma_w

    def force(self, t: float) -> np.ndarray:
        """The force (3,) at time ``t`` (s), N."""
        return np.asarray(self.delta) * self._scale(t)

    def _scale(self, t: float) -> float:
        """``f_m * shape(t) + w(t)``, N: the force is ``delta`` times it."""
        shape = wind_shape(t, self.period, math.sin, math.cos)
        noise = self._run["noise"]
        return self.f_m * shape + float(noise[min(int(t / 0.01), len(noise) - 1)])

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        # per component, as ``eff.force += self.force(t)`` does it (the same numbers)
        s, f = self._scale(t), eff.force
        dx, dy, dz = self.delta
        f[0] += dx * s
        f[1] += dy * s
        f[2] += dz * s

    def run_params(self) -> tuple[float, ...]:
        # the exponents of _scale as parameters: CasADi writes a constant power as products,
        # Python's ``**`` calls pow(), and the two can differ in the last bit
        return (float(self.period), float(self.f_m), *(float(v) for v in self.delta), 4.0, 3.0, 2.0)

    def run_tables(self) -> tuple[tuple[float, np.ndarray], ...]:
        noise = self._run["noise"]
        return ((0.01, noise.reshape(len(noise), 1)),)

    def symbolic_apply(
        self, t: ca.SX, x: ca.SX, p: ca.SX, rows: list[ca.SX], eff: SymbolicEffect
    ) -> None:
        T, f_m, dx, dy, dz, four, three, two = (p[j] for j in range(8))
        shape = wind_shape(t, T, ca.sin, ca.cos, four, three, two)
        s = f_m * shape + rows[0][0]
        f = eff.force
        eff.force = [f[0] + dx * s, f[1] + dy * s, f[2] + dz * s]
