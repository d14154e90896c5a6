"""The symbolic model: agreement with an independent NumPy transcription of (2.27)-(2.32), hover
equilibria, allocation inverses, Jacobians vs finite differences, validation of parameter sets."""

import math
import warnings

import casadi as ca
import numpy as np
import pytest

from aerolearn.config import load_toml
from aerolearn.errors import ConfigError, ParameterError
from aerolearn.models import (
    GRAVITY,
    Allocator,
    available_vehicles,
    hover_trim,
    load_vehicle,
    nominal_params,
    rigid_body_ode,
    rk4,
    rotation_zyx,
    translational_ode,
    wrench_function,
)
from aerolearn.models.params import InertiaWarning, VehicleKind

VEHICLES = ["quad-m100", "quad-micro", "tricopter-3dp", "tricopter-talon"]


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InertiaWarning)
        return load_vehicle(name)


def thesis_rhs(v, x, u):
    """Independent transcription of (2.27)-(2.32) with the moment equations written as in (2.29)."""
    _, _, _, uu, vv, ww, phi, th, psi, p, q, r = x
    R = rotation_zyx(phi, th, psi)
    T = np.array(
        [
            [1, math.sin(phi) * math.tan(th), math.cos(phi) * math.tan(th)],
            [0, math.cos(phi), -math.sin(phi)],
            [0, math.sin(phi) / math.cos(th), math.cos(phi) / math.cos(th)],
        ]
    )
    F = v.KF * np.asarray(u[:4]) ** 2
    tq = v.Ktau * np.asarray(u[:4]) ** 2
    if v.kind is VehicleKind.QUADROTOR:
        Fx, Fy, Fz = 0.0, 0.0, F.sum()
        tx = (F[1] + F[2] - (F[0] + F[3])) * v.l2
        ty = (F[1] + F[3] - (F[0] + F[2])) * v.l1
        tz = tq[2] + tq[3] - (tq[0] + tq[1])
    else:
        mu = u[3]
        Fx, Fy, Fz = 0.0, -F[2] * math.sin(mu), F[0] + F[1] + F[2] * math.cos(mu)
        tx = (F[1] - F[0]) * v.l2
        ty = F[2] * math.cos(mu) * v.l1 - (F[0] + F[1]) * v.l3 + tq[2] * math.sin(mu)
        tz = tq[0] - tq[1] - tq[2] * math.cos(mu) + F[2] * math.sin(mu) * v.l1
    m, g = v.mass, GRAVITY
    du = r * vv - q * ww + g * math.sin(th) + Fx / m
    dv = p * ww - r * uu - g * math.sin(phi) * math.cos(th) + Fy / m
    dw = q * uu - p * vv - g * math.cos(phi) * math.cos(th) + Fz / m
    Ixx, Iyy, Izz, Ixz = v.Ixx, v.Iyy, v.Izz, v.Ixz
    den = Ixx * Izz - Ixz**2
    dp = (
        (-p * q * Ixz + q * r * (Iyy - Izz)) * Izz
        - (q * r * Ixz + p * q * (Ixx - Iyy)) * Ixz
        + tx * Izz
        - tz * Ixz
    ) / den
    dq = p * r * (Izz - Ixx) / Iyy - (r**2 - p**2) * Ixz / Iyy + ty / Iyy
    dr = (
        (q * r * Ixz + p * q * (Ixx - Iyy)) * Ixx
        - (-p * q * Ixz + q * r * (Iyy - Izz)) * Ixz
        + tz * Ixx
        - tx * Ixz
    ) / den
    return np.concatenate([R @ [uu, vv, ww], [du, dv, dw], T @ [p, q, r], [dp, dq, dr]])


def _random_state(rng):
    x = rng.uniform(-1, 1, 12)
    x[6:8] *= 0.6
    x[9:12] *= 2.0
    return x


@pytest.mark.parametrize("name", VEHICLES)
def test_symbolic_matches_thesis_equations(name):
    v = _load(name)
    f = rigid_body_ode(v)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = _random_state(rng)
        u = rng.uniform(200, v.omega_max, 4)
        if v.kind is VehicleKind.TRICOPTER:
            u[3] = rng.uniform(-0.4, 0.4)
        ours = np.asarray(f(x, u, nominal_params(v))).ravel()
        np.testing.assert_allclose(ours, thesis_rhs(v, x, u), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("name", VEHICLES)
def test_hover_is_an_equilibrium(name):
    v = _load(name)
    trim = hover_trim(v)
    xdot = np.asarray(rigid_body_ode(v)(trim.state(), trim.actuators, nominal_params(v))).ravel()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    if v.kind is VehicleKind.QUADROTOR:
        assert trim.phi == 0.0 and np.allclose(trim.actuators, v.hover_omega())
    else:
        # the tilted back rotor's side force must be balanced by a small roll
        assert 0 < abs(trim.phi) < math.radians(5) and abs(trim.actuators[3]) > 0.01


@pytest.mark.parametrize("name", VEHICLES)
def test_allocation_inverts_wrench_map(name):
    v = _load(name)
    alloc = Allocator(v)
    wrench = wrench_function(v)
    rng = np.random.default_rng(1)
    for _ in range(20):
        target = np.array([v.hover_thrust * rng.uniform(0.8, 1.3), *rng.uniform(-0.05, 0.05, 3)])
        u = alloc(target, clip=False)
        F, tau = wrench(u, v.KF, v.Ktau)
        np.testing.assert_allclose(
            np.concatenate([[float(F[2])], np.asarray(tau).ravel()]), target, rtol=1e-9, atol=1e-9
        )


def test_jacobians_match_finite_differences():
    v = _load("tricopter-3dp")
    f = rigid_body_ode(v)
    x, u, p = ca.SX.sym("x", 12), ca.SX.sym("u", 4), ca.SX.sym("p", 9)
    jac = ca.Function("J", [x, u, p], [ca.jacobian(f(x, u, p), ca.vertcat(x, u))])
    rng = np.random.default_rng(2)
    x0 = _random_state(rng)
    u0 = np.array([350.0, 360.0, 300.0, 0.2])
    p0 = nominal_params(v)
    J = np.asarray(jac(x0, u0, p0))
    z0 = np.concatenate([x0, u0])
    fd = np.zeros_like(J)
    for i in range(16):
        h = 1e-6 * max(1.0, abs(z0[i]))
        zp, zm = z0.copy(), z0.copy()
        zp[i] += h
        zm[i] -= h
        fp = np.asarray(f(zp[:12], zp[12:], p0)).ravel()
        fm = np.asarray(f(zm[:12], zm[12:], p0)).ravel()
        fd[:, i] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6)


def test_free_fall_and_pure_thrust():
    v = _load("quad-micro")
    F = rk4(rigid_body_ode(v), 0.01, 4)
    x = np.zeros(12)
    x[2] = 10.0
    for _ in range(100):
        x = np.asarray(F(x, np.zeros(4), nominal_params(v))).ravel()
    assert x[2] == pytest.approx(10.0 - 0.5 * GRAVITY * 1.0**2, abs=1e-9)
    assert x[5] == pytest.approx(-GRAVITY, abs=1e-9)
    # twice the hover thrust, level: accelerates upwards at g, no rotation
    u = np.full(4, v.hover_omega() * math.sqrt(2))
    x = np.zeros(12)
    for _ in range(100):
        x = np.asarray(F(x, u, nominal_params(v))).ravel()
    assert x[2] == pytest.approx(0.5 * GRAVITY, rel=1e-9)
    np.testing.assert_allclose(x[6:12], 0.0, atol=1e-12)


def test_translational_model_is_the_rigid_body_force_equation():
    """The 6-state world-frame model equals the rigid body's translational part (same physics)."""
    v = _load("tricopter-3dp")
    rng = np.random.default_rng(3)
    f12, f6 = rigid_body_ode(v), translational_ode()
    for _ in range(10):
        x = _random_state(rng)
        x[9:12] = 0.0
        trim_u = np.array([350.0, 350.0, 350.0, 0.0])
        xdot = np.asarray(f12(x, trim_u, nominal_params(v))).ravel()
        R = rotation_zyx(*x[6:9])
        thrust = v.KF * 3 * 350.0**2
        x6 = np.concatenate([x[:3], R @ x[3:6]])
        d6 = np.asarray(f6(x6, [*x[6:9], thrust], [v.mass, 0, 0, 0])).ravel()
        # world acceleration of the rigid body: R (v_b' + w x v_b), with w = 0
        np.testing.assert_allclose(d6[3:6], R @ xdot[3:6], atol=1e-10)
        np.testing.assert_allclose(d6[0:3], xdot[0:3], atol=1e-12)


def test_table_3_1_inertia_is_rejected_and_correction_shipped():
    with pytest.raises(ParameterError, match="not positive definite"):
        load_vehicle("tricopter-3dp", Ixz=0.029763)
    assert load_vehicle("tricopter-3dp").Ixz == pytest.approx(0.0029763)


def test_talon_warns_about_triangle_inequality():
    with pytest.warns(InertiaWarning, match="triangle inequality"):
        load_vehicle("tricopter-talon")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("mass", 0.0, "mass"),
        ("mass", -1.0, "mass"),
        ("KF", -1e-5, "KF"),
        ("Ixx", float("nan"), "Ixx"),
        ("omega_max", 10.0, "omega_max"),
    ],
)
def test_bad_parameters_name_the_field(field, value, match):
    with pytest.raises(ParameterError, match=match):
        load_vehicle("quad-micro", **{field: value})


def test_unknown_keys_and_vehicles_are_named():
    with pytest.raises(ConfigError, match="wingspan"):
        load_vehicle("quad-micro", wingspan=1.0)
    with pytest.raises(ConfigError, match="no-such"):
        load_vehicle("no-such")


def test_shipped_sets_load():
    assert set(VEHICLES) <= set(available_vehicles())
    assert _load("quad-m100").mass == 3.8
    v = _load("quad-micro")
    assert (v.mass, v.l1, v.l2) == (0.89, 0.073, 0.098)


def test_toml_config_errors_name_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("a = [")
    with pytest.raises(ConfigError, match=r"bad\.toml"):
        load_toml(p)


def test_max_torque_is_derived_from_the_rotors_where_a_file_gives_none(tmp_path):
    from aerolearn.models.params import derived_max_torque, vehicle_from_toml

    p = tmp_path / "q.toml"
    p.write_text(
        'kind = "quadrotor"\nmass = 0.6\nl1 = 0.08\nl2 = 0.1\nIxx = 0.0025\nIyy = 0.0025\n'
        "Izz = 0.0045\nKF = 7.5e-7\nKtau = 1.2e-8\nrotor_radius = 0.064\nomega_max = 2500.0\n"
    )
    v = vehicle_from_toml(p)
    f_h = 0.6 * 9.81 / 4  # N, each rotor's hover share; 7.5e-7 * 2500^2 = 4.69 N > 2 f_h
    assert v.max_torque == pytest.approx((f_h * 4 * 0.1, f_h * 4 * 0.08, 4 * f_h * 1.2e-8 / 7.5e-7))
    assert v.max_torque_note.startswith("derived from the rotors")
    # derived again for a changed vehicle; a given value stays
    heavy = v.with_(mass=0.9)
    assert heavy.max_torque[0] == pytest.approx(v.max_torque[0] * 1.5)
    given = vehicle_from_toml(p, max_torque=[0.3, 0.3, 0.05])
    assert given.max_torque_note == "given" and given.with_(mass=0.9).max_torque == (0.3, 0.3, 0.05)
    # little margin above hover: the authority is the margin, not the hover share
    weak = vehicle_from_toml(p, KF=4.0e-7)  # 2.5 N a rotor: 1.03 N above the 1.47 N share
    assert weak.max_torque[0] == pytest.approx((4.0e-7 * 2500**2 - f_h) * 4 * 0.1)
    # a tricopter's yaw comes from its back rotor's tilt
    tri = _load("tricopter-3dp")
    (_, _, tz), note = derived_max_torque(tri)
    assert tz == pytest.approx(tri.l1 * tri.hover_thrust / 3 * math.sin(tri.mu_max))
    assert "mu_max = 30.0 deg" in note


@pytest.mark.parametrize(
    "name, given, derived",
    [
        # the shipped files keep their explicit values (thesis results are flown with them); the
        # rotors would give these (N m), 1.2-2.1 times as much
        ("tricopter-3dp", (1.6, 1.6, 0.4), (1.999, 2.207, 0.670)),
        ("tricopter-talon", (1.5, 1.5, 0.5), (2.627, 3.024, 0.697)),
        ("quad-m100", (4.0, 4.0, 0.8), (8.574, 8.574, 0.648)),
        ("quad-micro", (0.6, 0.5, 0.1), (0.856, 0.637, 0.119)),
    ],
)
def test_shipped_vehicles_keep_their_explicit_max_torque(name, given, derived):
    from aerolearn.models.params import derived_max_torque

    v = _load(name)
    assert v.max_torque == given and v.max_torque_note == "given"
    assert derived_max_torque(v)[0] == pytest.approx(derived, abs=1e-3)


def test_the_variable_step_rk4_is_rk4_at_the_given_step():
    from aerolearn.models import rk4, rk4_variable_step, translational_ode

    f = translational_ode()
    x = np.array([0.1, -0.2, 1.0, 0.5, 0.0, -0.3])
    u = np.array([0.05, -0.02, 0.1, 15.0])
    p = np.array([1.5, 0.2, -0.1, 0.0])  # mass (kg) and an extra force (N)
    for h in (0.003, 0.02):
        want = np.asarray(rk4(f, h)(x, u, p)).ravel()
        got = np.asarray(rk4_variable_step(f)(x, u, p, h)).ravel()
        assert np.allclose(got, want, rtol=0, atol=1e-14)
        assert not np.allclose(got, x)  # it moved
