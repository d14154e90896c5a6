"""models.dynamics.body_to_world_velocity: the one body -> world velocity rotation for NumPy states."""

from __future__ import annotations

import numpy as np

from aerolearn.models.dynamics import body_to_world_velocity, rotation_zyx


def _states(n: int) -> np.ndarray:
    x = np.random.default_rng(7).normal(size=(n, 12))
    x[:, 6:9] *= 1.5  # angles over several quadrants, rad
    return x


def test_one_state_is_its_rotation_times_the_body_velocity():
    for x in _states(50):
        expected = rotation_zyx(x[6], x[7], x[8]) @ x[3:6]
        assert np.array_equal(body_to_world_velocity(x), expected)


def test_a_batch_is_every_row_rotated():
    x = _states(500)
    got = body_to_world_velocity(x)
    assert got.shape == (500, 3)
    rows = np.array([body_to_world_velocity(r) for r in x])
    np.testing.assert_allclose(got, rows, rtol=0, atol=1e-14)
    # the written-out products of (2.27), in the same order: the same bits
    ph, th, ps = x[:, 6], x[:, 7], x[:, 8]
    u, v, w = x[:, 3], x[:, 4], x[:, 5]
    cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    vx = ct * cp * u + (sf * st * cp - sp * cf) * v + (cf * st * cp + sf * sp) * w
    vz = -st * u + sf * ct * v + cf * ct * w
    assert np.array_equal(got[:, 0], vx)
    assert np.array_equal(got[:, 2], vz)


def test_a_level_vehicle_yawed_a_quarter_turn_flies_its_body_x_along_world_y():
    x = np.zeros(12)
    x[3], x[8] = 2.0, np.pi / 2  # 2 m/s forward, yaw 90 deg
    np.testing.assert_allclose(body_to_world_velocity(x), [0.0, 2.0, 0.0], atol=1e-15)
