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
from aerolearn.errors import ConfigError
from aerolearn.experiments.base import ExperimentResult, RunContext
from aerolearn.experiments.faults import campaign, config, flights, tables
from aerolearn.experiments.flight import fly_built
from aerolearn.experiments.report import _run_notes
from aerolearn.models import GRAVITY, load_vehicle
from aerolearn.ocp import Backend
from aerolearn.recipes import CASCADE_LABELS, FlightSetting, LabelSettings, LearningOptions, build
from aerolearn.references import Hover
from aerolearn.sim.faults import Fault, FaultKind, inject
from aerolearn.sim.runner import ThrustBoundWarning, simulate

RTI = LabelSettings(learning=LearningOptions(backend=Backend.CASADI_RTI))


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


def _fly(job: flights.FaultJob, unwrap: bool = False):
    """Fly ``job`` like :func:`fly_faulted`; ``unwrap``: without the frozen-measurement hold."""
    vehicle, built, ref, _scen, duration, dist, runner, extra = flights._build(job)
    plant = extra.pop("plant")
    ctrl = built.controller.inner if unwrap else built.controller
    ff = inject(
        job.fault, vehicle, ctrl, built.estimator, ref, dist, duration, runner.sensors.noise_std
    )
    return fly_built(
        replace(built, controller=ff.controller, estimator=ff.estimator),
        ff.plant,
        ff.reference,
        duration,
        ff.disturbances,
        job.seed,
        label=job.label,
        config=flights.runner_for(job.fault, runner, duration),
        meta={"plant": plant},
        **extra,
    )


def test_a_frozen_position_is_held_through_and_counted():
    fault = Fault(FaultKind.FROZEN_SENSOR, onset_s=7.5, duration_s=4.2, channels=(0, 1, 2), seed=3)
    job = flights.FaultJob("pid", fault, seed=11, scenario="circle", flight_time=20.0, settle_s=4.0)
    held = _fly(job)
    assert held.meta["exit_status"] == "ok"
    assert flights.frozen_detections(held) == {"controller": 1}
    t = np.asarray(held.t)
    on = np.asarray(held.ctrl["frozen"]) > 0.5
    assert 7.5 < t[on][0] < 7.5 + 0.3 and t[on][-1] < 7.5 + 4.2 + 0.05
    # without the hold the PID flies on the stuck position and is lost
    bare = _fly(job, unwrap=True)
    assert bare.meta["exit_status"] != "ok"
    r = flights.run_summary(held, 4.0, 7.5)
    agg = tables.aggregate([{**r, "wall_s": 1.0}])
    assert agg["runs_with_frozen_detection"] == 1 and agg["frozen_detections"] == {"controller": 1}


def test_the_nmpc_nmhe_survives_a_vehicle_40_percent_lighter():
    fault = Fault(FaultKind.MASS_CHANGE, onset_s=6.0, magnitude=0.4, sign=-1.0, seed=5)
    job = flights.FaultJob(
        "nmpc-nmhe", fault, seed=7, scenario="circle", flight_time=14.0, settle_s=4.0
    )
    log = _fly(job)
    assert log.meta["exit_status"] == "ok"
    thrust = np.asarray(log.command)[:, 3]
    t = np.asarray(log.t)
    light_hover = 0.6 * load_vehicle("tricopter-3dp").hover_thrust
    late = t > 8.0
    # it commands less than the old lower bound: the lighter vehicle's hover thrust
    assert np.median(thrust[late]) == pytest.approx(light_hover, rel=0.1)
    assert np.median(thrust[late]) < 0.5 * 1.9 * GRAVITY
    assert math.isfinite(flights.excursion_m(log, 4.0)) and flights.excursion_m(log, 4.0) < 1.0


def test_the_nmpc_predicts_a_declared_delay_forward_with_its_model():
    from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
    from aerolearn.models import rk4, translational_ode

    with pytest.raises(ConfigError, match="delay_s"):
        PositionNmpcConfig(delay_s=-0.1)
    nmpc = PositionNmpc(PositionNmpcConfig(delay_s=0.1, rate_hz=50.0))
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    x12 = np.zeros(12)
    x12[2], x12[3] = 1.0, 0.5
    outs = [nmpc.step(k / 50.0, x12, ref, None) for k in range(10)]
    # the same measurement predicted over the last 0.1 s: the model with the commands sent then
    step = rk4(translational_ode(), 0.02, 2)
    x = np.r_[x12[0:3], x12[3:6]]
    for o in outs[-5:]:
        x = np.asarray(step(x, o.command, nmpc.params)).ravel()
    got = nmpc.predict_delay(10 / 50.0, np.r_[x12[0:3], x12[3:6]])
    assert got == pytest.approx(x, abs=1e-6)
    assert got[0] == pytest.approx(0.05, abs=0.01)  # 0.5 m/s over 0.1 s
    undeclared = PositionNmpc(PositionNmpcConfig(rate_hz=50.0))
    assert undeclared.predict_delay(0.2, x) is x


def test_a_declared_delay_keeps_the_nmpc_nmhe_flying_where_the_undeclared_one_is_lost():
    fault = Fault(FaultKind.LATE_MEASUREMENT, magnitude=0.3, seed=2)
    common = dict(seed=5, scenario="circle", flight_time=10.0, settle_s=4.0)
    declared = _fly(flights.FaultJob("nmpc-nmhe", fault, declared_delay_s=0.3, **common))
    undeclared = _fly(flights.FaultJob("nmpc-nmhe", fault, **common))
    assert declared.meta["exit_status"] == "ok"
    assert undeclared.meta["exit_status"] != "ok"
    rows = campaign.FaultCampaign().jobs(config.FaultCampaignConfig(runs=1), RunContext(seed=0))
    late = [j for j in rows if j.row_name.startswith("late-0.3s")]
    assert [(j.row_name, j.declared_delay_s) for j in late] == [
        ("late-0.3s", 0.0),
        ("late-0.3s-declared", 0.3),
    ]


def test_every_label_flies_the_campaigns_tilt_limit_and_a_wind_beyond_it_is_said():
    v = load_vehicle("tricopter-3dp")
    own = build("gp-nmpc", FlightSetting(v), RTI).command_bounds[1][0]
    same = build("gp-nmpc", FlightSetting(v), replace(RTI, tilt_max_deg=20.0))
    assert math.degrees(own) == pytest.approx(40.0)  # (5.21)
    assert math.degrees(same.command_bounds[1][0]) == pytest.approx(20.0)
    with pytest.raises(ConfigError, match="tilt_max_deg"):
        LabelSettings(tilt_max_deg=95.0)
    jobs = campaign.FaultCampaign().jobs(config.FaultCampaignConfig(runs=1), RunContext(seed=0))
    assert {j.tilt_max_deg for j in jobs if j.label not in CASCADE_LABELS} == {20.0}
    ref = Hover(point=(0.0, 0.0, 1.0), duration=10.0)
    wind = Fault(FaultKind.WIND_BEYOND_BOUNDS, onset_s=2.0, duration_s=3.0, magnitude=6.0)
    a = flights.wind_authority(wind, v.mass, ref, 10.0, 20.0)
    assert a["authority_n"] == pytest.approx(v.mass * GRAVITY * math.tan(math.radians(20.0)))
    assert a["required_horizontal_force_n"] == pytest.approx(6.0)
    assert a["beyond_authority"]  # 6 N > 5.15 N
    assert not flights.wind_authority(wind, v.mass, ref, 10.0, 40.0)["beyond_authority"]
    runs = [
        {
            **r,
            "status": s,
            "excursion_m": 1.0,
            "steps": 10,
            "fallbacks": 0,
            "estimator_fallbacks": 0,
            "non_finite_commands": 0,
            "command_bound_violations": 0,
            "estimate_at_bound_fraction": None,
            "command_at_bound_fraction": {},
            "wall_s": 1.0,
        }
        for r, s in ((a, "fly-away"), ({**a, "beyond_authority": False}, "ok"))
    ]
    agg = tables.aggregate(runs)
    assert (
        agg["beyond_authority"],
        agg["beyond_authority_lost"],
        agg["within_authority_lost"],
    ) == (
        1,
        1,
        0,
    )
    notes = tables._notes({"wind-beyond-bounds": {"pid": agg}}, config.FaultCampaignConfig())
    assert any(
        "1 of 2 runs needed a horizontal force above m g tan(20 deg) = 5.15 N" in n for n in notes
    )


def test_the_shipped_labels_refuse_the_talon_with_the_reason():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Talon's inertia warning
        talon = load_vehicle("tricopter-talon")
    for label in ("nmpc-nmhe", "pid"):
        with pytest.raises(ConfigError, match=r"cannot fly tricopter-talon: .*1\.36 x Ixx"):
            build(label, FlightSetting(talon), RTI)
    assert recipes.attitude_loop_problem(load_vehicle("tricopter-3dp")) is None
    # the reason is the product of inertia: without it the PID holds the Talon's hover
    level = replace(talon, Ixz=0.0)
    assert recipes.attitude_loop_problem(level) is None
    ctrl = PidController(PidConfig(mass=talon.mass))
    from aerolearn.sim.runner import initial_state

    ref = Hover(point=(0.0, 0.0, 1.0), duration=6.0)
    ok = simulate(level, ctrl, ref, 6.0, x0=initial_state((0.0, 0.0, 1.0)))
    lost = simulate(talon, ctrl, ref, 6.0, x0=initial_state((0.0, 0.0, 1.0)))
    assert ok.meta["exit_status"] == "ok" and lost.meta["exit_status"] == "fly-away"


def test_the_report_carries_the_campaigns_survival_table(tmp_path):
    from aerolearn.experiments.report import write_report

    table = {
        "frozen-sensor": {
            "pid": {"runs": 10, "survived": 10},
            "gp-nmpc": {"runs": 5, "survived": 4},
        },
        "mass-change": {"pid": {"runs": 10, "survived": 8}},
    }
    lines = tables.survival_table(table, ["pid", "gp-nmpc"])
    assert lines[2] == "| frozen-sensor | 10/10 | **4/5** |"
    assert lines[3] == "| mass-change | **8/10** | – |"
    result = ExperimentResult(runs={}, extra={"survival_table": lines})
    cfg = config.FaultCampaignConfig(runs=1)
    write_report("faults/campaign", "campaign", cfg, result, tmp_path, seed=0, quick=False)
    text = (tmp_path / "report.md").read_text()
    assert "## Survival (runs ok of N; bold: below 9 of 10)" in text
    assert "| mass-change | **8/10** | – |" in text
