"""Generic second-order FLC / FLC-I / SL-FLC: update laws (4.17), (4.19), dead-zone, (4.29)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerolearn.config import from_mapping
from aerolearn.control.flc import (
    AxisGains,
    DeadZone,
    FlcMode,
    SecondOrderFlc,
    SecondOrderFlcConfig,
    flci_stability_margin,
    sl_stability_margin,
)
from aerolearn.errors import ConfigError, ShapeError


def identity_beta(x1: float, x2: float, v: float) -> float:
    return v


GAINS = AxisGains(k_des=(25.0, 10.0), k0=(9.0, 3.0), alpha=(0.75, 0.5), alpha_d=3.0, d_hat0=1.0)


def make(
    mode: FlcMode = FlcMode.SL_FLC, dead_zone: DeadZone | None = None, **gains: float
) -> SecondOrderFlc:
    from dataclasses import replace

    cfg = SecondOrderFlcConfig(
        mode=mode, gains=replace(GAINS, **gains), dt=0.01, dead_zone=dead_zone or DeadZone()
    )
    return SecondOrderFlc(cfg, identity_beta)


def test_first_step_uses_initial_gains_without_update():
    ctl = make()
    # e = [-1, 0]: u = k1(0) e1 + k2(0) e2 - d_hat(0) = -9 - 1
    assert ctl.step(1.0, 0.0, 0.0, 0.0) == pytest.approx(-10.0)
    assert ctl.gains == (9.0, 3.0)
    assert ctl.d_hat == 1.0


def test_update_laws_match_closed_forms_by_hand():
    ctl = make()
    ctl.step(1.0, 0.0, 0.0, 0.0)  # e = [-1, 0]
    u = ctl.step(0.9, -2.0, 0.0, 0.0)  # e = [-0.9, 2.0]
    # e2' = (2 - 0)/0.01 = 200; c = 200 + 10*2 + 25*(-0.9) = 197.5            (4.12)
    assert ctl.cost_residual == pytest.approx(197.5)
    # k1 = 9 + 0.01*0.75*197.5*(-0.9), k2 = 3 + 0.01*0.5*197.5*2               (4.17)
    assert ctl.gains[0] == pytest.approx(7.666875)
    assert ctl.gains[1] == pytest.approx(4.975)
    # d_hat = 1 - 0.01*3*197.5                                                  (4.19)
    assert ctl.d_hat == pytest.approx(-4.925)
    # the command of the same sample uses the updated parameters                (4.10)
    assert u == pytest.approx(7.666875 * -0.9 + 4.975 * 2.0 + 4.925)


def test_reference_feedforward_and_beta_are_applied():
    cfg = SecondOrderFlcConfig(mode=FlcMode.FLC, gains=GAINS)
    ctl = SecondOrderFlc(cfg, beta=lambda x1, x2, v: v - x2**3)
    # e = [r1 - x1, r2 - x2] = [1, 1]; v = r2' + 25 + 10 - d0 = 2 + 35 - 1; u = v - x2^3
    u = ctl.step(0.0, 2.0, 1.0, 3.0, 2.0)
    assert u == pytest.approx(36.0 - 8.0)


def test_dead_zone_zeroes_small_errors_in_the_cost():
    ctl = make(dead_zone=DeadZone(e1=1.0))
    ctl.step(1.0, 0.0, 0.0, 0.0)
    ctl.step(0.9, -2.0, 0.0, 0.0)  # |e1| = 0.9 < 1: counts as 0
    c = 200.0 + 10.0 * 2.0
    assert ctl.cost_residual == pytest.approx(c)
    assert ctl.gains[0] == 9.0  # k1' = alpha1 c * 0
    assert ctl.gains[1] == pytest.approx(3.0 + 0.01 * 0.5 * c * 2.0)
    assert ctl.d_hat == pytest.approx(1.0 - 0.01 * 3.0 * c)


def test_dead_zone_can_spare_the_disturbance_update():
    ctl = make(dead_zone=DeadZone(e1=1.0, disturbance=False))
    ctl.step(1.0, 0.0, 0.0, 0.0)
    ctl.step(0.9, -2.0, 0.0, 0.0)
    assert ctl.gains[1] == pytest.approx(3.0 + 0.01 * 0.5 * 220.0 * 2.0)
    assert ctl.d_hat == pytest.approx(1.0 - 0.01 * 3.0 * 197.5)


def test_all_errors_inside_dead_zone_freeze_learning():
    ctl = make(dead_zone=DeadZone(e1=0.1, e2=0.1, e2_dot=50.0))
    for x1, x2 in [(0.05, 0.0), (0.04, -0.05), (0.03, 0.02)]:
        ctl.step(x1, x2, 0.0, 0.0)
    assert ctl.gains == (9.0, 3.0)
    assert ctl.d_hat == 1.0


def test_flc_never_adapts_and_keeps_its_offset():
    ctl = make(FlcMode.FLC)
    for x1, x2 in [(1.0, 0.0), (0.5, -3.0), (0.2, 1.0)]:
        u = ctl.step(x1, x2, 0.0, 0.0)
    assert ctl.gains == (25.0, 10.0)
    assert u == pytest.approx(25.0 * -0.2 + 10.0 * -1.0 - 1.0)


def test_flci_integrates_position_error():
    ctl = make(FlcMode.FLC_I, k_int=40.0)
    ctl.step(1.0, 0.0, 0.0, 0.0)
    u = ctl.step(1.0, 0.0, 0.0, 0.0)
    # int(e1) = 2 * 0.01 * (-1); u = 25 * -1 + 40 * -0.02 - 1
    assert u == pytest.approx(-25.0 - 0.8 - 1.0)
    assert ctl.compensated_disturbance == pytest.approx(1.0 + 0.8)
    ctl.reset()
    assert ctl.compensated_disturbance == 1.0


def test_reset_restores_initial_parameters():
    ctl = make()
    ctl.step(1.0, 0.0, 0.0, 0.0)
    ctl.step(0.9, -2.0, 0.0, 0.0)
    ctl.reset()
    assert ctl.gains == (9.0, 3.0) and ctl.d_hat == 1.0
    assert ctl.step(1.0, 0.0, 0.0, 0.0) == pytest.approx(-10.0)


def test_stability_condition_rejects_with_numbers():
    with pytest.raises(ConfigError, match=r"\(4\.29\)") as exc:
        make(k0=(1.0, 0.1), k_des=(100.0, 0.1), alpha_d=1.0)
    msg = str(exc.value)
    # 0.1*1 + (1 + 0.01 - 100)*1 + 0.1 = -98.79
    assert "-98.79" in msg and "k_des = (100.0, 0.1)" in msg


def test_flci_rejects_unstable_integral_gain():
    with pytest.raises(ConfigError, match=r"FLC-I.*25.0\*10.0 - 300.0 = -50"):
        make(FlcMode.FLC_I, k_int=300.0)
    assert flci_stability_margin((25.0, 10.0), 40.0) == 210.0


@pytest.mark.parametrize(
    "bad",
    [
        {"k_des": (0.0, 10.0)},
        {"k0": (-1.0, 3.0)},
        {"alpha": (-0.1, 0.0)},
        {"alpha_d": 0.0},
        {"alpha_d": math.nan},
    ],
)
def test_bad_gains_are_rejected_by_field(bad):
    field = next(iter(bad))
    with pytest.raises(ConfigError, match=field):
        make(**bad)


def test_thesis_simulation_config_is_stable():
    g = SecondOrderFlcConfig().gains
    assert sl_stability_margin(g.k0, g.k_des, g.alpha_d) == pytest.approx(
        10 * 9 + (9 + 30 - 25) * 3 + 27
    )


def test_margin_is_the_routh_hurwitz_test_of_A0():
    # (4.29) > 0 exactly when A(0) of (4.27) with b(0) of (4.28) is Hurwitz
    rng = np.random.default_rng(3)
    agree = 0
    for _ in range(400):
        k1, k2, k1d, k2d = rng.uniform(0.1, 30.0, 4)
        ad = rng.uniform(0.01, 10.0)
        b1, b2, b3 = k2 + ad, k1 + k2d * ad, k1d * ad
        assert b1 * b2 - b3 == pytest.approx(sl_stability_margin((k1, k2), (k1d, k2d), ad))
        A = np.array([[0, 1, 0], [0, 0, 1], [-b3, -b2, -b1]])
        hurwitz = bool(np.all(np.linalg.eigvals(A).real < 0))
        margin = sl_stability_margin((k1, k2), (k1d, k2d), ad)
        if abs(margin) > 1e-6:
            assert hurwitz == (margin > 0)
            agree += 1
    assert agree > 350


def test_non_finite_input_raises():
    ctl = make()
    with pytest.raises(ShapeError, match="x2"):
        ctl.step(0.0, math.nan, 0.0, 0.0)


def test_config_loads_from_toml_mapping():
    cfg = from_mapping(
        SecondOrderFlcConfig,
        {"mode": "flc-i", "gains": {"k_des": [4, 2], "k_int": 3}, "dead_zone": {"e1": 0.01}},
    )
    assert cfg.mode is FlcMode.FLC_I and cfg.gains.k_des == (4.0, 2.0) and cfg.dead_zone.e1 == 0.01
    with pytest.raises(ConfigError, match=r"gains\.kint"):
        from_mapping(SecondOrderFlcConfig, {"gains": {"kint": 3}})


def test_sl_flc_drives_constant_disturbance_out():
    # double integrator with a constant unknown acceleration d = 2 (exact sampling, dt = 0.01)
    ctl = make(d_hat0=0.0)
    x1, x2, dt = 1.0, 0.0, 0.01
    for _ in range(2000):
        u = ctl.step(x1, x2, 0.0, 0.0)
        a = u + 2.0
        x1, x2 = x1 + dt * x2 + 0.5 * dt * dt * a, x2 + dt * a
    assert ctl.d_hat == pytest.approx(2.0, rel=1e-3)
    assert abs(x1) < 1e-3
