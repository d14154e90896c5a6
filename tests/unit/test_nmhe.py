"""NMHE (§3.4.1.2): recovers constant parameters, skips bad samples, stays bounded."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.errors import ConfigError, ShapeError
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.interfaces import Estimator
from aerolearn.models import GRAVITY, rk4, rotation_zyx, translational_ode
from aerolearn.ocp import Backend

TRUE = np.array([1.6, 0.7, -0.4])


def _sample(k: int, x: np.ndarray, m: float) -> tuple[np.ndarray, np.ndarray]:
    u = np.array(
        [
            0.1 * np.sin(0.05 * k),
            0.1 * np.cos(0.07 * k),
            0.0,
            m * GRAVITY * (1 + 0.1 * np.sin(0.1 * k)),
        ]
    )
    meas = np.concatenate([x[:3], rotation_zyx(*u[:3]).T @ x[3:6], u[:3], np.zeros(3)])
    return meas, u


def fly_estimator(
    backend: Backend = Backend.CASADI_RTI, steps: int = 240, nan_every: int = 0
) -> np.ndarray:
    """Noise-free data from the model at 30 Hz (fine RK4), inputs held per sample."""
    est = Nmhe(NmheConfig(backend=backend))
    plant = rk4(translational_ode(), 1 / 30, 40)
    x = np.zeros(6)
    p = np.r_[TRUE, 0.0]
    for k in range(steps):
        meas, u = _sample(k, x, TRUE[0])
        if nan_every and k % nan_every == 3:
            bad = meas.copy()
            bad[4] = np.nan
            out = est.update(k / 30, bad, u)
            assert out.info["skipped"] == 1.0 and np.all(np.isfinite(out.params))
            assert np.all(out.params >= est.lbp) and np.all(out.params <= est.ubp)
        out = est.update(k / 30, meas, u)
        x = np.asarray(plant(x, u, p)).ravel()
    assert out.names == ("m", "Fx", "Fy")
    return out.params


def test_recovers_constant_mass_and_forces():
    assert np.allclose(fly_estimator(), TRUE, rtol=5e-3)


def test_skips_non_finite_measurements():
    assert np.allclose(fly_estimator(nan_every=25), TRUE, rtol=5e-3)


def test_mass_only_and_protocol():
    est = Nmhe(NmheConfig(estimate=("m",)))
    assert isinstance(est, Estimator) and est.rate_hz == 30.0
    assert est.desc.Ts == pytest.approx(1 / 30) and est.desc.N == 39
    out = est.update(0.0, np.zeros(12), np.r_[0, 0, 0, 15.0])
    assert out.names == ("m",) and out.params[0] == pytest.approx(1.85)
    assert set(out.info) >= {"status", "solve_time_ms", "skipped", "ready"}
    with pytest.raises(ShapeError):
        est.update(0.0, np.zeros(5), np.zeros(4))
    with pytest.raises(ConfigError, match="estimate"):
        NmheConfig(estimate=("Fx",))
