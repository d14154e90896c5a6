"""Faults an autopilot survives (#23.4): thrust bounds from the flown vehicle, the rotors' limit
warned about, frozen measurements held through, the campaign's detections counted."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from aerolearn import recipes
from aerolearn.control.pid import PidConfig, PidController
from aerolearn.experiments import faults as fc
from aerolearn.experiments.base import ExperimentResult
from aerolearn.experiments.flight import fly_built
from aerolearn.experiments.report import _run_notes
from aerolearn.models import GRAVITY, load_vehicle
from aerolearn.recipes import FlightSetting, LabelSettings, LearningOptions, build
from aerolearn.references import Hover
from aerolearn.sim.faults import Fault, FaultKind, inject
from aerolearn.sim.runner import ThrustBoundWarning, simulate

RTI = LabelSettings(learning=LearningOptions(backend=recipes.Backend.CASADI_RTI))


def test_nmpc_thrust_bounds_come_from_the_flown_vehicle():
    v = load_vehicle("tricopter-3dp")
    ctrl = build("nmpc-nmhe", FlightSetting(v), RTI).controller
    # (3.6)'s 0.5 * 1.9 kg * g (9.3 N) was above the hover thrust of the vehicle 40 % lighter
    assert 0.6 * v.hover_thrust < 0.5 * 1.9 * GRAVITY
    assert ctrl.lbu[3] == pytest.approx(0.5 * v.mass * GRAVITY)
    assert ctrl.lbu[3] < 0.6 * v.hover_thrust
    assert ctrl.ubu[3] == pytest.approx(1.7 * 1.9 * GRAVITY) and ctrl.ubu[3] <= v.max_thrust
    # the lightest mass of the scenario (after its payload drops) sets the lower bound
    light = build("nmpc", FlightSetting(v, (1.0, v.mass)), RTI).controller
    assert light.lbu[3] == pytest.approx(0.5 * 1.0 * GRAVITY)


def test_a_bound_beyond_the_rotors_is_capped_warned_and_noted():
    v = load_vehicle("tricopter-3dp")
    weak = replace(v, omega_max=v.omega_max * 0.75)  # 26.8 N of rotor thrust < 1.7 * 1.9 kg * g
    with pytest.warns(
        ThrustBoundWarning, match=r"configured bound 31\.7 N exceeds the rotors' 26\.8 N"
    ):
        built = build("nmpc", FlightSetting(weak), RTI)
    assert built.controller.ubu[3] == pytest.approx(weak.max_thrust)
    assert any("exceeds the rotors'" in n for n in built.notes)


def test_the_runner_warns_and_the_report_notes_a_bound_beyond_the_rotors():
    v = load_vehicle("quad-micro")  # 59.5 N of rotor thrust
    pid = PidController(PidConfig(mass=v.mass, thrust_max_g=8.0))  # 69.8 N
    ref = Hover(point=(0.0, 0.0, 1.0), duration=0.3)
    with pytest.warns(ThrustBoundWarning, match=r"69\.8 N exceeds the rotors' 59\.5 N"):
        log = simulate(v, pid, ref, 0.3)
    assert len(log.meta["command_bound_problems"]) == 1
    notes = _run_notes(ExperimentResult(runs={}, logs={"pid": log}), {}, quick=False)
    assert any("pid: the configured bound 69.8 N exceeds the rotors' 59.5 N" in n for n in notes)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ThrustBoundWarning)  # within the rotors: no warning
        ok = simulate(v, PidController(PidConfig(mass=v.mass)), ref, 0.3)
    assert ok.meta["command_bound_problems"] == []


def _fly(job: fc.FaultJob, unwrap: bool = False):
    """Fly ``job`` like :func:`fly_faulted`; ``unwrap``: without the frozen-measurement hold."""
    vehicle, built, ref, scen, duration, dist, runner, extra = fc._build(job)
    ctrl = built.controller.inner if unwrap else built.controller
    ff = inject(
        job.fault, vehicle, ctrl, built.estimator, ref, dist, duration, scen.flight.noise_std
    )
    return fly_built(
        replace(built, controller=ff.controller, estimator=ff.estimator),
        ff.plant,
        ff.reference,
        duration,
        ff.disturbances,
        job.seed,
        label=job.label,
        config=fc.runner_for(job.fault, runner, duration),
        **extra,
    )


def test_a_frozen_position_is_held_through_and_counted():
    fault = Fault(FaultKind.FROZEN_SENSOR, onset_s=7.5, duration_s=4.2, channels=(0, 1, 2), seed=3)
    job = fc.FaultJob("pid", fault, seed=11, scenario="circle", flight_time=20.0, settle_s=4.0)
    held = _fly(job)
    assert held.meta["exit_status"] == "ok"
    assert fc.frozen_detections(held) == {"controller": 1}
    t = np.asarray(held.t)
    on = np.asarray(held.ctrl["frozen"]) > 0.5
    assert 7.5 < t[on][0] < 7.5 + 0.3 and t[on][-1] < 7.5 + 4.2 + 0.05
    # without the hold the PID flies on the stuck position and is lost
    bare = _fly(job, unwrap=True)
    assert bare.meta["exit_status"] != "ok"
    r = fc.run_summary(held, 4.0, 7.5)
    agg = fc.aggregate([{**r, "wall_s": 1.0}])
    assert agg["runs_with_frozen_detection"] == 1 and agg["frozen_detections"] == {"controller": 1}


def test_the_nmpc_nmhe_survives_a_vehicle_40_percent_lighter():
    fault = Fault(FaultKind.MASS_CHANGE, onset_s=6.0, magnitude=0.4, sign=-1.0, seed=5)
    job = fc.FaultJob("nmpc-nmhe", fault, seed=7, scenario="circle", flight_time=14.0, settle_s=4.0)
    log = _fly(job)
    assert log.meta["exit_status"] == "ok"
    thrust = np.asarray(log.command)[:, 3]
    t = np.asarray(log.t)
    light_hover = 0.6 * load_vehicle("tricopter-3dp").hover_thrust
    late = t > 8.0
    # it commands less than the old lower bound: the lighter vehicle's hover thrust
    assert np.median(thrust[late]) == pytest.approx(light_hover, rel=0.1)
    assert np.median(thrust[late]) < 0.5 * 1.9 * GRAVITY
    assert math.isfinite(fc.excursion_m(log, 4.0)) and fc.excursion_m(log, 4.0) < 1.0
