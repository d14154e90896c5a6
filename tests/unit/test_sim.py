"""Plant, disturbances, runner and log: agreement with the model, direction of each disturbance,
exit statuses, determinism and lossless logs."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from aerolearn.errors import ConfigError, ParameterError, ShapeError
from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.log import Log
from aerolearn.models import GRAVITY, hover_trim, load_vehicle, nominal_params, rigid_body_ode
from aerolearn.references import Hover
from aerolearn.sim.disturbances import (
    BatterySag,
    CoefficientDrift,
    CommandDelay,
    ConstantForce,
    GroundEffect,
    GroundEffectModel,
    MotorLag,
    PayloadDrop,
    ground_effect_ratio,
)
from aerolearn.sim.outcome import ExitStatus
from aerolearn.sim.plant import EXT_SIZE, PlantConfig, PlantModel
from aerolearn.sim.runner import simulate
from aerolearn.sim.sensors import DropoutMode, SensorConfig
from aerolearn.sim.settings import RunnerConfig
from aerolearn.sim.wind import FanGust, OutdoorWind, thesis_fans

V = load_vehicle("tricopter-3dp")
Q = load_vehicle("quad-micro")


@dataclass
class Const:
    """Open-loop controller: a constant command."""

    command: np.ndarray
    kind: CommandKind = CommandKind.ATTITUDE_THRUST
    name: str = "const"
    rate_hz: float = 50.0

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):
        return ControlOutput(
            np.array(self.command, dtype=float),
            self.kind,
            {"seen_nan": float(np.isnan(measurement).any())},
        )


def hover_cmd(v=V, scale=1.0):
    trim = hover_trim(v)
    # at the tricopter's trim the body z force is m g cos(phi): the tilted rotor carries the rest
    return np.array([trim.phi, trim.theta, 0.0, v.hover_thrust * math.cos(trim.phi) * scale])


def fly(dist=(), duration=2.0, z0=1.0, cmd=None, vehicle=V, cfg=None, seed=0, ctrl=None):
    x0 = hover_trim(vehicle).state((0.0, 0.0, z0))
    ctrl = ctrl or Const(hover_cmd(vehicle) if cmd is None else cmd)
    return simulate(
        vehicle,
        ctrl,
        Hover(point=(0, 0, z0), duration=duration),
        duration,
        x0=x0,
        disturbances=dist,
        seed=seed,
        config=cfg or RunnerConfig(fly_away_m=100.0),
    )


def test_compiled_plant_matches_symbolic_tick_and_model():
    cfg = PlantConfig()
    pm = PlantModel(V, cfg, ground_effect=None, motor_tau=0.0)
    assert pm.compiled
    rng = np.random.default_rng(0)
    z = np.zeros(EXT_SIZE)
    z[:12] = hover_trim(V).state()
    z[3:6] = rng.normal(0, 0.3, 3)
    eff = nominal_params(V)
    cmd = np.array([0.05, -0.03, 0.1, V.hover_thrust])
    ref = z.copy()
    for _ in range(7):
        ref = pm._att(ref, cmd, eff).full().ravel()
    np.testing.assert_allclose(pm.advance(z, cmd, eff, 7, True), ref, rtol=1e-12, atol=1e-12)
    # actuator mode with constant rotor speeds integrates the same model as rigid_body_ode
    u = hover_trim(V).actuators
    z2 = pm.advance(z, u, eff, 1, False)
    f = rigid_body_ode(V)
    x, h = z[:12].copy(), cfg.dt
    for _ in range(cfg.substeps):
        k1 = f(x, u, eff).full().ravel()
        k2 = f(x + h / 2 * k1, u, eff).full().ravel()
        k3 = f(x + h / 2 * k2, u, eff).full().ravel()
        k4 = f(x + h * k3, u, eff).full().ravel()
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(z2[:12], x, rtol=1e-12, atol=1e-12)


def test_trimmed_hover_holds_with_the_low_level_loop():
    log = fly(duration=3.0)
    assert log.meta["exit_status"] == "ok"
    assert np.max(np.abs(log.state[:, 0:3] - [0, 0, 1.0])) < 1e-3


def test_payload_drop_makes_uncorrected_vehicle_climb():
    base = fly()
    drop = fly((PayloadDrop(times=(0.5,), drops=(0.143,)),))
    assert drop.truth_of("m")[-1] == pytest.approx(V.mass - 0.143)
    assert drop.state[-1, 2] > base.state[-1, 2] + 0.3


def test_ground_effect_models():
    cb = GroundEffect(model=GroundEffectModel.CHEESEMAN_BENNETT)
    assert cb.ratio(0.15, V) == pytest.approx(1 / (1 - (V.rotor_radius / 0.6) ** 2))
    assert ground_effect_ratio(10.0, V.rotor_radius) == pytest.approx(1.0, abs=1e-4)
    # the multirotor model for a quadrotor is the published formula (Sanchez-Cuevas et al. 2017)
    R, z, Kb = Q.rotor_radius, 0.12, 2.0
    d = 2 * Q.l2  # adjacent rotors (front-right, front-left)
    d2 = 2 * Q.l1  # adjacent rotors (front-right, back-right)
    diag = 2 * math.hypot(Q.l1, Q.l2)
    b = math.hypot(Q.l1, Q.l2)
    loss = (R / (4 * z)) ** 2
    loss += (R**2 / 2) * z * (1 / (d**2 + 4 * z**2) ** 1.5 + 1 / (d2**2 + 4 * z**2) ** 1.5)
    loss += (R**2 / 2) * z / (diag**2 + 4 * z**2) ** 1.5 + 2 * Kb * R**2 * z / (
        b**2 + 4 * z**2
    ) ** 1.5
    assert GroundEffect(body_factor=Kb).ratio(z, Q) == pytest.approx(1 / (1 - loss), rel=1e-12)
    mr = GroundEffect()
    assert mr.ratio(0.15, V) > cb.ratio(0.15, V) > 1.0
    assert mr.ratio(5.0, V) == pytest.approx(1.0, abs=2e-3)


def test_ground_effect_body_factor_is_the_vehicles_unless_given():
    # K_b belongs to the airframe: the 3D-printed tricopter's is calibrated (0.1), the default 2
    assert V.ground_effect_body_factor == pytest.approx(0.1)
    assert load_vehicle("quad-micro").ground_effect_body_factor == pytest.approx(2.0)
    heavy = load_vehicle("tricopter-3dp", ground_effect_body_factor=2.0)
    for z in (0.125, 0.3, 0.8):
        assert GroundEffect().ratio(z, V) == pytest.approx(
            GroundEffect(body_factor=0.1).ratio(z, V)
        )
        assert GroundEffect().ratio(z, heavy) == pytest.approx(
            GroundEffect(body_factor=2.0).ratio(z, V)
        )
        assert GroundEffect(body_factor=0.0).ratio(z, V) < GroundEffect().ratio(z, V)
    # Fig. 4.7: "negligible" ground effect at 0.8 m, a few per cent at 0.125 m
    assert GroundEffect().ratio(0.8, V) < 1.01 < 1.05 < GroundEffect().ratio(0.125, V)
    with pytest.raises(ParameterError, match="ground_effect_body_factor"):
        load_vehicle("tricopter-3dp", ground_effect_body_factor=-1.0)
    with pytest.raises(ConfigError, match=r"GroundEffect\.body_factor"):
        GroundEffect(body_factor=-0.5)


def test_ground_effect_raises_thrust_near_ground():
    near = fly((GroundEffect(),), z0=0.15, duration=0.5)
    far = fly((), z0=0.15, duration=0.5)
    high = fly((GroundEffect(),), z0=3.0, duration=0.5)
    assert near.state[-1, 2] - 0.15 > far.state[-1, 2] - 0.15 + 0.05
    assert abs(high.state[-1, 2] - 3.0) < 0.01


def test_fans_push_along_their_axes():
    log = fly((FanGust(fans=thesis_fans(2.5, chapter=3)),), duration=1.5)
    dx, dy = log.state[-1, 0], log.state[-1, 1]
    assert dx > 0.2 and dy < -0.2  # ch. 3 fans blow along +x and -y
    fx, fy = log.truth_of("Fx"), log.truth_of("Fy")
    assert 0.8 < fx[1] < 2.5 and -2.5 < fy[1] < -0.8  # ~1.5 N per fan at level 2
    log4 = fly((FanGust(fans=thesis_fans(2.2, chapter=4), speed_range=(4.2, 4.8)),), duration=1.5)
    assert log4.state[-1, 0] < -0.2 and log4.state[-1, 1] > 0.2


def test_outdoor_wind_follows_its_direction():
    log = fly(
        (OutdoorWind(delta=(0.5, 0.0, 0.0), f_m=3.0, period=10.0, sigma_w=0.0),), duration=1.5
    )
    assert log.state[-1, 0] > 0.2 and abs(log.state[-1, 1]) < 0.05


def test_constant_force_and_coefficient_changes():
    assert fly((ConstantForce(force=(0.0, 0.0, 2.0)),)).state[-1, 2] > 1.3
    assert (
        fly((CoefficientDrift(amplitude_kf=0.2, amplitude_ktau=0.0, period=100.0),)).state[-1, 2]
        > 1.5
    )
    assert fly((BatterySag(loss=0.3, duration=1.0),)).state[-1, 2] < 0.5


def test_command_delay_and_motor_lag_slow_the_response():
    cmd = hover_cmd(scale=1.3)
    base = fly(cmd=cmd, duration=0.3)
    delayed = fly((CommandDelay(0.1),), cmd=cmd, duration=0.3)
    lagged = fly((MotorLag(0.1),), cmd=cmd, duration=0.3)
    assert delayed.state[-1, 2] < base.state[-1, 2] - 1e-3
    assert lagged.state[-1, 2] < base.state[-1, 2] - 1e-3


def test_exit_statuses_instead_of_exceptions():
    fall = fly(cmd=np.array([0, 0, 0, 0.0]), z0=5.0, duration=3.0)
    assert fall.meta["exit_status"] == ExitStatus.CRASH.value and fall.meta["exit_time"] < 3.0
    away = fly(cmd=hover_cmd(scale=1.7), duration=5.0, cfg=RunnerConfig(fly_away_m=2.0))
    assert away.meta["exit_status"] == ExitStatus.FLY_AWAY.value
    flip = fly(cmd=np.array([1.5, 0, 0, V.hover_thrust]), duration=2.0)
    assert flip.meta["exit_status"] == ExitStatus.CRASH.value
    nan = fly(cmd=np.array([np.nan, 0, 0, V.hover_thrust]), duration=1.0)
    assert nan.meta["exit_status"] == ExitStatus.NON_FINITE.value


def test_sensors_noise_delay_dropout():
    noisy = SensorConfig(noise_std=(0.01,) * 12)
    log = fly(cfg=RunnerConfig(sensors=noisy, fly_away_m=100.0), duration=2.0)
    resid = log.meas - log.state
    assert 0.006 < np.std(resid) < 0.014
    drop = SensorConfig(dropout=0.5, dropout_mode=DropoutMode.NAN)
    log = fly(cfg=RunnerConfig(sensors=drop, fly_away_m=100.0), duration=2.0)
    assert 0.3 < np.mean(log.ctrl["seen_nan"]) < 0.7
    delayed = SensorConfig(delay_s=0.1)
    log = fly(
        cmd=hover_cmd(scale=1.2), cfg=RunnerConfig(sensors=delayed, fly_away_m=100.0), duration=1.0
    )
    k = 30  # 0.6 s at 50 Hz; the measurement is the state of 0.1 s (5 samples) earlier
    np.testing.assert_allclose(log.meas[k], log.state[k - 5], atol=1e-12)


def test_same_seed_identical_log_and_lossless_save(tmp_path):
    dist = (FanGust(),)
    cfg = RunnerConfig(sensors=SensorConfig(noise_std=(0.01,) * 12), fly_away_m=100.0)
    a = fly(dist, cfg=cfg, seed=5)
    b = fly(dist, cfg=cfg, seed=5)
    # wall time, the machine's load and the controller's measured step times are measurements
    # of the machine, not of the flight
    c = fly(dist, cfg=cfg, seed=6)
    machine = ("wall_time_s", "machine", "compute_ms")
    assert a.equals(b, ignore=machine)
    assert not a.equals(c, ignore=machine)
    path = a.save(tmp_path / "log.npz")
    back = Log.load(path)
    assert back.equals(a) and back.meta == a.meta


def test_bad_inputs_raise_named_errors():
    with pytest.raises(ConfigError, match="drops"):
        PayloadDrop(times=(1.0,), drops=(-0.1,))
    with pytest.raises(ConfigError, match="noise_std"):
        SensorConfig(noise_std=(0.1,) * 3)
    with pytest.raises(ConfigError, match="low_level"):
        PlantConfig(
            dt=0.001,
            low_level=__import__("aerolearn.sim.lowlevel", fromlist=["x"]).LowLevelConfig(
                rate_hz=300.0
            ),
        )
    with pytest.raises(ShapeError):
        fly(ctrl=Const(np.zeros(3)))
    with pytest.raises(ConfigError, match="duration"):
        simulate(V, Const(hover_cmd()), Hover(), -1.0)


def test_quadrotor_hover_and_actuator_commands():
    trim = hover_trim(Q)
    log = fly(vehicle=Q, ctrl=Const(trim.actuators, kind=CommandKind.ACTUATORS), duration=1.0)
    assert np.max(np.abs(log.state[:, 2] - 1.0)) < 1e-6
    assert math.isclose(Q.KF * 4 * trim.actuators[0] ** 2, Q.mass * GRAVITY, rel_tol=1e-12)
