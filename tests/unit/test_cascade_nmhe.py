"""12-state NMHE (§3.4.2.2): recovers constant K_F, K_tau from noise-free simulated data."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aerolearn.errors import ShapeError
from aerolearn.estimation.cascade_nmhe import CascadeNmhe, CascadeNmheConfig
from aerolearn.interfaces import Estimator
from aerolearn.models import load_vehicle, rigid_body_ode, rk4
from aerolearn.models.dynamics import nominal_params

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    TALON = load_vehicle("tricopter-talon")
TRUE = (1.15 * TALON.KF, 0.88 * TALON.Ktau)


def _inputs(k: int) -> np.ndarray:
    """Excitation around hover (open loop, small and short enough to stay bounded)."""
    trim = np.array([846.6, 846.6, 769.9, 0.1361]) / np.sqrt(1.15)
    return trim + np.array(
        [
            6 * np.sin(0.21 * k),
            6 * np.sin(0.17 * k + 1),
            6 * np.sin(0.13 * k + 2),
            0.01 * np.sin(0.11 * k),
        ]
    )


def test_recovers_constant_coefficients():
    est = CascadeNmhe(CascadeNmheConfig(), vehicle=TALON)
    assert isinstance(est, Estimator)
    p = nominal_params(TALON)
    p[1:3] = TRUE
    plant = rk4(rigid_body_ode(TALON), 0.01, 10)
    x = np.zeros(12)
    x[2] = 1.0
    u_prev = _inputs(0)
    for k in range(150):
        out = est.update(0.01 * k, x, u_prev)
        u = _inputs(k)
        x = np.asarray(plant(x, u, p)).ravel()
        u_prev = u
        if k == 60:
            bad = est.update(0.01 * k + 0.005, np.full(12, np.nan), u)
            assert bad.info["skipped"] == 1.0 and np.all(np.isfinite(bad.params))
    assert out.names == ("KF", "Ktau")
    assert out.info["ready"] == 1.0
    assert np.allclose(out.params, TRUE, rtol=0.01)
    # the filtered state is the (noise-free) measurement up to the one-iteration RTI's residual,
    # which the tight coefficient prior (arrival std 0.001) lets decay over a few windows (~1e-4)
    xhat = [out.info[f"xhat_{i}"] for i in range(12)]
    assert np.allclose(xhat, x_prev_state(est), atol=1e-3)


def x_prev_state(est: CascadeNmhe) -> np.ndarray:
    return est._z[-1]


def test_prior_before_window_and_shapes():
    est = CascadeNmhe(CascadeNmheConfig(), vehicle=TALON)
    out = est.update(0.0, np.zeros(12), np.zeros(4))
    assert np.allclose(out.params, [5e-6, 3e-7]) and out.info["ready"] == 0.0
    with pytest.raises(ShapeError):
        est.update(0.0, np.zeros(11), np.zeros(4))
