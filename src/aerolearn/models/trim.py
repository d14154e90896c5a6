"""Hover trim: the attitude and actuator commands that make a vehicle's state derivative zero.

A quadrotor hovers level with equal rotor speeds. A tilt-rotor tricopter must tilt its back rotor to
cancel the yaw moment, which also produces a sideways force, so it hovers slightly rolled; the trim
is found by a Newton solve on the symbolic model (:func:`aerolearn.models.rigid_body_ode`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from aerolearn.errors import SolverError
from aerolearn.models.allocation import Allocator
from aerolearn.models.dynamics import nominal_params, rigid_body_ode
from aerolearn.models.layout import POS
from aerolearn.models.params import VehicleKind, VehicleParams


@dataclass(frozen=True)
class Trim:
    """A hover equilibrium: roll, pitch (rad) and the actuator vector (4,)."""

    phi: float
    theta: float
    actuators: np.ndarray

    def state(self, position=(0.0, 0.0, 1.0)) -> np.ndarray:
        """The 12-state of the equilibrium at ``position`` (m)."""
        x = np.zeros(12)
        x[POS] = position
        x[6], x[7] = self.phi, self.theta
        return x


def hover_trim(vehicle: VehicleParams) -> Trim:
    """The hover equilibrium of ``vehicle`` (zero velocity, zero rates, zero yaw)."""
    alloc = Allocator(vehicle)
    u0 = alloc(np.array([vehicle.hover_thrust, 0, 0, 0]))
    if vehicle.kind is VehicleKind.QUADROTOR:
        return Trim(0.0, 0.0, u0)
    f = rigid_body_ode(vehicle)
    v = ca.SX.sym("v", 6)  # [phi, theta, O1, O2, O3, mu]
    x = ca.vertcat(0, 0, 0, 0, 0, 0, v[0], v[1], 0, 0, 0, 0)
    xdot = f(x, v[2:6], nominal_params(vehicle))
    g = ca.Function("g", [v], [xdot[3:6] / 10.0, xdot[9:12]])
    res = ca.Function("r", [v], [ca.vertcat(*g(v))])
    solver = ca.rootfinder("trim", "newton", res, {"abstol": 1e-12, "max_iter": 50})
    sol = solver(np.concatenate([[0.0, 0.0], u0])).full().ravel()
    if not np.all(np.isfinite(sol)) or np.max(np.abs(res(sol).full())) > 1e-8:
        raise SolverError(f"{vehicle.name}: hover trim did not converge")
    return Trim(float(sol[0]), float(sol[1]), sol[2:6])
