"""Cascaded PID position controller — the baseline a PX4 user flies.

Position P -> velocity setpoint (plus the reference velocity), velocity PI -> acceleration
setpoint (plus the reference acceleration), then the thrust vector ``m (a + g e_z)`` is turned into
roll, pitch and collective thrust for the low-level attitude loop, with the reference yaw. Outputs
``[phi, theta, psi, F_z]`` (rad, N), clipped to the configured bounds.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, replace

import numpy as np

from aerolearn.config import require, require_number, require_positive, require_weights
from aerolearn.interfaces import (
    CommandKind,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.models.dynamics import attitude_from_thrust_vector, body_to_world_velocity
from aerolearn.models.layout import POS
from aerolearn.models.params import GRAVITY, VehicleParams


@dataclass(frozen=True)
class PidConfig:
    """Gains and limits of the cascaded PID (PX4-like defaults).

    Attributes
    ----------
    kp_pos : position gain per axis, 1/s
    kp_vel, ki_vel : velocity PI gains per axis (1/s, 1/s^2)
    max_tilt_deg : roll/pitch limit, deg
    thrust_min_g, thrust_max_g : thrust limits in units of the nominal weight m g
    integrator_limit : clamp of the velocity integrators, m/s
    rate_hz : controller rate, Hz
    mass : mass the controller assumes, kg
    """

    kp_pos: tuple[float, float, float] = (1.8, 1.8, 2.2)
    kp_vel: tuple[float, float, float] = (3.0, 3.0, 4.0)
    ki_vel: tuple[float, float, float] = (0.8, 0.8, 1.5)
    max_tilt_deg: float = 20.0
    thrust_min_g: float = 0.5
    thrust_max_g: float = 1.7
    integrator_limit: float = 2.0
    rate_hz: float = 50.0
    mass: float = 1.442

    def __post_init__(self) -> None:
        for f in ("kp_pos", "kp_vel", "ki_vel"):
            require_weights(getattr(self, f), 3, f"pid.{f}")
        require_number(self.max_tilt_deg, "pid.max_tilt_deg")
        require(0 < self.max_tilt_deg < 90, "pid.max_tilt_deg", "must be in (0, 90)")
        require_number(self.thrust_min_g, "pid.thrust_min_g")
        require_number(self.thrust_max_g, "pid.thrust_max_g")
        require(
            0 <= self.thrust_min_g < self.thrust_max_g, "pid.thrust_min_g", "must be < thrust_max_g"
        )
        require_positive(self.integrator_limit, "pid.integrator_limit", "m/s")
        require_positive(self.rate_hz, "pid.rate_hz", "Hz")
        require_positive(self.mass, "pid.mass", "kg")

    def bounds(self) -> tuple[list[float], list[float]]:
        """(lower, upper) of the command ``[phi, theta, psi, F_z]``."""
        tilt = math.radians(self.max_tilt_deg)
        mg = self.mass * GRAVITY
        return [-tilt, -tilt, -math.pi, self.thrust_min_g * mg], [
            tilt,
            tilt,
            math.pi,
            self.thrust_max_g * mg,
        ]


class PidController:
    """Cascaded PID position controller (satisfies :class:`aerolearn.interfaces.Controller`).

    Parameters
    ----------
    cfg : gains and limits (default :class:`PidConfig`)
    name : run label
    vehicle : the flown vehicle; its mass (kg) replaces ``cfg.mass``. Without a vehicle and
        without a ``cfg``, the controller assumes ``PidConfig.mass`` (1.442 kg, the 3D-printed
        tricopter) and warns, since a wrong mass biases the thrust feed-forward.
    """

    def __init__(
        self, cfg: PidConfig | None = None, name: str = "pid", vehicle: VehicleParams | None = None
    ):
        if vehicle is not None:
            cfg = replace(cfg or PidConfig(), mass=float(vehicle.mass))
        elif cfg is None:
            warnings.warn(
                f"PidController: no vehicle given; assuming mass {PidConfig.mass} kg "
                "(PidConfig.mass, the 3D-printed tricopter). Pass vehicle=... or "
                "PidConfig(mass=...)",
                UserWarning,
                stacklevel=2,
            )
        self.cfg = cfg or PidConfig()
        self.name = name
        self.rate_hz = self.cfg.rate_hz
        self._lo, self._hi = (np.array(b) for b in self.cfg.bounds())
        self.reset()

    @property
    def command_bounds(self) -> tuple[list[float], list[float]]:
        """(lower, upper) of the command ``[phi, theta, psi, F_z]`` (rad, N); see :meth:`PidConfig.bounds`."""
        return self.cfg.bounds()

    def reset(self) -> None:
        """Zero the integrators."""
        self._integ = np.zeros(3)
        self._last = np.array([0.0, 0.0, 0.0, self.cfg.mass * GRAVITY])

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """Command ``[phi, theta, psi, F_z]`` at time ``t`` (s) for the 12-state ``measurement``.

        A measurement with NaN or inf (a dropout) holds the previous command (``info["held"]``);
        one that is not a 12-vector raises :class:`~aerolearn.errors.ShapeError`.
        """
        t0 = time.perf_counter()
        c = self.cfg
        x = state_measurement(measurement, f"{self.name}: measurement")
        if not np.all(np.isfinite(x)):
            # no usable measurement: hold the previous command (bounded, finite)
            return ControlOutput(
                self._last.copy(), CommandKind.ATTITUDE_THRUST, self._info(t0, 1.0)
            )
        ref = reference.evaluate(t)
        pos, vel = x[POS], body_to_world_velocity(x)
        e_pos = ref.pos[0] - pos
        v_sp = np.asarray(c.kp_pos) * e_pos + ref.vel[0]
        e_vel = v_sp - vel
        dt = 1.0 / self.rate_hz
        self._integ = np.clip(self._integ + e_vel * dt, -c.integrator_limit, c.integrator_limit)
        a = np.asarray(c.kp_vel) * e_vel + np.asarray(c.ki_vel) * self._integ + ref.acc[0]
        f = c.mass * (a + np.array([0.0, 0.0, GRAVITY]))
        phi, theta, _ = attitude_from_thrust_vector(f, float(ref.yaw[0]))
        phi, theta = (
            float(np.clip(v, self._lo[i], self._hi[i])) for i, v in enumerate((phi, theta))
        )
        # altitude first: the thrust gives the demanded vertical force at the (clipped) tilt. The
        # magnitude |f| at a clipped tilt would climb whenever the horizontal demand saturates
        # (a 5 m reference step flew the vehicle away upwards)
        thrust = max(float(f[2]), 0.0) / (math.cos(phi) * math.cos(theta))
        cmd = np.clip(np.array([phi, theta, float(ref.yaw[0]), thrust]), self._lo, self._hi)
        if not np.all(np.isfinite(cmd)):  # a non-finite reference: hold, never command NaN
            return ControlOutput(
                self._last.copy(), CommandKind.ATTITUDE_THRUST, self._info(t0, 1.0)
            )
        self._last = cmd
        return ControlOutput(cmd, CommandKind.ATTITUDE_THRUST, self._info(t0, 0.0))

    def _info(self, t0: float, held: float) -> dict[str, float]:
        return {
            "solve_time_ms": (time.perf_counter() - t0) * 1e3,
            "held": held,
            "int_x": float(self._integ[0]),
            "int_y": float(self._integ[1]),
            "int_z": float(self._integ[2]),
        }
