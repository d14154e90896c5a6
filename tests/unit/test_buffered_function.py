"""GP-NMPC's target stepper through CasADi's evaluation buffer: the same numbers as a call."""

from __future__ import annotations

import numpy as np

from aerolearn.control.gp_nmpc import BufferedFunction, residual_force
from aerolearn.models import rk4, translational_ode


def test_buffered_function_equals_casadi_call_bitwise():
    f = rk4(translational_ode(), 0.02, 2)
    fast = BufferedFunction(f)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = rng.standard_normal(6)
        u = np.array([*(0.2 * rng.standard_normal(3)), 30 + rng.standard_normal()])
        p = np.array([3.8, *rng.standard_normal(3)])
        want = np.asarray(f(x, u, p)).ravel()
        got = fast(x, u, p)
        assert got.tobytes() == want.tobytes()
        x1, att0, att1 = rng.standard_normal(6), rng.standard_normal(3), rng.standard_normal(3)
        a = residual_force(fast, 3.8, 0.02, x, att0, u[3], x1, att1)
        b = residual_force(f, 3.8, 0.02, x, att0, u[3], x1, att1)
        assert a.tobytes() == b.tobytes()
    out = fast(x, u, p)
    out[:] = 0.0  # a copy: the next call is not affected
    assert fast(x, u, p).tobytes() == np.asarray(f(x, u, p)).ravel().tobytes()
