"""Cascade NMHE gating (#13.5), the point-mass NMHE's gate: outliers rejected, resets on a
persistent change or a stale window, and the cascade flies nominal coefficients meanwhile."""

from __future__ import annotations

import numpy as np
import pytest
from test_cascade_nmhe import TALON, TRUE, _inputs

from aerolearn.control.cascade import CascadeNmpc
from aerolearn.errors import ConfigError
from aerolearn.estimation.cascade_nmhe import CascadeNmhe, CascadeNmheConfig
from aerolearn.estimation.gating import InnovationGate
from aerolearn.interfaces import EstimateOutput
from aerolearn.models import rigid_body_ode, rk4
from aerolearn.models.dynamics import nominal_params
from aerolearn.references import Hover


def _fly(est, steps, corrupt=None, t_of=lambda k: 0.01 * k):
    """Noise-free model data at 100 Hz; ``corrupt(k, meas)`` may alter the measurement."""
    p = nominal_params(TALON)
    p[1:3] = TRUE
    plant = rk4(rigid_body_ode(TALON), 0.01, 10)
    x = np.zeros(12)
    x[2] = 1.0
    u_prev = _inputs(0)
    outs = []
    for k in range(steps):
        meas = x.copy() if corrupt is None else corrupt(k, x.copy())
        outs.append(est.update(t_of(k), meas, u_prev))
        u = _inputs(k)
        x = np.asarray(plant(x, u, p)).ravel()
        u_prev = u
    return outs


def _rel_err(o) -> float:
    return float(np.max(np.abs(o.params - np.asarray(TRUE)) / np.asarray(TRUE)))


def test_the_gate_is_the_point_mass_nmhes():
    from aerolearn.estimation.nmhe import Nmhe

    assert type(CascadeNmhe(vehicle=TALON)._gate) is type(Nmhe()._gate) is InnovationGate


def test_clean_data_is_never_rejected():
    outs = _fly(CascadeNmhe(vehicle=TALON), 200)
    assert sum(o.info["rejected"] for o in outs) == 0 and outs[-1].info["resets"] == 0
    # the RK4 prediction over 10 ms (prior coefficients 15 % off: 0.8) is far inside the gate of 12
    assert max(o.info["innovation"] for o in outs) < 3.0
    assert _rel_err(outs[-1]) < 0.01


def test_outliers_are_rejected_and_do_not_reach_the_estimate():
    def spike(k, meas):
        if k in (130, 132, 134):
            meas[2] += 0.6  # the altitude 0.6 m off: ~19 std devs of the 0.032 m measurement
            meas[11] -= 5.0  # and the yaw rate 5 rad/s off (~22 std devs)
        return meas

    outs = _fly(CascadeNmhe(vehicle=TALON), 200, spike)
    assert [k for k, o in enumerate(outs) if o.info["rejected"]] == [130, 132, 134]
    assert outs[-1].info["resets"] == 0 and outs[-1].info["trusted"] == 1.0
    gated = max(_rel_err(o) for o in outs[130:])
    ungated_outs = _fly(CascadeNmhe(CascadeNmheConfig(innovation_gate=np.inf), TALON), 200, spike)
    assert sum(o.info["rejected"] for o in ungated_outs) == 0
    ungated = max(_rel_err(o) for o in ungated_outs[130:])
    assert gated < 0.02 and ungated > 5 * gated


def test_a_persistent_change_resets_and_the_estimate_is_untrusted_until_refilled():
    cfg = CascadeNmheConfig(max_rejections=3)

    def shift(k, meas):
        if k >= 120:
            meas[0] += 1.0  # the position jumps by 1 m and stays (a re-initialised localisation)
        return meas

    outs = _fly(CascadeNmhe(cfg, vehicle=TALON), 200, shift)
    assert [k for k, o in enumerate(outs) if o.info["rejected"]] == [120, 121, 122]
    reset = outs[123]
    assert reset.info["reset"] == 1.0 and reset.info["resets"] == 1
    assert reset.info["trusted"] == 0.0
    assert reset.params == pytest.approx(cfg.prior)
    assert outs[123 + cfg.M - 1].info["trusted"] == 1.0
    assert outs[-1].info["resets"] == 1


def test_a_stale_window_resets():
    outs = _fly(CascadeNmhe(vehicle=TALON), 120, t_of=lambda k: 0.01 * k + (1.0 if k > 80 else 0))
    assert outs[81].info["reset"] == 1.0 and outs[81].info["trusted"] == 0.0
    assert sum(o.info["reset"] for o in outs) == 1


def test_gating_config_is_validated():
    with pytest.raises(ConfigError, match="innovation_gate"):
        CascadeNmheConfig(innovation_gate=-1.0)
    with pytest.raises(ConfigError, match="max_rejections"):
        CascadeNmheConfig(max_rejections=-1)
    with pytest.raises(ConfigError, match="max_age_s"):
        CascadeNmheConfig(max_age_s=0.0)


def test_cascade_flies_nominal_coefficients_while_the_estimate_is_untrusted():
    ctrl = CascadeNmpc(TALON)
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    x = np.zeros(12)
    x[2] = 1.0
    kf, kt = 1.1 * TALON.KF, 0.9 * TALON.Ktau

    def est(trusted):
        info = {"ready": 1.0, "trusted": trusted}
        return EstimateOutput(np.array([kf, kt]), ("KF", "Ktau"), info)

    out = ctrl.step(0.0, x, ref, est(1.0))
    assert ctrl.coeffs == pytest.approx([kf, kt]) and out.info["coeffs_nominal"] == 0.0
    out = ctrl.step(0.01, x, ref, est(0.0))
    assert ctrl.coeffs == pytest.approx([TALON.KF, TALON.Ktau])
    assert out.info["coeffs_nominal"] == 1.0 and out.info["KF_used"] == pytest.approx(TALON.KF)
    ctrl.step(0.02, x, ref, est(1.0))
    assert ctrl.coeffs == pytest.approx([kf, kt])
