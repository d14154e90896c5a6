"""Three-axis FLC / SL-FLC position controller of an aerial robot (thesis §4.5.2, (4.34)-(4.42)).

Three second-order loops of :mod:`aerolearn.control.flc` (one per world axis x, y, z) compute a
desired world acceleration, which is inverted into the attitude-thrust command
``[phi_des, theta_des, psi_des, F_z]``
(:attr:`~aerolearn.interfaces.CommandKind.ATTITUDE_THRUST`) for the low-level attitude loop.
The controller runs at ``rate_hz`` (100 Hz in the thesis) and implements the
:class:`~aerolearn.interfaces.Controller` protocol.

How the errors are formed (a documented departure from the letter of (4.34)-(4.36))
------------------------------------------------------------------------------------
The thesis writes (4.34)-(4.36) with the *body* velocities u, v, w next to *world* position errors,
while its error dynamics (4.37)-(4.39) and its learning are per world axis. We make both consistent
by working in the world frame:

* position error ``e_p = p_ref - p`` (world), velocity error ``e_v = v_ref - R_EB(phi, theta, psi)
  [u, v, w]`` (world velocity from the measured body velocity), acceleration error the backward
  difference of ``e_v``;
* per axis ``a_i = a_ref,i + k_pos,i e_p,i + k_vel,i e_v,i - d_hat_i`` (the ``u_b`` of (4.10) plus
  the feedforward (4.4)); ``d_hat`` is an *acceleration* (m/s^2), as in (4.36) where it is
  multiplied by ``m``; gains and ``d_hat`` follow (4.17) and (4.19) per axis with (4.37)-(4.39);
* the required specific thrust ``a + g e_z`` is rotated by the reference yaw ``psi_des`` into the
  heading frame, ``(h_x, h_y, h_z)``, and inverted exactly for the ZYX attitude: ``theta_des =
  atan2(h_x, h_z)``, ``phi_des = atan2(-h_y, hypot(h_x, h_z))``, ``F_z = m h_z / (cos phi_des cos
  theta_des)`` (this keeps the vertical acceleration when the tilt is clipped).

At hover (zero rates, zero yaw, small angles) this coincides to first order with (4.34)-(4.36):
``theta = asin((qw - rv + u')/g)``, ``phi = asin((pw - ru - v')/(g cos theta))``,
``F_z = m(pv - qu + g cos phi cos theta + w')``; the Coriolis terms ``qw - rv`` etc. vanish in
the world frame, and the exact inversion avoids the thesis's ``g cos phi cos theta`` thrust, which
under-thrusts when tilted.
With zero errors and ``d_hat = 0`` the command is exactly hover: ``[0, 0, psi_ref, m g]``.

Bounds: ``|phi_des|, |theta_des| <= max_tilt_deg`` and ``F_z`` in ``thrust_bounds_g * m g``. A
non-finite measurement or reference never reaches the command: the controller then holds its last
command (hover before the first one), skips the learning step and reports ``fallback = 1``.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from aerolearn.config import require
from aerolearn.control.flc import (
    AxisGains,
    DeadZone,
    FlcMode,
    _Loop,
    _validate_common,
    validate_axis,
)
from aerolearn.interfaces import (
    CommandKind,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.models import GRAVITY

__all__ = [
    "INFO_KEYS",
    "AerialFlc",
    "AerialFlcConfig",
    "ThesisCase",
    "thesis_aerial_config",
]

#: keys of the info record of every step (same keys, always floats)
INFO_KEYS = (
    "k_x",
    "k_y",
    "k_z",
    "k_u",
    "k_v",
    "k_w",
    "d_hat_u",
    "d_hat_v",
    "d_hat_w",
    "c_x",
    "c_y",
    "c_z",
    "saturated",
    "fallback",
    "solve_time_ms",
)


@dataclass(frozen=True)
class AerialFlcConfig:
    """Configuration of :class:`AerialFlc` (defaults: (4.40)-(4.42), case I of §4.5.3).

    Attributes
    ----------
    mode : FLC, FLC-I or SL-FLC
    mass : nominal mass used by the inversion, kg (tricopter-3dp: 1.442)
    rate_hz : controller rate, Hz (thesis: 100); the update laws use ``dt = 1/rate_hz``
    x, y, z : per world axis :class:`~aerolearn.control.flc.AxisGains`: ``k_des = [k_pos, k_vel]``
        of (4.40) (1/s^2, 1/s), ``k0`` of (4.41), ``alpha`` of (4.42), ``alpha_d`` and ``d_hat0``
        (m/s^2) of §4.5.3
    dead_zone : Remark 21 thresholds (m, m/s, m/s^2)
    max_tilt_deg : bound on ``|phi_des|`` and ``|theta_des|``, deg
    thrust_bounds_g : ``[lo, hi]`` bounds of ``F_z`` as multiples of ``mass * g``
    d_hat_limit : bound on each ``|d_hat|``, m/s^2
    gain_limits : ``[min, max]`` projection of the adapted gains
    derivative_filter_hz : low-pass on the differenced velocity error, Hz (0 = raw difference)
    """

    mode: FlcMode = FlcMode.SL_FLC
    mass: float = 1.442
    rate_hz: float = 100.0
    x: AxisGains = field(
        default_factory=lambda: AxisGains(
            k_des=(4.5, 4.0), k0=(4.3, 3.8), alpha=(0.02, 0.02), alpha_d=0.2, d_hat0=0.15
        )
    )
    y: AxisGains = field(
        default_factory=lambda: AxisGains(
            k_des=(4.7, 4.1), k0=(4.5, 3.9), alpha=(0.02, 0.02), alpha_d=0.2, d_hat0=-0.02
        )
    )
    z: AxisGains = field(
        default_factory=lambda: AxisGains(
            k_des=(8.0, 3.8), k0=(7.7, 3.6), alpha=(0.03, 0.03), alpha_d=0.25, d_hat0=-0.3
        )
    )
    dead_zone: DeadZone = field(default_factory=lambda: DeadZone(e1=0.005, e2=0.01, e2_dot=0.0))
    max_tilt_deg: float = 20.0
    thrust_bounds_g: tuple[float, float] = (0.5, 1.7)
    d_hat_limit: float = 5.0
    gain_limits: tuple[float, float] = (0.1, 100.0)
    derivative_filter_hz: float = 0.0


class ThesisCase(enum.Enum):
    """The §4.5.3 case scenarios (they differ in ``alpha_d`` and the vehicle's mass)."""

    MASS_VARIATION = "mass-variation"
    GROUND_EFFECT = "ground-effect"
    WIND_GUST = "wind-gust"


_CASE_ALPHA_D = {
    ThesisCase.MASS_VARIATION: (0.2, 0.2, 0.25),
    ThesisCase.GROUND_EFFECT: (0.2, 0.2, 0.5),
    ThesisCase.WIND_GUST: (0.4, 0.4, 0.4),
}


def thesis_aerial_config(
    case: ThesisCase,
    mode: FlcMode = FlcMode.SL_FLC,
    mass: float | None = None,
    d_hat0: tuple[float, float, float] | None = None,
) -> AerialFlcConfig:
    """The §4.5.3 configuration of ``case`` for ``mode``.

    Parameters
    ----------
    case : scenario; sets ``alpha_d`` (and ``mass = 1.410`` kg for the ground effect case, whose
        foam was removed)
    mode : FLC (fixed gains (4.40), fixed ``d_hat0``) or SL-FLC ((4.41), (4.42))
    mass : nominal mass, kg (overrides the case's)
    d_hat0 : initial (FLC: fixed) disturbance estimates, m/s^2; default the thesis's
        ``(0.15, -0.02, -0.3)``, which trimmed the real tricopter's hover: in simulation, where the
        model is exact, pass the simulator's trim (usually zeros) instead
    """
    base = AerialFlcConfig(mode=mode)
    ad = _CASE_ALPHA_D[case]
    if mass is None:
        mass = 1.410 if case is ThesisCase.GROUND_EFFECT else base.mass
    d0 = d_hat0 if d_hat0 is not None else (base.x.d_hat0, base.y.d_hat0, base.z.d_hat0)
    axes = [
        replace(g, alpha_d=a, d_hat0=float(d))
        for g, a, d in zip((base.x, base.y, base.z), ad, d0, strict=True)
    ]
    return replace(base, mass=float(mass), x=axes[0], y=axes[1], z=axes[2])


class AerialFlc:
    """FLC / FLC-I / SL-FLC position controller (three loops), a :class:`Controller`.

    Parameters
    ----------
    config : validated at construction; an SL-FLC axis violating (4.29) raises
        :class:`~aerolearn.errors.ConfigError` quoting the numbers
    name : controller name in logs (default: the mode's value, e.g. ``"sl-flc"``)

    Notes
    -----
    The ``estimate`` argument of :meth:`step` is ignored: SL-FLC learns its own disturbance.
    """

    def __init__(self, config: AerialFlcConfig, name: str | None = None) -> None:
        c = config
        require(
            isinstance(c.mass, int | float) and math.isfinite(c.mass) and c.mass > 0,
            "mass",
            f"must be a finite positive mass in kg, got {c.mass!r}",
        )
        require(
            isinstance(c.rate_hz, int | float) and math.isfinite(c.rate_hz) and c.rate_hz > 0,
            "rate_hz",
            f"must be > 0, got {c.rate_hz!r}",
        )
        require(
            math.isfinite(c.max_tilt_deg) and 0 < c.max_tilt_deg < 90,
            "max_tilt_deg",
            f"must be in (0, 90), got {c.max_tilt_deg!r}",
        )
        lo, hi = c.thrust_bounds_g
        require(
            0 <= lo < hi and math.isfinite(hi),
            "thrust_bounds_g",
            f"needs 0 <= lo < hi, got {c.thrust_bounds_g!r}",
        )
        dt = 1.0 / c.rate_hz
        _validate_common(dt, c.dead_zone, c.d_hat_limit, c.gain_limits, c.derivative_filter_hz)
        for axis in ("x", "y", "z"):
            validate_axis(c.mode, getattr(c, axis), where=axis)
        self.config = config
        self.name = name if name is not None else c.mode.value
        self.rate_hz = float(c.rate_hz)
        self._loops = tuple(
            _Loop(
                c.mode,
                getattr(c, a),
                dt,
                c.dead_zone,
                c.d_hat_limit,
                c.gain_limits,
                c.derivative_filter_hz,
            )
            for a in ("x", "y", "z")
        )
        self._m = float(c.mass)
        self._tilt = math.radians(c.max_tilt_deg)
        self._fmin = lo * c.mass * GRAVITY
        self._fmax = hi * c.mass * GRAVITY
        self.reset()

    def reset(self) -> None:
        """Restore ``k(0)`` and ``d_hat(0)``; forget integrators, derivative and last command."""
        for lp in self._loops:
            lp.reset()
        self._last: tuple[float, float, float, float] | None = None
        self._saturated = 0.0

    # -- core --------------------------------------------------------------------------------
    def update(
        self,
        state: list[float],
        ref_pos: list[float],
        ref_vel: list[float],
        ref_acc: list[float],
        ref_yaw: float,
    ) -> tuple[float, float, float, float]:
        """One sample of learning and control law from plain floats (no validation).

        Parameters
        ----------
        state : the 12 measured states (world position m, body velocity m/s, ZYX Euler rad, body
            rates rad/s), finite
        ref_pos, ref_vel, ref_acc : reference position (m), world velocity (m/s), acceleration
            (m/s^2)
        ref_yaw : reference yaw = ``psi_des``, rad

        Returns
        -------
        ``(phi_des, theta_des, psi_des, F_z)`` in rad, rad, rad, N (bounded).
        """
        x, y, z, u, v, w, phi, theta, psi = state[:9]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        vx = ct * cp * u + (sf * st * cp - sp * cf) * v + (cf * st * cp + sf * sp) * w
        vy = ct * sp * u + (sf * st * sp + cp * cf) * v + (cf * st * sp - sf * cp) * w
        vz = -st * u + sf * ct * v + cf * ct * w
        lx, ly, lz = self._loops
        ax = ref_acc[0] + lx.feedback(ref_pos[0] - x, ref_vel[0] - vx)
        ay = ref_acc[1] + ly.feedback(ref_pos[1] - y, ref_vel[1] - vy)
        az = ref_acc[2] + lz.feedback(ref_pos[2] - z, ref_vel[2] - vz)
        cy, sy = math.cos(ref_yaw), math.sin(ref_yaw)
        hx = cy * ax + sy * ay
        hy = cy * ay - sy * ax
        hz = az + GRAVITY
        hz_a = hz if hz > 0.05 * GRAVITY else 0.05 * GRAVITY
        th = math.atan2(hx, hz_a)
        ph = math.atan2(-hy, math.hypot(hx, hz_a))
        lim = self._tilt
        sat = 0.0
        if th > lim or th < -lim:
            th = lim if th > 0 else -lim
            sat = 1.0
        if ph > lim or ph < -lim:
            ph = lim if ph > 0 else -lim
            sat = 1.0
        fz = self._m * hz / (math.cos(ph) * math.cos(th))
        if fz < self._fmin or fz > self._fmax:
            fz = self._fmin if fz < self._fmin else self._fmax
            sat = 1.0
        self._saturated = sat
        return (ph, th, ref_yaw, fz)

    # -- Controller protocol ------------------------------------------------------------------
    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """The command at time ``t`` (s) from the 12-state ``measurement``.

        Raises
        ------
        ShapeError
            if ``measurement`` does not have 12 entries (a programming error, not a fault).
        """
        meas = state_measurement(measurement, "measurement")
        state = meas.tolist()
        ref = reference.evaluate(t)
        rp = ref.pos[0].tolist()
        rv = ref.vel[0].tolist()
        ra = ref.acc[0].tolist()
        yaw = float(ref.yaw[0])
        t0 = time.perf_counter()
        fallback = 0.0
        if all(math.isfinite(s) for s in state[:9]) and all(
            math.isfinite(s) for s in (*rp, *rv, *ra, yaw)
        ):
            cmd = self.update(state, rp, rv, ra, yaw)
            if all(math.isfinite(s) for s in cmd):
                self._last = cmd
            else:  # pragma: no cover - defensive: the law is finite for finite inputs
                cmd = self._hold(yaw)
                fallback = 1.0
        else:
            cmd = self._hold(yaw)
            fallback = 1.0
            for lp in self._loops:
                lp.forget_derivative()
        elapsed_ms = (time.perf_counter() - t0) * 1e3
        lx, ly, lz = self._loops
        info = {
            "k_x": lx.k1,
            "k_y": ly.k1,
            "k_z": lz.k1,
            "k_u": lx.k2,
            "k_v": ly.k2,
            "k_w": lz.k2,
            "d_hat_u": lx.compensated,
            "d_hat_v": ly.compensated,
            "d_hat_w": lz.compensated,
            "c_x": lx.c,
            "c_y": ly.c,
            "c_z": lz.c,
            "saturated": self._saturated,
            "fallback": fallback,
            "solve_time_ms": elapsed_ms,
        }
        return ControlOutput(np.array(cmd, dtype=float), CommandKind.ATTITUDE_THRUST, info)

    def _hold(self, yaw: float) -> tuple[float, float, float, float]:
        if self._last is not None:
            return self._last
        psi = yaw if math.isfinite(yaw) else 0.0
        return (0.0, 0.0, psi, self._m * GRAVITY)

    def command_bounds(self) -> tuple[list[float], list[float]]:
        """``(lower, upper)`` of the command ``[phi, theta, psi, F_z]`` (rad, N)."""
        return (
            [-self._tilt, -self._tilt, -math.pi, self._fmin],
            [self._tilt, self._tilt, math.pi, self._fmax],
        )

    @property
    def gains(self) -> tuple[float, float, float, float, float, float]:
        """Current ``[k_x, k_y, k_z, k_u, k_v, k_w]``."""
        lx, ly, lz = self._loops
        return (lx.k1, ly.k1, lz.k1, lx.k2, ly.k2, lz.k2)

    @property
    def d_hat(self) -> tuple[float, float, float]:
        """Current ``[d_hat_u, d_hat_v, d_hat_w]`` (m/s^2; FLC-I: minus the integral action)."""
        lx, ly, lz = self._loops
        return (lx.compensated, ly.compensated, lz.compensated)
