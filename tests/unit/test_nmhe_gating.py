"""NMHE gating (#13.5): outliers rejected, resets on a persistent change or a stale window, and the
NMPC flies its nominal parameters while the estimate is not trusted."""

from __future__ import annotations

import numpy as np
import pytest
from test_nmhe import TRUE, _sample

from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import ConfigError
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.interfaces import EstimateOutput
from aerolearn.models import rk4, translational_ode
from aerolearn.references import Hover


def _fly(est, steps, corrupt=None, t_of=lambda k: k / 30):
    """Noise-free model data at 30 Hz; ``corrupt(k, meas)`` may alter the measurement."""
    plant = rk4(translational_ode(), 1 / 30, 40)
    x = np.zeros(6)
    p = np.r_[TRUE, 0.0]
    outs = []
    for k in range(steps):
        meas, u = _sample(k, x, TRUE[0])
        if corrupt is not None:
            meas = corrupt(k, meas.copy())
        outs.append(est.update(t_of(k), meas, u))
        x = np.asarray(plant(x, u, p)).ravel()
    return outs


def test_clean_data_is_never_rejected():
    outs = _fly(Nmhe(), 240)
    assert sum(o.info["rejected"] for o in outs) == 0 and outs[-1].info["resets"] == 0
    assert max(o.info["innovation"] for o in outs) < 3.0  # std devs, far below the gate of 12
    assert np.allclose(outs[-1].params, TRUE, rtol=5e-3)


def test_outliers_are_rejected_and_do_not_reach_the_estimate():
    def spike(k, meas):
        if k in (150, 152, 154):
            meas[3] += 1.0  # a body velocity 1 m/s off: ~22 std devs of the NMHE's weights
        return meas

    def worst(outs):
        return max(np.max(np.abs(o.params - TRUE) / np.abs(TRUE)) for o in outs[150:])

    outs = _fly(Nmhe(), 240, spike)
    assert [k for k, o in enumerate(outs) if o.info["rejected"]] == [150, 152, 154]
    assert outs[-1].info["resets"] == 0 and outs[-1].info["trusted"] == 1.0
    assert worst(outs) < 0.03
    # without gating the same outliers throw the estimate far off
    ungated = _fly(Nmhe(NmheConfig(innovation_gate=np.inf)), 240, spike)
    assert sum(o.info["rejected"] for o in ungated) == 0 and worst(ungated) > 0.3


def test_a_persistent_change_resets_and_the_estimate_is_untrusted_until_refilled():
    cfg = NmheConfig(max_rejections=3)

    def shift(k, meas):
        if k >= 100:
            meas[8] += 1.0  # yaw jumps by 1 rad and stays
        return meas

    outs = _fly(Nmhe(cfg), 200, shift)
    rej = [k for k, o in enumerate(outs) if o.info["rejected"]]
    assert rej == [100, 101, 102]
    reset = outs[103]
    assert reset.info["reset"] == 1.0 and reset.info["resets"] == 1
    assert reset.info["trusted"] == 0.0 and reset.params[0] == pytest.approx(1.85)  # the prior
    assert outs[103 + cfg.M - 1].info["trusted"] == 1.0
    assert outs[-1].info["resets"] == 1


def test_a_stale_window_resets():
    # one second without a sample after k = 100 (a frozen or lost stream)
    outs = _fly(Nmhe(), 160, t_of=lambda k: k / 30 + (1.0 if k > 100 else 0.0))
    assert outs[101].info["reset"] == 1.0 and outs[101].info["trusted"] == 0.0
    assert sum(o.info["reset"] for o in outs) == 1


def test_gating_config_is_validated():
    with pytest.raises(ConfigError, match="innovation_gate"):
        NmheConfig(innovation_gate=0.0)
    with pytest.raises(ConfigError, match="max_rejections"):
        NmheConfig(max_rejections=2.5)
    with pytest.raises(ConfigError, match="W_meas"):
        NmheConfig(W_meas=(22.36, 1.0, float("nan"), 1.0, 1.0, 1.0, 1.0))


def test_nmpc_flies_nominal_parameters_while_the_estimate_is_untrusted():
    nmpc = PositionNmpc(PositionNmpcConfig())
    ref = Hover(point=(0, 0, 1), duration=5.0)
    x = np.zeros(12)
    x[2] = 1.0

    def est(trusted):
        info = {"ready": trusted, "trusted": trusted}
        return EstimateOutput(np.array([1.8, 0.5, -0.2]), ("m", "Fx", "Fy"), info)

    nmpc.step(0.0, x, ref, est(1.0))
    assert nmpc.params == pytest.approx([1.8, 0.5, -0.2, 0.0])
    nmpc.step(0.02, x, ref, est(0.0))
    assert nmpc.params == pytest.approx([nmpc.config.mass, 0.0, 0.0, 0.0])
    nmpc.step(0.04, x, ref, est(1.0))
    assert nmpc.params[0] == pytest.approx(1.8)
