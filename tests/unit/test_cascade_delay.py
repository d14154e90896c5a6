"""The cascade's declared loop delays: prediction over them, the NMHE's aligned inputs, the
recipe's declared values, and the L-NMPC's thrust-share reference (issue 23)."""

from __future__ import annotations

import math
import warnings

import casadi as ca
import numpy as np
import pytest

from aerolearn.control.cascade import CascadeNmpc, CascadeNmpcConfig, LowReference
from aerolearn.control.delay import AlignedInputs, DelayPredictor
from aerolearn.errors import ConfigError
from aerolearn.interfaces import EstimateOutput
from aerolearn.models import GRAVITY, load_vehicle
from aerolearn.recipes import LoopDelays, build_cascade, declared_delays
from aerolearn.sim.profile import PlantProfile, resolve_world

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    TALON = load_vehicle("tricopter-talon")


def _integrator() -> ca.Function:
    """``x' = [x1, u]`` (a double integrator of the input), no parameters that matter."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    return ca.Function("f", [x, u, p], [ca.vertcat(x[1], u[0])])


def test_prediction_integrates_the_commands_sent_over_the_delay():
    # commands 1, 2, 3 sent at t = 0, 0.01, 0.02; at t = 0.03 the measurement is 0.025 s old: the
    # state then saw u = 1 for 0.005 s, u = 2 for 0.01 s and u = 3 for 0.01 s
    pred = DelayPredictor(_integrator(), delay_s=0.025, max_step_s=0.01)
    for k, u in enumerate((1.0, 2.0, 3.0)):
        pred.remember(0.01 * k, np.array([u]))
    x = pred.predict(0.03, np.array([0.0, 0.0]), np.zeros(1))
    v = 1 * 0.005 + 2 * 0.01 + 3 * 0.01
    pos = 1 * 0.005**2 / 2 + (0.005 * 0.01 + 2 * 0.01**2 / 2) + (0.025 * 0.01 + 3 * 0.01**2 / 2)
    assert x[1] == pytest.approx(v, rel=1e-9)
    assert x[0] == pytest.approx(pos, rel=1e-9)


def test_prediction_without_a_delay_or_a_history_is_the_measurement():
    meas = np.array([0.3, -0.2])
    none = DelayPredictor(_integrator(), delay_s=0.0, max_step_s=0.01)
    none.remember(0.0, np.array([5.0]))
    assert np.array_equal(none.predict(0.01, meas, np.zeros(1)), meas)
    fresh = DelayPredictor(_integrator(), delay_s=0.02, max_step_s=0.01)
    assert np.array_equal(fresh.predict(0.01, meas, np.zeros(1)), meas)


def test_prediction_through_a_lag_follows_the_filtered_commands():
    # a step of the command from 0 to 1 at t = 0 through a 40 ms lag: after 0.05 s the
    # actuator is at 1 - exp(-0.05 / 0.04), the velocity its integral
    tau, d = 0.04, 0.05
    pred = DelayPredictor(_integrator(), delay_s=d, max_step_s=0.001, lag_s=tau)
    pred.remember(-1.0, np.array([0.0]))  # the actuator sits at 0 before the step
    pred.remember(0.0, np.array([1.0]))
    x = pred.predict(d, np.zeros(2), np.zeros(1))
    a = 1 - math.exp(-d / tau)
    assert pred.actuators is not None
    assert pred.actuators[0] == pytest.approx(a, rel=1e-6)
    assert x[1] == pytest.approx(d - tau * a, rel=1e-6)
    # the same step without the lag would be a velocity of d
    assert x[1] < 0.5 * d


def test_prediction_learns_the_bias_of_a_model_that_is_off():
    # the true velocity derivative is u + 0.5, the model's u: measured 0.03 s late, the learned
    # bias closes the gap and the prediction meets the true state now
    d, dt, bias = 0.03, 0.01, 0.5
    pred = DelayPredictor(_integrator(), d, dt, bias_states=(1,), bias_tau_s=0.3)
    blind = DelayPredictor(_integrator(), d, dt)

    def truth(t: float) -> np.ndarray:  # u(t) = sin(t), applied at once: v = 1 - cos t + 0.5 t
        return np.array([t - math.sin(t) + 0.25 * t**2, 1 - math.cos(t) + bias * t])

    for k in range(400):
        t = k * dt
        meas = truth(max(0.0, t - d))
        x, x_blind = (q.predict(t, meas, np.zeros(1)) for q in (pred, blind))
        # the command over [t, t + dt), as a zero-order hold of sin at the interval's middle
        u = np.array([math.sin(t + dt / 2)])
        pred.remember(t, u)
        blind.remember(t, u)
    assert pred.bias[0] == pytest.approx(bias, rel=0.02)
    assert abs(x[1] - truth(t)[1]) < 0.1 * abs(x_blind[1] - truth(t)[1])


class _Recorder:
    name = "recorder"
    rate_hz = 100.0

    def __init__(self) -> None:
        self.inputs: list[np.ndarray] = []

    def reset(self) -> None:
        self.inputs = []

    def update(self, t: float, measurement: np.ndarray, command: np.ndarray) -> EstimateOutput:
        self.inputs.append(np.array(command, dtype=float))
        return EstimateOutput((), np.zeros(0))


def test_aligned_inputs_delay_the_applied_stream_by_the_measurement_age():
    rec = _Recorder()
    est = AlignedInputs(rec, delay_s=0.02, lag_s=0.0)
    for k in range(10):
        est.update(0.01 * k, np.zeros(12), np.array([float(k)] * 4))
    got = [u[0] for u in rec.inputs]
    # the input paired with the sample at t_k is the one applied 0.02 s before: k - 2
    assert got[4:] == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]


def test_aligned_inputs_filter_through_the_lag_and_pass_through_without_either():
    rec = _Recorder()
    est = AlignedInputs(rec, delay_s=0.0, lag_s=0.04)
    est.update(0.0, np.zeros(12), np.zeros(4))
    for k in range(1, 30):
        est.update(0.01 * k, np.zeros(12), np.ones(4))
    got = np.array([u[0] for u in rec.inputs])
    # the step reaches the estimator as a first-order rise, sampled mid-interval
    t_mid = 0.01 * np.arange(1, 30) - 0.005
    assert got[1:] == pytest.approx(1 - np.exp(-t_mid / 0.04), abs=1e-9)
    plain = _Recorder()
    same = AlignedInputs(plain, 0.0, 0.0)
    u = np.array([1.0, 2.0, 3.0, 0.1])
    same.update(0.0, np.zeros(12), u)
    assert plain.inputs[0] is not u and np.array_equal(plain.inputs[0], u)
    assert same.name == "recorder" and same.rate_hz == 100.0


def test_declared_delays_are_the_flown_worlds():
    flight = declared_delays(resolve_world(TALON, PlantProfile.FLIGHT))
    assert flight == LoopDelays(measurement_s=0.02, actuator_s=0.02, motor_lag_s=0.04)
    assert not declared_delays(resolve_world(TALON, PlantProfile.IDEAL)).any
    with pytest.raises(ConfigError, match="motor_lag_s"):
        LoopDelays(motor_lag_s=-0.01)


def test_recipe_declares_the_delays_to_both_loops():
    d = LoopDelays(measurement_s=0.02, actuator_s=0.02, motor_lag_s=0.04)
    built = build_cascade("cascade-nmhe", TALON, CascadeNmpcConfig().backend, delays=d)
    c = built.controller.config
    assert c.measurement_delay_s == 0.02 and c.motor_time_constant_s == 0.04
    # the actuator chain plus the label's own declared computation latency
    assert c.actuator_delay_s == pytest.approx(0.02 + built.compute_latency_s)
    assert isinstance(built.estimator, AlignedInputs)
    assert built.estimate_bounds and set(built.estimate_bounds) == {"KF", "Ktau"}
    plain = build_cascade("cascade-nmhe", TALON, CascadeNmpcConfig().backend)
    assert plain.controller.config.actuator_delay_s == 0.0
    assert not isinstance(plain.estimator, AlignedInputs)


def test_thrust_share_reference_follows_the_thrust_needed():
    ctrl = CascadeNmpc(TALON, CascadeNmpcConfig())
    assert ctrl.config.low_reference is LowReference.THRUST_SHARE
    mg = TALON.mass * GRAVITY
    half = ctrl.share_reference(mg)
    kf = TALON.KF
    thrust = kf * (half[0] ** 2 + half[1] ** 2 + half[2] ** 2 * math.cos(ctrl.trim.actuators[3]))
    assert thrust == pytest.approx(0.5 * mg, rel=1e-9)
    # the thesis's constant reference is this one within 1.1 % per rotor
    assert half == pytest.approx(np.array([595.0, 605.0, 544.0]), rel=0.011)
    # a vehicle 40 % lighter: the L-loop's reference carries half of what it needs, not more
    light = ctrl.share_reference(0.6 * mg)
    assert light == pytest.approx(half * math.sqrt(0.6), rel=1e-12)
    with pytest.raises(ConfigError, match="low_thrust_share"):
        CascadeNmpcConfig(low_thrust_share=1.0)
