"""Frame conversion between PX4 (NED world, FRD body) and aerolearn (world z up, body z along thrust).

aerolearn's world frame is x north, y west, z up (NWU) and its body frame is x forward, y left,
z up along the thrust (FLU). Both are PX4's frames turned by 180 degrees about their x axis, so
with ``D = diag(1, -1, -1)``:

* world vectors (position, velocity): ``p_aero = D p_ned`` -> ``(x, -y, -z)``;
* body vectors (rates, specific force, thrust): ``w_aero = D w_frd`` -> ``(p, -q, -r)``;
* attitude: ``R_aero = D R_ned_frd D``; for ZYX Euler angles ``(phi, -theta, -psi)``.

PX4's quaternions are Hamilton ``[w, x, y, z]`` rotating FRD body vectors into NED.
See ``docs/logs.md``.
"""

from __future__ import annotations

import numpy as np

#: the 180-degree turn about x that maps NED to NWU and FRD to FLU
D = np.diag([1.0, -1.0, -1.0])


def flip_vector(v: np.ndarray) -> np.ndarray:
    """``D v`` for (n, 3) or (3,) vectors: NED -> NWU or FRD -> FLU (same units as ``v``)."""
    a = np.asarray(v, dtype=float)
    return a * np.array([1.0, -1.0, -1.0])


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of Hamilton quaternions ``q`` (n, 4) ``[w, x, y, z]``.

    The quaternions are normalised first; a zero quaternion gives NaN rows (callers check).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = (q / np.where(n > 0, n, np.nan)).T
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (n, 3) ``[phi, theta, psi]`` (rad) of rotations ``R`` (n, 3, 3).

    Inverse of :func:`aerolearn.models.dynamics.rotation_zyx` for ``|theta| < pi/2``.
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    phi = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    theta = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    psi = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.column_stack([phi, theta, psi])


def ned_frd_to_aerolearn(R_ned_frd: np.ndarray) -> np.ndarray:
    """``D R D``: PX4's FRD->NED rotation (n, 3, 3) as aerolearn's FLU->NWU rotation."""
    return D @ np.asarray(R_ned_frd, dtype=float) @ D


def align_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions (n, 4) lie in one hemisphere (for interpolation)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    flips = np.ones(len(q))
    flips[1:] = np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0)
    return q * np.cumprod(flips)[:, None]
