"""Cascade pieces (§3.4.2): the squared-sum reading of the "summation", models and faults."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aerolearn.control.cascade import (
    THESIS_U_REF_LOW,
    CascadeNmpc,
    CascadeNmpcConfig,
    attitude_ode,
    combine_rotor_speeds,
)
from aerolearn.interfaces import CommandKind, Controller
from aerolearn.models import GRAVITY, cascade_allocation, load_vehicle, rigid_body_ode
from aerolearn.models.dynamics import nominal_params
from aerolearn.references import Hover

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    TALON = load_vehicle("tricopter-talon")


def _thrust(u: np.ndarray) -> float:
    kf = TALON.KF
    return kf * (u[0] ** 2 + u[1] ** 2 + u[2] ** 2 * np.cos(u[3]))


def test_squared_sum_adds_thrusts_to_the_weight():
    mg = TALON.mass * GRAVITY
    mu = THESIS_U_REF_LOW[3]
    star = cascade_allocation(TALON, 0.5 * mg, mu)
    plus = np.asarray(THESIS_U_REF_LOW[:3])
    assert _thrust(np.r_[star, mu]) == pytest.approx(0.5 * mg, rel=1e-9)
    assert _thrust(np.r_[plus, mu]) == pytest.approx(0.5 * mg, rel=0.01)
    squared = combine_rotor_speeds(star, plus)
    assert _thrust(np.r_[squared, mu]) == pytest.approx(mg, rel=0.01)
    # a literal sum of speeds would lift about twice the weight
    assert _thrust(np.r_[star + plus, mu]) > 1.9 * mg


def test_attitude_model_matches_rigid_body():
    f6 = attitude_ode(TALON)
    f12 = rigid_body_ode(TALON)
    rng = np.random.default_rng(1)
    x = np.r_[np.zeros(6), rng.normal(0, 0.2, 6)]
    star, plus, mu = np.array([500.0, 520, 480]), np.array([550.0, 600, 530]), 0.15
    u12 = np.r_[combine_rotor_speeds(star, plus), mu]
    p12 = nominal_params(TALON)
    ref = np.asarray(f12(x, u12, p12)).ravel()[6:12]
    got = np.asarray(f6(x[6:12], np.r_[plus, mu], np.r_[TALON.KF, TALON.Ktau, star])).ravel()
    assert np.allclose(got, ref, rtol=1e-6, atol=1e-6)


@pytest.fixture(scope="module")
def controller() -> CascadeNmpc:
    return CascadeNmpc(TALON, CascadeNmpcConfig(max_fallback_steps=3))


def test_protocol_commands_in_bounds_and_fallback(controller):
    ctrl = controller
    assert isinstance(ctrl, Controller)
    ctrl.reset()
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    x = np.zeros(12)
    x[2] = 0.9
    keys = None
    for k in range(8):
        if k == 3:
            ctrl.high.inject_failure(4)
        meas = x.copy() if k != 6 else np.full(12, np.nan)
        out = ctrl.step(0.01 * k, meas, ref, None)
        assert out.kind is CommandKind.ACTUATORS
        assert np.all(np.isfinite(out.command))
        assert np.all(out.command >= ctrl.lbu) and np.all(out.command <= ctrl.ubu)
        keys = keys or set(out.info)
        assert set(out.info) == keys
        if k in (3, 4, 5, 6):
            assert out.info["fallback"] == 1.0
    # after more failures than max_fallback_steps: hover trim
    assert np.allclose(out.command, ctrl.hover_command())
    assert ctrl.step(0.1, x, ref, None).info["fallback"] == 0.0


def test_rejects_bad_estimate_and_shape(controller):
    from aerolearn.errors import ShapeError
    from aerolearn.interfaces import EstimateOutput

    ctrl = controller
    ctrl.reset()
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    x = np.zeros(12)
    bad = EstimateOutput(params=np.array([np.nan, 3e-7]), names=("KF", "Ktau"))
    out = ctrl.step(0.0, x, ref, bad)
    assert out.info["param_rejected"] == 1.0 and out.info["KF_used"] == TALON.KF
    big = EstimateOutput(params=np.array([1.0, 1.0]), names=("KF", "Ktau"), info={"ready": 1.0})
    out = ctrl.step(0.01, x, ref, big)
    assert out.info["KF_used"] == ctrl.config.KF_range[1]
    with pytest.raises(ShapeError):
        ctrl.step(0.02, np.zeros(6), ref, None)
