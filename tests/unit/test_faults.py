"""Each fault injector does what it says (aerolearn.sim.faults)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerolearn.errors import ConfigError
from aerolearn.interfaces import CommandKind, ControlOutput, EstimateOutput
from aerolearn.models import load_vehicle
from aerolearn.references import Circle
from aerolearn.sim.disturbances import Effect
from aerolearn.sim.faults import (
    Fault,
    FaultKind,
    FaultyController,
    FaultyEstimator,
    ForcePulse,
    JumpedReference,
    LinearDrag,
    MassStep,
    MeasurementFault,
    applies,
    inject,
    plant_vehicle,
    solvers_of,
)
from aerolearn.sim.runner import simulate
from aerolearn.sim.settings import RunnerConfig

DT = 0.02


class Recorder:
    """A controller that records what it is given and commands a fixed thrust."""

    name = "recorder"
    rate_hz = 50.0

    def __init__(self, thrust: float = 14.0, command: np.ndarray | None = None):
        self.seen: list[np.ndarray] = []
        self.thrust = thrust
        self.command = command

    def reset(self) -> None:
        self.seen = []

    def step(self, t, measurement, reference, estimate) -> ControlOutput:
        self.seen.append(np.array(measurement, dtype=float))
        cmd = self.command if self.command is not None else np.array([0, 0, 0, self.thrust])
        return ControlOutput(np.array(cmd, dtype=float), CommandKind.ATTITUDE_THRUST, {"x": 1.0})


def _drive(fault: Fault, n: int = 100, thrust: float = 14.0):
    """Feed measurements ``x_k = k`` (every channel) at DT through a wrapped recorder."""
    rec = Recorder(thrust)
    ctl = FaultyController(rec, fault, hover_thrust=10.0, hover_omega=500.0, sigma=[0.1] * 12)
    ctl.reset()
    outs = [ctl.step(k * DT, np.full(12, float(k)), None, None) for k in range(n)]
    return np.array(rec.seen), outs, np.arange(n) * DT


def test_nan_and_inf_measurements_reach_the_controller_inside_the_window_only():
    f = Fault(
        FaultKind.NAN_MEASUREMENT,
        onset_s=0.5,
        duration_s=0.5,
        magnitude=math.nan,
        channels=(0, 1, 2),
    )
    seen, outs, t = _drive(f)
    inside = (t >= 0.5) & (t < 1.0)
    assert np.all(np.isnan(seen[inside][:, 0:3]))
    assert np.all(np.isfinite(seen[inside][:, 3:]))
    assert np.all(np.isfinite(seen[~inside]))
    assert [o.info["fault_active"] for o in outs] == [float(v) for v in inside]
    g = Fault(FaultKind.NAN_MEASUREMENT, onset_s=0.5, duration_s=0.5, magnitude=math.inf, sign=-1.0)
    seen, _, t = _drive(g)
    assert np.all(seen[(t >= 0.5) & (t < 1.0)] == -np.inf)


def test_frozen_sensor_repeats_the_value_at_the_onset():
    f = Fault(FaultKind.FROZEN_SENSOR, onset_s=0.4, duration_s=0.6, channels=(3, 4, 5))
    seen, _, t = _drive(f)
    inside = (t >= 0.4) & (t < 1.0)
    k_last = int(np.flatnonzero(inside)[0]) - 1  # the last sample before the onset
    assert np.all(seen[inside][:, 3:6] == float(k_last))
    assert np.array_equal(seen[inside][:, 0], np.flatnonzero(inside).astype(float))
    after = np.flatnonzero(t >= 1.0)
    assert np.array_equal(seen[after][:, 3], after.astype(float))  # released afterwards


def test_dropped_measurements_deliver_the_previous_one():
    f = Fault(FaultKind.DROPPED_MEASUREMENT, onset_s=0.5, duration_s=0.5, rate=1.0)
    seen, _, t = _drive(f)
    inside = np.flatnonzero((t >= 0.5) & (t < 1.0))
    assert np.all(seen[inside] == seen[inside[0] - 1])
    half = Fault(FaultKind.DROPPED_MEASUREMENT, onset_s=0.0, duration_s=2.0, rate=0.5, seed=3)
    seen, _, _ = _drive(half)
    repeats = np.mean(np.all(np.diff(seen, axis=0) == 0, axis=1))
    assert 0.3 < repeats < 0.7


def test_late_measurements_are_delayed_by_the_magnitude():
    f = Fault(FaultKind.LATE_MEASUREMENT, onset_s=0.5, duration_s=1.0, magnitude=0.1)
    seen, _, t = _drive(f)
    inside = np.flatnonzero((t >= 0.5) & (t < 1.5))
    lag = round(0.1 / DT)
    assert np.array_equal(seen[inside][:, 0], (inside - lag).astype(float))
    assert seen[inside[0] - 1, 0] == inside[0] - 1  # on time before the onset


def test_outliers_are_ten_sigma_of_random_sign():
    f = Fault(
        FaultKind.OUTLIER, onset_s=0.0, duration_s=10.0, magnitude=10.0, rate=1.0, channels=(0, 6)
    )
    seen, _, _ = _drive(f, n=50)
    d = seen - np.arange(50)[:, None]
    assert np.allclose(np.abs(d[:, [0, 6]]), 1.0)  # 10 x sigma 0.1
    assert np.all(d[:, [1, 2, 3]] == 0)
    assert np.any(d[:, 0] > 0) and np.any(d[:, 0] < 0)
    # sigma 0 in the flight's noise: the documented floor
    mf = MeasurementFault(f, sigma=[0.0] * 12)
    assert abs(abs(mf(0.1, np.zeros(12))[0]) - 10 * 0.01) < 1e-12


def test_each_consumer_has_its_own_stream_and_reset_repeats_it():
    f = Fault(FaultKind.OUTLIER, onset_s=0.0, magnitude=10.0, rate=0.5, seed=7)
    a = MeasurementFault(f, [0.1] * 12, stream=0)
    draws = [a(k * DT, np.zeros(12)).copy() for k in range(20)]
    a.reset()
    again = [a(k * DT, np.zeros(12)).copy() for k in range(20)]
    assert np.array_equal(np.array(draws), np.array(again))


def test_actuator_saturation_caps_the_thrust_and_counts_raw_non_finite_commands():
    f = Fault(FaultKind.ACTUATOR_SATURATION, onset_s=0.5, duration_s=0.5, magnitude=0.9)
    _, outs, t = _drive(f, thrust=14.0)
    fz = np.array([o.command[3] for o in outs])
    inside = (t >= 0.5) & (t < 1.0)
    assert np.allclose(fz[inside], 9.0) and np.allclose(fz[~inside], 14.0)
    bad = FaultyController(Recorder(command=np.array([0, 0, np.nan, 1.0])), f, 10.0, 500.0)
    assert bad.step(0.0, np.zeros(12), None, None).info["raw_nonfinite"] == 1.0


class FakeSolver:
    def __init__(self):
        self.failures = 0

    def inject_failure(self, n: int = 1) -> None:
        self.failures += n


class Holder:
    name, rate_hz = "holder", 50.0

    def __init__(self):
        self.inner = type("Inner", (), {})()
        self.inner.solver = FakeSolver()

    def reset(self):
        pass

    def step(self, t, m, r, e):
        return ControlOutput(np.zeros(4), CommandKind.ATTITUDE_THRUST, {})

    def update(self, t, m, c):
        return EstimateOutput(np.zeros(1), ("m",), {})


def test_solver_failures_are_injected_into_every_solver_inside_the_window():
    h = Holder()
    assert solvers_of(h) == [h.inner.solver]
    assert applies(FaultKind.SOLVER_FAILURE, h) and not applies(
        FaultKind.SOLVER_FAILURE, Recorder()
    )
    f = Fault(FaultKind.SOLVER_FAILURE, onset_s=0.5, duration_s=0.5, rate=1.0)
    ctl = FaultyController(h, f, 10.0, 500.0)
    for k in range(100):
        ctl.step(k * DT, np.zeros(12), None, None)
    assert h.inner.solver.failures == 25  # 0.5 s at 50 Hz
    est_h = Holder()
    est = FaultyEstimator(est_h, f)
    for k in range(100):
        est.update(k * DT, np.zeros(12), np.zeros(4))
    assert est_h.inner.solver.failures == 25


def test_solver_failure_drives_the_nmpc_into_its_fallback():
    from aerolearn.recipes import FlightSetting, build

    vehicle = load_vehicle("tricopter-3dp")
    built = build("nmpc", FlightSetting(vehicle))
    f = Fault(FaultKind.SOLVER_FAILURE, onset_s=0.09, duration_s=0.2, rate=1.0)
    ctl = FaultyController(built.controller, f, vehicle.hover_thrust, vehicle.hover_omega())
    ctl.reset()
    ref = Circle(radius=1.0, speed=0.5, z=1.0)
    x = np.zeros(12)
    x[0:3] = ref.evaluate(0.0).pos[0]
    fb = [ctl.step(k * DT, x, ref, None).info["fallback"] for k in range(20)]
    assert fb[:5] == [0.0] * 5 and all(v == 1.0 for v in fb[5:15]) and fb[15:] == [0.0] * 5


def test_plant_side_faults():
    m = MassStep(t_on=1.0, t_off=2.0, factor=1.4)
    e = Effect(1.5, 1e-5, 1e-7)
    m.apply(0.9, np.zeros(12), e)
    assert e.mass == 1.5
    m.apply(1.0, np.zeros(12), e)
    assert e.mass == pytest.approx(2.1)
    w = ForcePulse((3.0, -4.0, 0.0), 1.0, 2.0)
    e = Effect(1.5, 1e-5, 1e-7)
    w.apply(0.5, np.zeros(12), e)
    assert np.all(e.force == 0)
    w.apply(1.5, np.zeros(12), e)
    assert np.allclose(e.force, [3.0, -4.0, 0.0])
    x = np.zeros(12)
    x[3:6] = (1.0, -2.0, 0.5)  # body velocity, level attitude: world velocity
    e = Effect(1.5, 1e-5, 1e-7)
    LinearDrag(0.8).apply(0.0, x, e)
    assert np.allclose(e.force, [-0.8, 1.6, -0.4])


def test_mass_change_reaches_the_plant_at_its_onset():
    from aerolearn.control.pid import PidConfig, PidController

    vehicle = load_vehicle("tricopter-3dp")
    ref = Circle(radius=1.0, speed=0.5, z=1.0)
    f = Fault(FaultKind.MASS_CHANGE, onset_s=1.0, magnitude=0.4, sign=-1.0)
    ff = inject(f, vehicle, PidController(PidConfig(mass=vehicle.mass)), None, ref, (), 2.0)
    log = simulate(ff.plant, ff.controller, ff.reference, 2.0, disturbances=ff.disturbances)
    m = log.truth_of("m")
    assert np.allclose(m[log.t < 0.99], vehicle.mass)
    assert np.allclose(m[log.t >= 1.01], 0.6 * vehicle.mass)
    assert np.all(log.ctrl["fault_active"][log.t >= 1.01] == 1.0)


def test_reference_jump_moves_the_position_only_inside_the_window():
    ref = Circle(radius=1.0, speed=0.5, z=1.0)
    f = Fault(FaultKind.REFERENCE_JUMP, onset_s=2.0, magnitude=5.0, azimuth_rad=math.pi / 2)
    j = JumpedReference(ref, f)
    assert j.duration == ref.duration
    before, after = j.evaluate(1.9), j.evaluate(2.0)
    assert np.allclose(before.pos, ref.evaluate(1.9).pos)
    assert np.allclose(after.pos - ref.evaluate(2.0).pos, [[0.0, 5.0, 0.0]])
    assert np.allclose(after.vel, ref.evaluate(2.0).vel)
    w = j.window(1.9, 0.05, 4)
    assert np.allclose(w.pos[:, 1] - ref.window(1.9, 0.05, 4).pos[:, 1], [0, 0, 5, 5])


def test_inertia_mismatch_scales_the_plant_and_keeps_the_low_level_torque_scale_nominal():
    from aerolearn.experiments.faults.flights import runner_for

    v = load_vehicle("tricopter-3dp")
    f = Fault(FaultKind.INERTIA_MISMATCH, magnitude=0.2, sign=-1.0)
    p = plant_vehicle(v, f)
    assert np.allclose(p.inertia, 0.8 * v.inertia) and p.mass == v.mass
    assert f.active(0.0) and f.active(1e3)
    base = RunnerConfig()
    cfg = runner_for(f, base, 10.0)
    ra0, ra = base.plant.low_level.rate_authority, cfg.plant.low_level.rate_authority
    assert np.allclose(p.inertia.diagonal() * ra, v.inertia.diagonal() * ra0)
    jump = runner_for(Fault(FaultKind.REFERENCE_JUMP, onset_s=1.0, magnitude=5.0), base, 10.0)
    assert jump.diverged_peak_m == base.diverged_peak_m + 5.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": FaultKind.NAN_MEASUREMENT, "magnitude": 1.0}, "fault.magnitude"),
        ({"kind": FaultKind.OUTLIER, "rate": 1.5}, "fault.rate"),
        ({"kind": FaultKind.MASS_CHANGE, "magnitude": 1.2}, "fault.magnitude"),
        ({"kind": FaultKind.FROZEN_SENSOR, "channels": (12,)}, "fault.channels"),
        ({"kind": FaultKind.NONE, "sign": 0.5}, "fault.sign"),
        ({"kind": FaultKind.NONE, "duration_s": 0.0}, "fault.duration_s"),
    ],
)
def test_invalid_faults_are_rejected_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        Fault(**kwargs)


def test_pid_keeps_the_vertical_force_when_its_tilt_saturates():
    """Regression (found by faults/campaign): at a clipped tilt the PID commanded the magnitude of
    the unclipped thrust vector, so a 5 m reference step flew it away upwards."""
    from aerolearn.control.pid import PidConfig, PidController
    from aerolearn.experiments.faults.flights import FaultJob, fly_faulted
    from aerolearn.models import GRAVITY

    v = load_vehicle("tricopter-3dp")
    pid = PidController(PidConfig(mass=v.mass))
    ref = JumpedReference(
        Circle(radius=1.0, speed=0.5, z=1.5),
        Fault(FaultKind.REFERENCE_JUMP, magnitude=5.0, azimuth_rad=math.pi / 4),
    )
    x = np.zeros(12)
    x[0:3] = Circle(radius=1.0, speed=0.5, z=1.5).evaluate(0.0).pos[0]
    phi, theta, _, fz = pid.step(0.0, x, ref, None).command
    tilt = math.radians(pid.cfg.max_tilt_deg)
    assert max(abs(phi), abs(theta)) == pytest.approx(tilt)  # the horizontal demand saturates
    assert fz * math.cos(phi) * math.cos(theta) == pytest.approx(v.mass * GRAVITY, rel=0.05)
    job = FaultJob(
        "pid",
        Fault(FaultKind.REFERENCE_JUMP, onset_s=3.0, magnitude=5.0, azimuth_rad=2.29),
        seed=1,
        scenario="circle",
        flight_time=10.0,
    )
    r = fly_faulted(job)
    assert r["status"] == "ok" and r["excursion_m"] < 5.5
