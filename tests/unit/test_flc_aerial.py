"""Three-axis aerial FLC / SL-FLC: hover trim, signs, bounds, faults, learning on a point mass."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.config import from_mapping
from aerolearn.control.flc import AxisGains, DeadZone, FlcMode
from aerolearn.control.flc_aerial import (
    INFO_KEYS,
    AerialFlc,
    AerialFlcConfig,
    ThesisCase,
    thesis_aerial_config,
)
from aerolearn.errors import ConfigError, ShapeError
from aerolearn.interfaces import CommandKind, Controller
from aerolearn.models import GRAVITY, rotation_zyx
from aerolearn.references.trajectories import Hover

M = 1.442


def zero_trim(mode: FlcMode = FlcMode.SL_FLC, **changes) -> AerialFlcConfig:
    cfg = thesis_aerial_config(ThesisCase.MASS_VARIATION, mode=mode, mass=M, d_hat0=(0.0, 0.0, 0.0))
    return replace(cfg, **changes)


def state_at(pos, vel_world=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0)):
    R = rotation_zyx(*euler)
    vb = R.T @ np.asarray(vel_world, float)
    return np.array([*pos, *vb, *euler, *rates], dtype=float)


def test_is_a_controller_with_thesis_rate():
    ctl = AerialFlc(AerialFlcConfig())
    assert isinstance(ctl, Controller)
    assert ctl.rate_hz == 100.0 and ctl.name == "sl-flc"
    assert AerialFlc(AerialFlcConfig(mode=FlcMode.FLC)).name == "flc"


def test_defaults_are_the_thesis_values():
    c = AerialFlcConfig()
    assert (c.x.k_des, c.y.k_des, c.z.k_des) == ((4.5, 4.0), (4.7, 4.1), (8.0, 3.8))  # (4.40)
    assert (c.x.k0, c.y.k0, c.z.k0) == ((4.3, 3.8), (4.5, 3.9), (7.7, 3.6))  # (4.41)
    assert (c.x.alpha, c.z.alpha) == ((0.02, 0.02), (0.03, 0.03))  # (4.42)
    assert (c.x.d_hat0, c.y.d_hat0, c.z.d_hat0) == (0.15, -0.02, -0.3)
    ge = thesis_aerial_config(ThesisCase.GROUND_EFFECT)
    assert ge.mass == 1.410 and ge.z.alpha_d == 0.5 and ge.x.d_hat0 == 0.15
    wg = thesis_aerial_config(ThesisCase.WIND_GUST)
    assert (wg.x.alpha_d, wg.y.alpha_d, wg.z.alpha_d) == (0.4, 0.4, 0.4)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
@pytest.mark.parametrize("mode", list(FlcMode))
def test_hover_is_held_with_the_vehicle_mass(yaw, mode):
    cfg = zero_trim(mode)
    if mode is FlcMode.FLC_I:
        cfg = replace(
            cfg,
            x=replace(cfg.x, k_int=1.0),
            y=replace(cfg.y, k_int=1.0),
            z=replace(cfg.z, k_int=1.0),
        )
    ctl = AerialFlc(cfg)
    ref = Hover(point=(0.3, -0.2, 1.5), duration=10.0, yaw=yaw)
    for k in range(3):
        out = ctl.step(0.01 * k, state_at((0.3, -0.2, 1.5), euler=(0, 0, yaw)), ref, None)
    assert out.kind is CommandKind.ATTITUDE_THRUST
    np.testing.assert_allclose(out.command, [0.0, 0.0, yaw, M * GRAVITY], atol=1e-12)


def test_thesis_trim_adds_its_acceleration_offsets():
    ctl = AerialFlc(AerialFlcConfig(mode=FlcMode.FLC))
    out = ctl.step(0.0, state_at((0, 0, 1.5)), Hover(point=(0, 0, 1.5)), None)
    phi, theta, _, fz = out.command
    # a = -d_hat0 = (-0.15, 0.02, 0.3): theta = atan2(-0.15, g + 0.3), phi = atan2(-0.02, ...)
    assert theta == pytest.approx(math.atan2(-0.15, GRAVITY + 0.3))
    assert phi == pytest.approx(math.atan2(-0.02, math.hypot(-0.15, GRAVITY + 0.3)))
    assert fz == pytest.approx(M * math.sqrt(0.15**2 + 0.02**2 + (GRAVITY + 0.3) ** 2))


def test_signs_follow_zyx_and_reference_yaw():
    ctl = AerialFlc(zero_trim(FlcMode.FLC))
    ref = Hover(point=(0, 0, 1.5))
    theta = ctl.step(0, state_at((-0.2, 0, 1.5)), ref, None).command[1]
    assert theta > 0  # +x error: pitch forward
    ctl.reset()
    phi = ctl.step(0, state_at((0, -0.2, 1.5)), ref, None).command[0]
    assert phi < 0  # +y error: roll left (body y left, R e3 has -sin(phi) along y)
    ctl.reset()
    cmd = ctl.step(0, state_at((0, 0, 1.3)), ref, None).command
    assert cmd[3] == pytest.approx(M * (GRAVITY + 8.0 * 0.2))  # k_z e_z
    ctl.reset()
    ref90 = Hover(point=(0, 0, 1.5), yaw=math.pi / 2)
    cmd = ctl.step(0, state_at((-0.2, 0, 1.5), euler=(0, 0, math.pi / 2)), ref90, None).command
    assert cmd[0] > 0 and abs(cmd[1]) < 1e-12 and cmd[2] == pytest.approx(math.pi / 2)


def test_commanded_thrust_vector_realises_desired_acceleration():
    ctl = AerialFlc(zero_trim(FlcMode.FLC))
    ref = Hover(point=(0.1, 0.05, 1.45), yaw=0.4)
    s = state_at((0, 0, 1.5), vel_world=(0.1, -0.1, 0.05), euler=(0.05, -0.03, 0.4))
    phi, theta, psi, fz = ctl.step(0, s, ref, None).command
    e_p = np.array([0.1, 0.05, -0.05])
    e_v = -np.array([0.1, -0.1, 0.05])
    a_des = np.array([4.5, 4.7, 8.0]) * e_p + np.array([4.0, 4.1, 3.8]) * e_v
    a = rotation_zyx(phi, theta, psi) @ np.array([0, 0, fz]) / M - np.array([0, 0, GRAVITY])
    np.testing.assert_allclose(a, a_des, atol=1e-9)


def test_commands_are_bounded_and_flagged():
    ctl = AerialFlc(zero_trim(FlcMode.FLC))
    ref = Hover(point=(0, 0, 1.5))
    for pos, vel in [
        ((50, -50, 1.5), (0, 0, 0)),
        ((0, 0, 100.0), (0, 0, 30)),
        ((0, 0, -50), (9, 9, -9)),
    ]:
        out = ctl.step(0, state_at(pos, vel), ref, None)
        phi, theta, _, fz = out.command
        assert np.all(np.isfinite(out.command))
        assert abs(phi) <= math.radians(20) + 1e-12 and abs(theta) <= math.radians(20) + 1e-12
        assert 0.5 * M * GRAVITY - 1e-9 <= fz <= 1.7 * M * GRAVITY + 1e-9
        assert out.info["saturated"] == 1.0


def test_non_finite_measurement_holds_last_command_with_same_info_keys():
    ctl = AerialFlc(zero_trim())
    ref = Hover(point=(0, 0, 1.5))
    first = ctl.step(0, np.full(12, np.nan), ref, None)  # nothing yet: hover
    np.testing.assert_allclose(first.command, [0, 0, 0, M * GRAVITY])
    good = ctl.step(0.01, state_at((0.1, 0, 1.4)), ref, None)
    s = state_at((0.1, 0, 1.4))
    s[4] = np.inf
    held = ctl.step(0.02, s, ref, None)
    np.testing.assert_array_equal(held.command, good.command)
    assert held.info["fallback"] == 1.0 and good.info["fallback"] == 0.0
    for out in (first, good, held):
        assert tuple(out.info) == INFO_KEYS
        assert all(isinstance(v, float) for v in out.info.values())
    with pytest.raises(ShapeError, match="12"):
        ctl.step(0.03, np.zeros(6), ref, None)


def _fly(mode: FlcMode, d_world, seconds: float = 30.0, cfg: AerialFlcConfig | None = None):
    """Point mass with ideal attitude tracking and a constant world acceleration disturbance."""
    ctl = AerialFlc(cfg or zero_trim(mode))
    ref = Hover(point=(0.0, 0.0, 1.5), duration=1e3)
    p, v = np.array([0.3, -0.2, 1.2]), np.zeros(3)
    dt = 0.01
    for k in range(round(seconds / dt)):
        out = ctl.step(k * dt, state_at(p, v), ref, None)
        phi, theta, psi, fz = out.command
        a = rotation_zyx(phi, theta, psi) @ np.array([0, 0, fz]) / M - np.array([0, 0, GRAVITY])
        a = a + np.asarray(d_world)
        p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
    return p, ctl


def test_flc_keeps_the_offset_of_4_6_and_sl_flc_learns_it():
    d = np.array([0.4, -0.3, -1.0])  # m/s^2, e.g. a heavier vehicle and a steady wind
    p_flc, _ = _fly(FlcMode.FLC, d)
    # (4.6): k_pos e = -d  ->  p = ref + d / k_pos
    np.testing.assert_allclose(p_flc - [0, 0, 1.5], d / np.array([4.5, 4.7, 8.0]), atol=2e-3)
    p_sl, ctl = _fly(FlcMode.SL_FLC, d, seconds=60.0)
    assert np.all(np.abs(p_sl - [0, 0, 1.5]) < 0.01)
    np.testing.assert_allclose(ctl.d_hat, d, atol=0.05)


def test_stability_violation_names_the_axis():
    bad = AxisGains(k_des=(100.0, 0.1), k0=(1.0, 0.1), alpha=(0.01, 0.01), alpha_d=1.0)
    with pytest.raises(ConfigError, match=r"^z: SL-FLC stability condition \(4\.29\).*-98\.79"):
        AerialFlc(AerialFlcConfig(z=bad))
    AerialFlc(AerialFlcConfig(mode=FlcMode.FLC, z=bad))  # FLC has no learning: no (4.29)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"mass": 0.0}, "mass"),
        ({"rate_hz": -1.0}, "rate_hz"),
        ({"max_tilt_deg": 95.0}, "max_tilt_deg"),
        ({"thrust_bounds_g": (1.7, 0.5)}, "thrust_bounds_g"),
        ({"dead_zone": DeadZone(e1=-1.0)}, "dead_zone.e1"),
        ({"gain_limits": (0.0, 10.0)}, "gain_limits"),
    ],
)
def test_bad_config_is_rejected_by_field(changes, field):
    with pytest.raises(ConfigError, match=field):
        AerialFlc(replace(AerialFlcConfig(), **changes))


def test_config_round_trips_through_toml_mapping():
    from aerolearn.config import to_mapping

    cfg = thesis_aerial_config(ThesisCase.WIND_GUST)
    again = from_mapping(AerialFlcConfig, to_mapping(cfg))
    assert again == cfg
    with pytest.raises(ConfigError, match=r"z\.alpha_dd"):
        from_mapping(AerialFlcConfig, {"z": {"alpha_dd": 1.0}})


def test_reset_forgets_learning():
    d = np.array([0.0, 0.0, -1.0])
    _, ctl = _fly(FlcMode.SL_FLC, d, seconds=5.0)
    assert ctl.d_hat[2] < -0.1
    ctl.reset()
    assert ctl.d_hat == (0.0, 0.0, 0.0)
    assert ctl.gains == (4.3, 4.5, 7.7, 3.8, 3.9, 3.6)
