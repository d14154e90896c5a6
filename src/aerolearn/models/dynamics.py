"""The single symbolic source of truth for aerolearn's dynamics (CasADi).

Everything that needs a model — the NMPC and NMHE problems, the FLC, the plant simulator — builds on
the functions of this module, so that they all agree by construction (and tests prove it).

Conventions (thesis §2.3): world frame z up; body frame x forward, y left, z along thrust.

* 12-state rigid body ``x = [x, y, z, u, v, w, phi, theta, psi, p, q, r]``: world position (m), body
  velocity (m/s), ZYX Euler angles (rad), body rates (rad/s); kinematics (2.27), force equations
  (2.28), moment equations (2.29) written as ``I w' = tau - w x (I w)`` with the full inertia tensor
  (identical to (2.29)), rotor model (2.30), wrench maps (2.31) and (2.32).
* 6-state translational model ``x = [x, y, z, vx, vy, vz]`` with *world-frame* velocities, inputs
  ``[phi, theta, psi, F_z]`` and parameters ``[m, F_x, F_y, F_z]`` (kg; world-frame disturbance
  forces, N). This is the equivalent of the thesis's body-velocity model (3.4) with p, q, r fed as
  online data: the same Newton equation expressed in the world frame needs no body rates, which
  keeps the NMPC/NMHE parameter vector small. Body velocities are recovered as ``R_EB^T v``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from aerolearn.models.layout import POS, RATES, VEL
from aerolearn.models.params import GRAVITY, VehicleKind, VehicleParams

#: names of the 12 states
STATE_NAMES = ("x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
#: names of the 6 translational states (world-frame velocities)
TRANS_STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz")
#: names of the high-level inputs
TRANS_INPUT_NAMES = ("phi", "theta", "psi", "Fz")
#: names of the translational model's parameters
TRANS_PARAM_NAMES = ("m", "Fx", "Fy", "Fz_dist")
#: names of the rigid body's parameters (world-frame extra force, body-frame extra torque)
RB_PARAM_NAMES = ("m", "KF", "Ktau", "fx", "fy", "fz", "taux", "tauy", "tauz")

NX, NX_TRANS, NU = 12, 6, 4


def rotation_zyx(phi, theta, psi):
    """R_EB of (2.27): body -> world rotation for ZYX Euler angles (CasADi or NumPy scalars)."""
    if all(isinstance(a, float) for a in (phi, theta, psi)):
        # float64 scalars: ``math`` at a fraction of the cost (the same values as NumPy where its
        # ufuncs call libm, as on x86-64 without AVX-512: identical on 400k random samples)
        lib = math
    else:
        lib = ca if any(isinstance(a, ca.SX | ca.MX | ca.DM) for a in (phi, theta, psi)) else np
    cf, sf = lib.cos(phi), lib.sin(phi)
    ct, st = lib.cos(theta), lib.sin(theta)
    cp, sp = lib.cos(psi), lib.sin(psi)
    rows = [
        [ct * cp, sf * st * cp - sp * cf, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cp * cf, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ]
    if lib is np or lib is math:
        return np.array(rows, dtype=float)
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def euler_rate_matrix(phi, theta):
    """T_EB of (2.27): body rates -> Euler-angle rates."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, tt = ca.cos(theta), ca.tan(theta)
    return ca.vertcat(
        ca.horzcat(1, sf * tt, cf * tt),
        ca.horzcat(0, cf, -sf),
        ca.horzcat(0, sf / ct, cf / ct),
    )


def wrench_expr(vehicle: VehicleParams, u, KF, Ktau):
    """Body force and moment (2.31)/(2.32) of actuator inputs ``u`` (CasADi expressions).

    Quadrotor ``u = [Omega_1..Omega_4]`` (rad/s); tricopter ``u = [Omega_1, Omega_2, Omega_3, mu]``.
    Returns ``(F (3,), tau (3,))`` in N and N m.
    """
    l1, l2, l3 = vehicle.l1, vehicle.l2, vehicle.l3
    if vehicle.kind is VehicleKind.QUADROTOR:
        F = [KF * u[i] ** 2 for i in range(4)]
        T = [Ktau * u[i] ** 2 for i in range(4)]
        force = ca.vertcat(0, 0, F[0] + F[1] + F[2] + F[3])
        tau = ca.vertcat(
            (F[1] + F[2] - (F[0] + F[3])) * l2,
            (F[1] + F[3] - (F[0] + F[2])) * l1,
            T[2] + T[3] - (T[0] + T[1]),
        )
        return force, tau
    F = [KF * u[i] ** 2 for i in range(3)]
    T = [Ktau * u[i] ** 2 for i in range(3)]
    mu = u[3]
    cm, sm = ca.cos(mu), ca.sin(mu)
    force = ca.vertcat(0, -F[2] * sm, F[0] + F[1] + F[2] * cm)
    tau = ca.vertcat(
        (F[1] - F[0]) * l2,
        F[2] * cm * l1 - (F[0] + F[1]) * l3 + T[2] * sm,
        T[0] - T[1] - T[2] * cm + F[2] * sm * l1,
    )
    return force, tau


def rigid_body_from_wrench(vehicle: VehicleParams, x, force_b, tau_b, m, f_world, tau_extra):
    """12-state derivative (2.27)-(2.29) for body force ``force_b``/moment ``tau_b`` (CasADi)."""
    vel_b = x[VEL]
    phi, theta, psi = x[6], x[7], x[8]
    w = x[RATES]
    R = rotation_zyx(phi, theta, psi)
    pos_dot = R @ vel_b
    ang_dot = euler_rate_matrix(phi, theta) @ w
    # (2.28): gravity and the extra world force rotated into the body frame
    g_b = R.T @ ca.vertcat(0, 0, -GRAVITY)
    vel_dot = -ca.cross(w, vel_b) + g_b + (force_b + R.T @ f_world) / m
    inertia = ca.DM(vehicle.inertia)
    tau = tau_b + tau_extra
    w_dot = ca.solve(inertia, tau - ca.cross(w, inertia @ w))
    return ca.vertcat(pos_dot, vel_dot, ang_dot, w_dot)


def rigid_body_ode(vehicle: VehicleParams) -> ca.Function:
    """CasADi function ``f(x[12], u[4], p[9]) -> xdot[12]`` of the 12-state rigid body.

    ``p = [m, KF, Ktau, fx, fy, fz, taux, tauy, tauz]``: mass (kg), rotor coefficients, an extra
    world-frame force (N) and body-frame torque (N m) supplied by disturbances.
    """
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", len(RB_PARAM_NAMES))
    force_b, tau_b = wrench_expr(vehicle, u, p[1], p[2])
    xdot = rigid_body_from_wrench(vehicle, x, force_b, tau_b, p[0], p[3:6], p[6:9])
    return ca.Function("rigid_body", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def wrench_function(vehicle: VehicleParams) -> ca.Function:
    """CasADi function ``wrench(u[4], KF, Ktau) -> (F[3], tau[3])`` of (2.31)/(2.32)."""
    u = ca.SX.sym("u", NU)
    KF, Ktau = ca.SX.sym("KF"), ca.SX.sym("Ktau")
    force, tau = wrench_expr(vehicle, u, KF, Ktau)
    return ca.Function("wrench", [u, KF, Ktau], [force, tau], ["u", "KF", "Ktau"], ["F", "tau"])


def nominal_params(vehicle: VehicleParams) -> np.ndarray:
    """The rigid body's parameter vector with no disturbance: ``[m, KF, Ktau, 0...]``."""
    return np.array([vehicle.mass, vehicle.KF, vehicle.Ktau, 0, 0, 0, 0, 0, 0], dtype=float)


def translational_expr(x, u, p):
    """World-frame translational derivative (CasADi): see the module docstring."""
    R = rotation_zyx(u[0], u[1], u[2])
    acc = R @ ca.vertcat(0, 0, u[3]) / p[0] + p[1:4] / p[0] - ca.vertcat(0, 0, GRAVITY)
    return ca.vertcat(x[VEL], acc)


def translational_ode() -> ca.Function:
    """CasADi function ``f(x[6], u[4], p[4]) -> xdot[6]`` of the 6-state translational model.

    ``x = [x, y, z, vx, vy, vz]`` (world), ``u = [phi, theta, psi, F_z]`` (rad, N), ``p = [m, F_x,
    F_y, F_z,dist]`` (kg, N in the world frame).
    """
    x = ca.SX.sym("x", NX_TRANS)
    u = ca.SX.sym("u", NU)
    p = ca.SX.sym("p", len(TRANS_PARAM_NAMES))
    return ca.Function(
        "translational", [x, u, p], [translational_expr(x, u, p)], ["x", "u", "p"], ["xdot"]
    )


def rk4(f: ca.Function, dt: float, steps: int = 1, name: str = "rk4") -> ca.Function:
    """Discretize ``f(x, u, p)`` with ``steps`` RK4 steps over ``dt`` (s): ``F(x, u, p) -> x+``."""
    sx = f.sx_in()
    x, u, p = sx[0], sx[1], sx[2]
    h = dt / steps
    xk = x
    for _ in range(steps):
        k1 = f(xk, u, p)
        k2 = f(xk + h / 2 * k1, u, p)
        k3 = f(xk + h / 2 * k2, u, p)
        k4 = f(xk + h * k3, u, p)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x, u, p], [xk], ["x", "u", "p"], ["xf"])


def rk4_variable_step(f: ca.Function) -> ca.Function:
    """One RK4 step of ``f(x, u, p)`` over a step ``h`` (s) given at call time: ``F(x, u, p, h)``
    (the delay predictions of the NMPC and the cascade, whose step is the remaining delay)."""
    x, u, p = f.sx_in()
    h = ca.SX.sym("h")
    k1 = f(x, u, p)
    k2 = f(x + h / 2 * k1, u, p)
    k3 = f(x + h / 2 * k2, u, p)
    k4 = f(x + h * k3, u, p)
    return ca.Function("rk4_h", [x, u, p, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])


def body_to_world_velocity(x12: np.ndarray) -> np.ndarray:
    """World-frame velocity (m/s) of a 12-state ``(12,)`` -> ``(3,)``, or of states ``(n, 12)`` ->
    ``(n, 3)``: ``R_EB(phi, theta, psi) @ [u, v, w]`` (body velocity in m/s, ZYX Euler angles in rad).

    The one home of this rotation for NumPy states (the controllers, disturbances, faults,
    environments and log writers call it). A batch is rotated at once (every row's
    :func:`rotation_zyx` as arrays, contracted with :func:`numpy.einsum`: the same arithmetic, in
    the same order, as writing out the three products); one state goes through the matrix product
    of its rotation, which may round differently, by at most about 1e-15 m/s.
    """
    x = np.asarray(x12, dtype=float)
    if x.ndim == 1:
        return rotation_zyx(x[6], x[7], x[8]) @ x[VEL]
    return np.einsum("ijn,nj->ni", rotation_zyx(x[:, 6], x[:, 7], x[:, 8]), x[:, VEL])


def to_translational(x12: np.ndarray) -> np.ndarray:
    """The 6-state translational vector ``[pos, world velocity]`` of a 12-state vector."""
    return np.concatenate([x12[POS], body_to_world_velocity(x12)])


def attitude_from_thrust_vector(f_world: np.ndarray, yaw: np.ndarray | float):
    """Roll, pitch (rad) and thrust (N) whose body z axis carries the world force ``f_world``.

    ``f_world`` is (3,) or (n, 3) in N, ``yaw`` (rad) scalar or (n,). Inverse of
    ``R_EB(phi, theta, yaw) @ [0, 0, thrust] = f_world`` for ZYX angles; returns arrays (or floats).
    """
    f = np.atleast_2d(np.asarray(f_world, dtype=float))
    psi = np.broadcast_to(np.asarray(yaw, dtype=float), f.shape[:1])
    c, s = np.cos(psi), np.sin(psi)
    bx = c * f[:, 0] + s * f[:, 1]
    by = -s * f[:, 0] + c * f[:, 1]
    bz = f[:, 2]
    thrust = np.sqrt(bx * bx + by * by + bz * bz)
    safe = np.where(thrust > 1e-9, thrust, 1.0)
    phi = np.where(thrust > 1e-9, np.arcsin(np.clip(-by / safe, -1.0, 1.0)), 0.0)
    theta = np.where(thrust > 1e-9, np.arctan2(bx, bz), 0.0)
    if np.ndim(f_world) == 1:
        return float(phi[0]), float(theta[0]), float(thrust[0])
    return phi, theta, thrust
