"""Chapter 6 tuning in the world of the plant profile (issue #21 point 5).

On ``flight`` the DNN's training flights fly the vehicle's world and the dataset holds the
estimate the NMPC saw; the physics-plant episodes fly that world and are graded on the estimate;
the DNN-plant episodes give the controller the sensing setup's noise. On ``ideal`` everything is
as before the profiles: the numbers below were recorded on the code before the profiles reached
the tuning (commit 916e433), and the ``ideal`` profile reproduces them (to the bit, on the machine
that recorded them: dataset hash cce0625e...).
"""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.config import from_mapping
from aerolearn.models.params import GRAVITY, load_vehicle
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning import episodes
from aerolearn.tuning.data import collect_flights, training_flight, training_world
from aerolearn.tuning.episodes import (
    FlightModesConfig,
    fly_model,
    fly_physics,
    grade_trace,
    mode_flight,
    run_episode,
    tuning_world,
)
from aerolearn.tuning.grading import FlightMode, GradingConfig, criteria, world_velocity
from aerolearn.tuning.nmpc import TunedNmpc, WeightSet
from aerolearn.tuning.tuner import PhysicsEvaluator

VEH = load_vehicle("quad-micro")
GOOD = WeightSet((100, 100, 100, 50, 50, 50), (800, 800, 800, 0.09))
# the reference previewed over the horizon, as the tuning flew before issue #22 held it constant
IDEAL = FlightModesConfig(profile="ideal", horizon_reference="preview")
IDEAL_NOISY = FlightModesConfig(
    profile="ideal", meas_noise=(0.002, 0.01, 0.002, 0.01), horizon_reference="preview"
)


@pytest.fixture(scope="module")
def tuned():
    return TunedNmpc(VEH)


class Toy:
    """A deterministic 50 Hz plant: the attitude follows the command at once, the thrust acts
    along the body z axis (a stand-in for the DNN plant)."""

    dt = 0.02

    def __init__(self, mass: float) -> None:
        self.m = mass

    def reset(self, x0, u0) -> None:
        self.x = np.array(x0, float)
        self.vw = np.zeros(3)

    def step(self, u):
        phi, th, psi = u[0], u[1], u[2]
        cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
        cp, sp = np.cos(psi), np.sin(psi)
        R = np.array(
            [
                [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
                [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
                [-st, sf * ct, cf * ct],
            ]
        )
        a = R @ np.array([0, 0, u[3] / self.m]) - np.array([0, 0, GRAVITY])
        self.vw = self.vw + a * self.dt
        pos = self.x[0:3] + self.vw * self.dt
        self.x = np.concatenate([pos, R.T @ self.vw, [phi, th, psi], [0, 0, 0]])
        return self.x.copy()


# --- (a) the DNN's training data on 'flight' is the estimate of a flight in the vehicle's world


def test_training_flights_fly_the_world_and_the_dataset_is_the_estimate():
    world = training_world(VEH)
    assert world.profile is PlantProfile.FLIGHT and world.disturbances
    log = training_flight(VEH, 0, world, duration=4.0, seed=3)
    plant = log.meta["plant"]
    assert plant["profile"] == "flight" and plant["vehicle_class"] == "micro-quadrotor"
    names = {m["name"] for m in plant["mismatches"]}
    assert {"rotor drag", "thrust-map error", "battery sag", "actuator delay"} <= names
    ds = collect_flights(VEH, n_flights=1, duration=4.0, seed=3)
    n = ds.states[0].shape[0]
    assert n == log.meas.shape[0]
    # the dataset is the measurement the NMPC saw, not the true state
    np.testing.assert_array_equal(ds.states[0], log.meas[:n])
    np.testing.assert_array_equal(ds.commands[0], log.command[:n])
    err = ds.states[0] - log.state[:n]
    assert np.abs(err[:, 0:3]).max() > 1e-4  # position noise (1 mm) and 20 ms of latency
    assert np.abs(err[:, 0:3]).max() < 0.1
    # the world's mismatches were active: the same flight on 'ideal' flies another trajectory
    ideal = training_flight(VEH, 0, training_world(VEH, PlantProfile.IDEAL), 4.0, seed=3)
    assert ideal.meta["plant"]["profile"] == "ideal"
    np.testing.assert_array_equal(ideal.meas, ideal.state)  # exact state on 'ideal'
    m = min(n, ideal.state.shape[0])
    assert np.abs(ideal.state[:m, 0:3] - log.state[:m, 0:3]).max() > 0.01


# --- (b) 'ideal' is the tuning of before the profiles (numbers recorded on the unchanged code)


def test_ideal_training_data_is_unchanged():
    ds = collect_flights(VEH, n_flights=2, duration=4.0, seed=3, profile=PlantProfile.IDEAL)
    assert [s.shape for s in ds.states] == [(201, 12), (201, 12)]
    assert float(sum(s.sum() for s in ds.states)) == pytest.approx(1029.0843879420693, rel=1e-9)
    assert float(sum(c.sum() for c in ds.commands)) == pytest.approx(3504.0720043105716, rel=1e-9)
    assert ds.states[0][5, 0:3] == pytest.approx(
        [0.7530324432995452, -0.22045520149250777, 1.4073480705691068], rel=1e-9
    )


def test_ideal_episodes_are_unchanged(tuned):
    ctrl = tuned.apply(GOOD)
    tr = fly_model(Toy(VEH.mass), ctrl, mode_flight(FlightMode.HOVER, IDEAL), None, IDEAL)
    assert tr.status == "ok"
    assert float(np.sum(tr.state[:, :3])) == pytest.approx(299.51938323539, rel=1e-9)
    assert float(np.sum(tr.command)) == pytest.approx(2191.462655070659, rel=1e-9)
    res = run_episode(GOOD, lambda f, tol: fly_model(Toy(VEH.mass), ctrl, f, tol, IDEAL), 0, IDEAL)
    assert res.grade == pytest.approx(24.033836455123943, rel=1e-9)
    ctrl = tuned.apply(GOOD)
    tr = fly_model(Toy(VEH.mass), ctrl, mode_flight(FlightMode.HOVER), None, IDEAL_NOISY)
    assert float(np.sum(tr.state[:, :3])) == pytest.approx(299.9877416135637, rel=1e-9)
    assert float(np.sum(tr.command)) == pytest.approx(2191.8152546084098, rel=1e-9)
    g, info = PhysicsEvaluator(VEH, (), IDEAL)(GOOD.vector, 0)
    assert g == pytest.approx(23.109636541204264, rel=1e-9)
    assert info["modes"][1]["criteria"][8] == pytest.approx(0.6149463498479157, rel=1e-9)
    g, info = PhysicsEvaluator(VEH, (), IDEAL_NOISY)(GOOD.vector, 0)
    assert g == -100.0 and len(info["modes"]) == 1  # the hover's z jerk, as before
    assert info["modes"][0]["criteria"][8] == pytest.approx(1.3284761639409335, rel=1e-9)


def test_profile_switches_every_tuning_flight_from_the_command_line():
    from aerolearn.cli import profile_overlay
    from aerolearn.experiments.tuning.evaluate import EvaluateConfig
    from aerolearn.experiments.tuning.fine_tune import FineTuneConfig
    from aerolearn.experiments.tuning.sessions import BenchmarkConfig
    from aerolearn.tuning.training import TrainModelConfig

    assert profile_overlay(TrainModelConfig(), "ideal") == {"profile": "ideal"}
    assert TrainModelConfig().profile is PlantProfile.FLIGHT
    for cls in (BenchmarkConfig, FineTuneConfig, EvaluateConfig):
        overlay = profile_overlay(cls(), "ideal")
        assert overlay == {"modes": {"profile": "ideal"}}, cls
        assert cls().modes.profile is PlantProfile.FLIGHT
        assert from_mapping(cls, overlay, "").modes.profile is PlantProfile.IDEAL
    assert from_mapping(TrainModelConfig, {"profile": "ideal"}, "").profile is PlantProfile.IDEAL


# --- (c) on 'flight' the grading reads the estimate, and the DNN plant's controller sees noise


def test_physics_episodes_on_flight_fly_the_world_and_are_graded_on_the_estimate(
    tuned, monkeypatch
):
    logs = []
    real = episodes.simulate

    def spy(*args, **kwargs):
        logs.append(real(*args, **kwargs))
        return logs[-1]

    monkeypatch.setattr(episodes, "simulate", spy)
    flight = mode_flight(FlightMode.HOVER)
    tr = fly_physics(VEH, tuned.apply(GOOD), flight)
    (log,) = logs
    assert log.meta["plant"]["profile"] == "flight" == tr.extra["plant"]["profile"]
    np.testing.assert_array_equal(tr.state, log.meas)
    np.testing.assert_array_equal(tr.extra["truth"], log.state)
    assert np.abs(log.meas - log.state).max() > 1e-4
    mg = grade_trace(tr, flight, 0)

    def crit(state):
        g = GradingConfig()
        return criteria(
            0.02,
            state[:, :3],
            world_velocity(state),
            tr.ref_pos,
            tr.ref_vel,
            (0,),
            g.settle_band_m,
            g.ss_window_s,
            g.jerk_smooth_s,
        )

    np.testing.assert_array_equal(mg.criteria, crit(log.meas))
    assert not np.array_equal(mg.criteria, crit(log.state))
    # on 'ideal' the same flight is graded on the true state
    logs.clear()
    tr = fly_physics(VEH, tuned.apply(GOOD), mode_flight(FlightMode.HOVER, IDEAL), cfg=IDEAL)
    np.testing.assert_array_equal(tr.state, logs[0].state)
    assert "truth" not in tr.extra


class _Seen:
    """A controller that holds the hover thrust and keeps what it was given."""

    def __init__(self, mass: float) -> None:
        from types import SimpleNamespace

        self.config = SimpleNamespace(mass=mass)
        self.seen: list[np.ndarray] = []

    def reset(self) -> None:
        pass

    def step(self, t, meas, ref, estimate):
        from types import SimpleNamespace

        self.seen.append(np.array(meas))
        return SimpleNamespace(command=np.array([0.0, 0.0, 0.0, self.config.mass * GRAVITY]))


def test_dnn_plant_episodes_give_the_controller_the_sensing_noise():
    flight = mode_flight(FlightMode.HOVER)
    world = tuning_world(VEH)
    std = np.asarray(world.sensors.noise_std)
    ctrl = _Seen(VEH.mass)
    tr = fly_model(Toy(VEH.mass), ctrl, flight, None, FlightModesConfig(), world)  # type: ignore[arg-type]
    assert tr.extra["plant"]["profile"] == "flight"
    noise = np.asarray(ctrl.seen) - tr.state[: len(ctrl.seen)]
    assert noise.std(axis=0) == pytest.approx(std, rel=0.25)
    # the velocity noise is coloured as the sensing setup's (tau 0.05 s: lag-1 correlation at
    # 50 Hz exp(-0.4) = 0.67), the position noise white
    v = noise[:, 3]
    assert np.corrcoef(v[:-1], v[1:])[0, 1] == pytest.approx(np.exp(-0.02 / 0.05), abs=0.12)
    p = noise[:, 0]
    assert abs(np.corrcoef(p[:-1], p[1:])[0, 1]) < 0.15
    # on 'ideal' the controller sees the plant's state exactly
    ctrl = _Seen(VEH.mass)
    tr = fly_model(Toy(VEH.mass), ctrl, flight, None, IDEAL)  # type: ignore[arg-type]
    np.testing.assert_array_equal(np.asarray(ctrl.seen), tr.state[: len(ctrl.seen)])
