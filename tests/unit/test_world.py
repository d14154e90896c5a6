"""The plant profiles: every mismatch of ``flight`` is active there and absent on ``ideal``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.errors import ConfigError
from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import load_vehicle
from aerolearn.models.params import GRAVITY
from aerolearn.references import Circle, Hover
from aerolearn.scenarios import FlightConfig, Scenario, scenario_from_mapping
from aerolearn.sim.profile import (
    SENSING,
    VALUES,
    PlantProfile,
    SensingSetup,
    VehicleClass,
    WorldOverrides,
    profile_table,
    resolve_world,
    vehicle_class,
)
from aerolearn.sim.runner import simulate
from aerolearn.sim.sensors import Sensor, SensorConfig
from aerolearn.sim.settings import RunnerConfig

TRI = load_vehicle("tricopter-3dp")


class Constant:
    """An attitude-thrust command held for the whole flight (optionally stepped at ``t_step``)."""

    def __init__(self, cmd, rate_hz=100.0, step_to=None, t_step=math.inf):
        self.name, self.rate_hz = "constant", rate_hz
        self.cmd, self.step_to, self.t_step = np.asarray(cmd, float), step_to, t_step

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate):
        cmd = self.step_to if t >= self.t_step - 1e-9 else self.cmd
        return ControlOutput(np.asarray(cmd, float), CommandKind.ATTITUDE_THRUST)


def _fly(world, ctrl, duration, x0=None, ref=None, dists=()):
    ref = ref or Hover(point=(0.0, 0.0, 5.0), duration=duration)
    return simulate(
        TRI,
        ctrl,
        ref,
        duration,
        x0=x0,
        disturbances=(*dists, *world.disturbances),
        config=RunnerConfig(sensors=world.sensors, fly_away_m=1e6, diverged_peak_m=1e6),
        seed=3,
    )


FLIGHT = resolve_world(TRI, PlantProfile.FLIGHT)
IDEAL = resolve_world(TRI, PlantProfile.IDEAL)


def test_the_flight_profile_lists_its_mismatches_with_sources():
    names = {m.name for m in FLIGHT.mismatches}
    assert len(names) >= 5
    assert {"rotor drag", "thrust-map error", "motor time constant", "actuator delay"} <= names
    assert all(m.source for m in FLIGHT.mismatches)
    assert IDEAL.mismatches == () and IDEAL.disturbances == ()
    assert FLIGHT.meta()["profile"] == "flight" and IDEAL.meta()["profile"] == "ideal"
    table = profile_table()
    for cls in VehicleClass:
        assert cls.value in table
    assert "Faessler" in table and "EKF2_BCOEF" in table


def test_vehicle_classes_and_sensing_setups():
    assert vehicle_class(TRI) is VehicleClass.TRICOPTER
    assert vehicle_class(load_vehicle("quad-micro")) is VehicleClass.MICRO_QUAD
    m100 = resolve_world(load_vehicle("quad-m100"))
    assert m100.sensing is SensingSetup.GNSS_IMU
    assert m100.sensors.noise_std == SENSING[SensingSetup.GNSS_IMU].noise_std.value
    assert FLIGHT.sensing is SensingSetup.MOTION_CAPTURE


def test_level_flight_at_constant_speed_needs_the_tilt_the_drag_implies():
    """Started at 2 m/s level: pitched by the drag's tilt, the flight profile's vehicle keeps its
    speed; the ideal plant, which has no drag, accelerates at g tan(theta)."""
    v = 2.0
    d_x = VALUES[VehicleClass.TRICOPTER].rotor_drag.value[0]
    cda = VALUES[VehicleClass.TRICOPTER].drag_area_m2.value
    a_drag = d_x * v + 0.5 * 1.225 * cda * v * v / TRI.mass
    theta = math.atan(a_drag / GRAVITY)
    # the thrust that holds the height with the flight profile's thrust-map error
    kf = 1.0 + VALUES[VehicleClass.TRICOPTER].thrust_map_error.value
    cmd = [0.0, theta, 0.0, TRI.mass * GRAVITY / math.cos(theta)]
    x0 = np.zeros(12)
    x0[2], x0[3], x0[7] = 5.0, v * math.cos(theta), theta
    x0[5] = -v * math.sin(theta)  # body velocity of a level 2 m/s flight
    speeds = {}
    for world in (FLIGHT, IDEAL):
        log = _fly(world, Constant(cmd), 2.0, x0=x0)
        vel_w = np.gradient(log.pos[:, 0], log.t)
        speeds[world.profile] = float(np.mean(vel_w[-20:]))
    assert speeds[PlantProfile.FLIGHT] == pytest.approx(v, abs=0.15)
    # ideal: no drag, so the tilt accelerates it (about g tan(theta) = 0.6 m/s^2 over 2 s)
    assert speeds[PlantProfile.IDEAL] > v + 0.6
    assert kf < 1.0


def test_the_hover_command_differs_from_m_g_by_the_thrust_map_error():
    """Commanding m g: the ideal plant hovers; on flight the vehicle sinks at the rate the K_F
    error (and the first seconds of battery sag) imply."""
    cmd = [0.0, 0.0, 0.0, TRI.hover_thrust]
    x0 = np.zeros(12)
    x0[2] = 5.0
    err = VALUES[VehicleClass.TRICOPTER].thrust_map_error.value
    out = {}
    for world in (FLIGHT, IDEAL):
        log = _fly(world, Constant(cmd), 2.0, x0=x0)
        out[world.profile] = log
    z_ideal = out[PlantProfile.IDEAL].pos[:, 2]
    assert np.max(np.abs(z_ideal - 5.0)) < 0.02
    log = out[PlantProfile.FLIGHT]
    # vertical acceleration from t = 0.5 s (the motors have spun up) to 2 s
    t, z = log.t, log.pos[:, 2]
    sel = t >= 0.5
    acc = np.polyfit(t[sel], z[sel], 2)[0] * 2.0
    assert acc == pytest.approx(err * GRAVITY, rel=0.25)


def test_a_thrust_step_shows_the_motor_lag_and_the_actuator_delay():
    """A thrust step at 1 s: on ideal the rotors answer at once; on flight the command waits for
    the actuator delay and the rotor speed follows with the motor's time constant."""
    x0 = np.zeros(12)
    x0[2] = 5.0
    hover = [0.0, 0.0, 0.0, TRI.hover_thrust]
    up = [0.0, 0.0, 0.0, 1.3 * TRI.hover_thrust]
    cv = VALUES[VehicleClass.TRICOPTER]
    rise = {}
    for world in (FLIGHT, IDEAL):
        log = _fly(world, Constant(hover, rate_hz=500.0, step_to=up, t_step=1.0), 1.5, x0=x0)
        w = log.actuators[:, 0]
        w0, w1 = w[log.t < 1.0][-1], w[-1]
        frac = (w - w0) / (w1 - w0)
        after = log.t >= 1.0
        # the first time the rotor speed has covered 63 % of the step
        rise[world.profile] = float(log.t[after][np.argmax(frac[after] >= 0.63)] - 1.0)
    expected = cv.actuator_delay_s.value + cv.motor_time_constant_s.value
    assert rise[PlantProfile.IDEAL] <= 0.004
    assert rise[PlantProfile.FLIGHT] == pytest.approx(expected, abs=0.012)


def test_the_estimate_lags_the_truth_by_the_latency_and_its_noise_is_coloured():
    ref = Circle(radius=1.5, speed=1.5, z=2.0, laps=1.0, ramp=0.0)
    log = simulate(
        TRI,
        Constant([0.0, 0.0, 0.0, TRI.hover_thrust], rate_hz=100.0),
        ref,
        3.0,
        x0=np.array([0, 0, 5.0, 1.0, 0.5, 0, 0, 0, 0, 0, 0, 0.3]),
        config=RunnerConfig(sensors=replace(FLIGHT.sensors, noise_std=(0.0,) * 12), fly_away_m=1e6),
        seed=1,
    )
    # without noise, the estimate is the state sampled at the rate and delivered after the latency
    lat = SENSING[SensingSetup.MOTION_CAPTURE].latency_s.value
    period = 1.0 / SENSING[SensingSetup.MOTION_CAPTURE].rate_hz.value
    t, x, m = log.t, log.state[:, 0], log.meas[:, 0]
    age = []
    for i in range(10, len(t)):
        j = np.searchsorted(t, t[i] - lat - period - 1e-9)
        # which past true value the measurement equals (interpolated on the 10 ms log grid)
        lag = t[i] - np.interp(m[i], x[j - 5 : i + 1], t[j - 5 : i + 1])
        age.append(lag)
    age = np.asarray(age)
    assert lat - 1e-3 <= np.median(age) <= lat + period + 1e-3
    ideal = simulate(
        TRI,
        Constant([0.0, 0.0, 0.0, TRI.hover_thrust], rate_hz=100.0),
        ref,
        1.0,
        x0=np.array([0, 0, 5.0, 1.0, 0.5, 0, 0, 0, 0, 0, 0, 0.3]),
        config=RunnerConfig(sensors=replace(IDEAL.sensors, noise_std=(0.0,) * 12)),
        seed=1,
    )
    np.testing.assert_array_equal(ideal.meas, ideal.state)
    # coloured noise: a Gauss-Markov channel's lag-tau autocorrelation is about exp(-1)
    cfg = SensorConfig(noise_std=(1.0,) * 12, rate_hz=100.0, noise_tau_s=0.1)
    s = Sensor(cfg, np.random.default_rng(0))
    n = np.array([s.measure(k * 0.01, np.zeros(12))[3] for k in range(20000)])
    assert np.std(n) == pytest.approx(1.0, rel=0.1)
    r = np.corrcoef(n[:-10], n[10:])[0, 1]
    assert r == pytest.approx(math.exp(-1.0), abs=0.06)
    white = Sensor(replace(cfg, noise_tau_s=0.0), np.random.default_rng(0))
    w = np.array([white.measure(k * 0.01, np.zeros(12))[3] for k in range(5000)])
    assert abs(np.corrcoef(w[:-10], w[10:])[0, 1]) < 0.05


def test_scenarios_choose_the_profile_and_override_any_value():
    base = {
        "reference": {"kind": "hover", "point": [0.0, 0.0, 1.0], "duration": 2.0},
        "flight": {"vehicle": "tricopter-3dp"},
    }
    sc = scenario_from_mapping(base)
    assert sc.flight.profile is PlantProfile.FLIGHT
    over = scenario_from_mapping(
        {**base, "flight": {"vehicle": "tricopter-3dp", "world": {"thrust_map_error": 0.02}}}
    )
    w = over.flight.resolve_world()
    m = {x.name: x for x in w.mismatches}
    assert (
        m["thrust-map error"].value == 0.02 and m["thrust-map error"].source == "scenario override"
    )
    ideal = scenario_from_mapping(
        {**base, "flight": {"vehicle": "tricopter-3dp", "profile": "ideal"}}
    )
    assert ideal.flight.resolve_world().disturbances == ()
    with pytest.raises(ConfigError, match=r"flight\.world"):
        scenario_from_mapping(
            {**base, "flight": {"vehicle": "tricopter-3dp", "world": {"wind_speed": 3.0}}}
        )
    with pytest.raises(ConfigError, match=r"ThrustMapError\.error"):
        FlightConfig(world=WorldOverrides(thrust_map_error=0.9)).resolve_world()
    # a scenario round-trips with its profile
    text = Scenario("s", over.flight, over.reference).dumps()
    assert "thrust_map_error = 0.02" in text


def test_the_docs_page_lists_the_profile_as_the_code_has_it():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "world.md").read_text()
    start = text.index("<!-- profile-table")
    body = text[text.index("\n", start) + 1 : text.index("<!-- /profile-table -->")]
    assert body.strip() == profile_table().strip()


def test_show_profile_and_run_profile_reach_every_flight(capsys):
    from aerolearn.cli import main, profile_overlay
    from aerolearn.experiments.catalog import get

    assert main(["show", "profile"]) == 0
    out = capsys.readouterr().out
    assert "thrust_map_error" in out and "motion-capture" in out and "gnss-imu" in out
    # --profile ideal reaches the flight of every aerial experiment and the cascade's own field
    assert profile_overlay(get("nmhe/payload-drop").default_config(), "ideal") == {
        "flight": {"profile": "ideal"}
    }
    assert profile_overlay(get("nmhe/cascade-square").default_config(), "ideal") == {
        "profile": "ideal"
    }
    assert profile_overlay(get("slflc/second-order").default_config(), "ideal") == {}


def test_a_vehicle_toml_overrides_the_profile_and_a_scenario_wins_over_it(tmp_path, user_quad_toml):
    (tmp_path / "q.toml").write_text(
        user_quad_toml + "\n[world]\nthrust_map_error = 0.03\nmotor_time_constant_s = 0.01\n"
    )
    base = {
        "reference": {"kind": "hover", "point": [0.0, 0.0, 1.0], "duration": 2.0},
        "flight": {"vehicle": "q.toml", "world": {"motor_time_constant_s": 0.05}},
    }
    sc = scenario_from_mapping(base, base_dir=tmp_path)
    assert sc.flight.load_vehicle().mass > 0  # the [world] table is not a vehicle parameter
    m = {x.name: x for x in sc.flight.resolve_world().mismatches}
    assert m["thrust-map error"].value == 0.03
    assert m["thrust-map error"].source == "vehicle TOML override"
    assert m["motor time constant"].value == 0.05
    assert m["motor time constant"].source == "scenario override"
    (tmp_path / "bad.toml").write_text(user_quad_toml + "\n[world]\nwind = 1.0\n")
    with pytest.raises(ConfigError, match="wind"):
        FlightConfig(vehicle=str(tmp_path / "bad.toml")).resolve_world()
