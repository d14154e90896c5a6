"""Low-level attitude loop of the plant: attitude P + rate PID per axis (thesis §3.4.1.2).

The thesis's Pixhawk gains are in PX4's normalized units: the rate PID's output is a normalized
actuator demand in [-1, 1]. aerolearn maps it to a torque with a per-axis *torque scale*
``S_i = I_ii * rate_authority`` (N m per unit), so that the rate loop's crossover is
``P_rate * rate_authority`` rad/s whatever the airframe (default 300 s^-2: 30 rad/s for roll/pitch,
45 rad/s for yaw, well above the attitude loop's 6.5 rad/s). Torque demands are clipped to the
vehicle's ``max_torque``. The loop is written as CasADi expressions so that the plant can compile
it together with the integrator.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from aerolearn.config import require


@dataclass(frozen=True)
class AttitudeGains:
    """P-PID gains of one axis (PX4 normalized units)."""

    p_att: float
    p_rate: float
    i_rate: float
    d_rate: float


@dataclass(frozen=True)
class LowLevelConfig:
    """Configuration of the low-level loop.

    Attributes
    ----------
    roll, pitch, yaw : gains per axis (defaults: thesis §3.4.1.2)
    rate_authority : torque scale per unit of normalized output, divided by the axis inertia, s^-2
    integrator_limit : anti-windup clamp of each rate integrator, rad
    rate_hz : loop rate, Hz (a divisor of the plant rate)
    """

    roll: AttitudeGains = AttitudeGains(6.5, 0.1, 0.05, 0.002)
    pitch: AttitudeGains = AttitudeGains(6.5, 0.1, 0.05, 0.002)
    yaw: AttitudeGains = AttitudeGains(4.8, 0.15, 0.1, 0.0)
    rate_authority: float = 300.0
    integrator_limit: float = 2.0
    rate_hz: float = 500.0

    def __post_init__(self) -> None:
        for axis in ("roll", "pitch", "yaw"):
            g = getattr(self, axis)
            require(
                min(g.p_att, g.p_rate, g.i_rate, g.d_rate) >= 0 and g.p_att > 0 and g.p_rate > 0,
                f"low_level.{axis}",
                "gains must be >= 0 with positive P gains",
            )
        require(self.rate_authority > 0, "low_level.rate_authority", "must be positive")
        require(self.integrator_limit > 0, "low_level.integrator_limit", "must be positive")
        require(self.rate_hz > 0, "low_level.rate_hz", "must be positive")

    def gain_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_att, p_rate, i_rate, d_rate), each (3,)."""
        ax = (self.roll, self.pitch, self.yaw)
        p_att, p_rate, i_rate, d_rate = (
            np.array([getattr(g, f) for g in ax]) for f in ("p_att", "p_rate", "i_rate", "d_rate")
        )
        return p_att, p_rate, i_rate, d_rate


def attitude_pid_expr(
    cfg: LowLevelConfig,
    inertia_diag: np.ndarray,
    max_torque,
    att,
    rates,
    att_des,
    integ,
    prev_err,
    dt,
):
    """One low-level update (CasADi). Returns ``(torque (3,), integ_new (3,), err (3,))``."""
    p_att, p_rate, i_rate, d_rate = cfg.gain_arrays()
    e = att_des - att
    e_att = ca.vertcat(e[0], e[1], ca.atan2(ca.sin(e[2]), ca.cos(e[2])))
    rate_des = ca.DM(p_att) * e_att
    err = rate_des - rates
    lim = cfg.integrator_limit
    integ_new = ca.fmin(ca.fmax(integ + err * dt, -lim), lim)
    deriv = (err - prev_err) / dt
    u_norm = ca.DM(p_rate) * err + ca.DM(i_rate) * integ_new + ca.DM(d_rate) * deriv
    scale = ca.DM(np.asarray(inertia_diag) * cfg.rate_authority)
    tmax = ca.DM(np.asarray(max_torque, dtype=float))
    torque = ca.fmin(ca.fmax(scale * u_norm, -tmax), tmax)
    return torque, integ_new, err
