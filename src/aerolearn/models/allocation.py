"""Control allocations: thrust and moments -> actuator commands (thesis (3.5), (3.10)).

Quadrotor: the 4x4 linear map from squared rotor speeds to [F_z, tau_x, tau_y, tau_z] of (2.31) is
inverted. Tricopter (3.5): unknowns ``[O1^2, O2^2, O3^2 cos mu, O3^2 sin mu]``, solved linearly, then
``O3^2 = sqrt(a^2 + b^2)``, ``mu = atan2(b, a)``. Results are clipped to the actuator limits
(negative squared speeds become 0); the unclipped maps invert the wrench maps exactly.
"""

from __future__ import annotations

import math

import numpy as np

from aerolearn.models.params import VehicleKind, VehicleParams


def allocation_matrix(
    vehicle: VehicleParams, KF: float | None = None, Ktau: float | None = None
) -> np.ndarray:
    """Matrix A with ``[F_z, tau_x, tau_y, tau_z] = A @ s`` (s: squared speeds or (3.5)'s unknowns)."""
    kf = vehicle.KF if KF is None else KF
    kt = vehicle.Ktau if Ktau is None else Ktau
    l1, l2, l3 = vehicle.l1, vehicle.l2, vehicle.l3
    if vehicle.kind is VehicleKind.QUADROTOR:
        return np.array(
            [
                [kf, kf, kf, kf],
                [-kf * l2, kf * l2, kf * l2, -kf * l2],
                [-kf * l1, kf * l1, -kf * l1, kf * l1],
                [-kt, -kt, kt, kt],
            ]
        )
    # (3.5): columns act on [O1^2, O2^2, O3^2 cos(mu), O3^2 sin(mu)]
    return np.array(
        [
            [kf, kf, kf, 0.0],
            [-kf * l2, kf * l2, 0.0, 0.0],
            [-kf * l3, -kf * l3, kf * l1, kt],
            [kt, -kt, -kt, kf * l1],
        ]
    )


class Allocator:
    """Precomputed allocation for one vehicle (the inverse is computed once).

    ``KF``/``Ktau`` may differ from the vehicle's nominal values (e.g. an estimate)."""

    def __init__(self, vehicle: VehicleParams, KF: float | None = None, Ktau: float | None = None):
        self.vehicle = vehicle
        self._inv = np.linalg.inv(allocation_matrix(vehicle, KF, Ktau))
        self._omega_max2 = vehicle.omega_max**2
        self._tri = vehicle.kind is VehicleKind.TRICOPTER
        self._mu_max = vehicle.mu_max

    def __call__(self, wrench: np.ndarray, clip: bool = True) -> np.ndarray:
        """Actuator command (4,) for ``wrench = [F_z, tau_x, tau_y, tau_z]`` (N, N m)."""
        s = self._inv @ np.asarray(wrench, dtype=float)
        if not self._tri:
            if clip:
                s = np.clip(s, 0.0, self._omega_max2)
            return np.sqrt(np.maximum(s, 0.0)) if clip else np.sign(s) * np.sqrt(np.abs(s))
        a, b = s[2], s[3]
        o3sq = math.hypot(a, b)
        mu = math.atan2(b, a)
        o12 = s[:2]
        if clip:
            o12 = np.clip(o12, 0.0, self._omega_max2)
            o3sq = min(o3sq, self._omega_max2)
            mu = min(max(mu, -self._mu_max), self._mu_max)
        return np.array(
            [math.sqrt(max(o12[0], 0.0)), math.sqrt(max(o12[1], 0.0)), math.sqrt(o3sq), mu]
        )


def cascade_allocation(
    vehicle: VehicleParams, Fz: float, mu: float, KF: float | None = None
) -> np.ndarray:
    """(3.10): rotor speeds (3,) for a climb/descent thrust ``Fz`` (N) at the current tilt ``mu`` (rad)."""
    kf = vehicle.KF if KF is None else KF
    f = max(Fz, 0.0) / (3.0 * kf)
    return np.array([math.sqrt(f), math.sqrt(f), math.sqrt(f / max(math.cos(mu), 1e-3))])
