"""Deadlines (#13.6): a solve over its time budget delivers the fallback command, and is counted."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import ConfigError
from aerolearn.experiments import metrics, solver_stats
from aerolearn.models import load_vehicle
from aerolearn.ocp import Backend, SolveStatus
from aerolearn.references import Circle, Hover
from aerolearn.sim.runner import simulate


def _hover_state() -> np.ndarray:
    x = np.zeros(12)
    x[2] = 1.0
    return x


def test_a_planted_tiny_budget_delivers_the_fallback_every_step():
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    free = PositionNmpc(PositionNmpcConfig())
    tight = PositionNmpc(PositionNmpcConfig(solve_budget_ms=1e-6))  # 1 ns: every solve overruns
    assert not tight.native_time_limit  # casadi-rti cannot be stopped: the overrun is measured
    x = _hover_state()
    x[0] = 0.3  # off the reference: the solution is not the hover command
    plan = free.step(0.0, x, ref, None)
    assert plan.info["overrun"] == 0.0 and plan.info["fallback"] == 0.0
    outs = [tight.step(0.02 * k, x, ref, None) for k in range(15)]
    for k, o in enumerate(outs):
        assert o.info["overrun"] == 1.0 and o.info["fallback"] == 1.0
        assert o.info["status"] == float(SolveStatus.SUCCESS)  # the solve itself was fine
        assert o.info["overruns"] == k + 1
        assert np.all(np.isfinite(o.command))
        assert np.all(o.command >= tight.lbu) and np.all(o.command <= tight.ubu)
        # no plan ever arrived in time: the fallback is the hover command
        assert o.command == pytest.approx(tight.hover_command(0.0))
    assert not np.allclose(plan.command, outs[0].command)


def test_an_overrun_after_a_good_plan_flies_the_shifted_plan():
    ref = Circle(radius=1.0, speed=0.5)
    c = PositionNmpc(PositionNmpcConfig(rate_hz=50.0))
    x = _hover_state()
    x[0] = 1.0
    good = c.step(0.0, x, ref, None)
    assert good.info["overrun"] == 0.0
    plan = c._plan.copy()
    # the next solve overruns: the plan's next sample (2 intervals later at 50 Hz, Ts = 10 ms)
    c.config = replace(c.config, solve_budget_ms=1e-6)
    late = c.step(0.02, x, ref, None)
    assert late.info["overrun"] == 1.0 and late.info["fallback"] == 1.0
    assert late.command == pytest.approx(plan[c.intervals_per_sample()])
    c.config = replace(c.config, solve_budget_ms=None)
    back = c.step(0.04, x, ref, None)
    assert back.info["overrun"] == 0.0 and back.info["fallback"] == 0.0


def test_overruns_are_counted_in_the_reliability_metrics_and_notes():
    v = load_vehicle("tricopter-3dp")
    ctrl = PositionNmpc(PositionNmpcConfig(mass=v.mass, solve_budget_ms=1e-6))
    log = simulate(v, ctrl, Hover(point=(0.0, 0.0, 1.0), duration=1.0), 1.0)
    rel = solver_stats.reliability(log)["solvers"]["controller"]
    assert rel["budget_overruns"] == len(log) == rel["fallbacks"]
    assert rel["budget_overruns_per_1000"] == pytest.approx(1000.0)
    assert np.all(np.isfinite(log.command))
    notes = solver_stats.reliability_notes("nmpc", solver_stats.reliability(log))
    assert any("overran its solve-time budget on" in n for n in notes)
    free = simulate(v, PositionNmpc(PositionNmpcConfig(mass=v.mass)), Hover((0, 0, 1), 1.0), 1.0)
    assert solver_stats.reliability(free)["solvers"]["controller"]["budget_overruns"] == 0


def test_a_flight_records_how_much_cpu_it_had_and_the_note_says_whose_overrun_it_was():
    v = load_vehicle("quad-micro")
    from aerolearn.control.pid import PidController

    log = simulate(v, PidController(vehicle=v), Hover(point=(0.0, 0.0, 1.0), duration=1.0), 1.0)
    m = log.meta["machine"]
    assert 0.0 < m["cpu_share"] <= 1.05 and m["cpus"] >= 1  # one thread: at most one CPU
    assert len(m["load_average"]) == 2
    loaded = {"machine": {"cpu_share": 0.42, "load_average": [5.1, 6.3], "cpus": 2}}
    note = solver_stats.machine_load_note("nmpc", loaded)
    assert "machine was loaded" in note and "42 %" in note and "6.3 on 2 CPUs" in note
    idle = {"machine": {"cpu_share": 0.97, "load_average": [0.4, 0.6], "cpus": 2}}
    assert "not the machine's load" in solver_stats.machine_load_note("nmpc", idle)
    assert solver_stats.machine_load_note("nmpc", {}) is None  # an old log: nothing to say


def test_the_report_says_whether_an_overrun_was_the_machines_load(tmp_path):
    from aerolearn.experiments.base import ExperimentResult
    from aerolearn.experiments.report import write_report

    v = load_vehicle("tricopter-3dp")
    ctrl = PositionNmpc(PositionNmpcConfig(mass=v.mass, solve_budget_ms=1e-6))
    log = simulate(v, ctrl, Hover(point=(0.0, 0.0, 1.0), duration=1.0), 1.0)
    log.meta["machine"] = {"cpu_share": 0.3, "load_average": [4.0, 4.5], "cpus": 2}
    log.meta["backend"] = ctrl.config.backend.value  # as a recipe's flight records it
    res = ExperimentResult(runs={"nmpc": metrics.summary(log).to_json()}, logs={"nmpc": log})
    write_report("deadline", "a planted overrun", {}, res, tmp_path, seed=0, quick=False)
    text = (tmp_path / "report.md").read_text()
    assert "overran its solve-time budget" in text
    assert "nmpc: the machine was loaded during this run (load average 4.5 on 2 CPUs)" in text
    # the solver figure is explained: this NMPC flew by real-time iteration
    assert "![solver](solver.png)" in text and "*solver.png*: the upper panel" in text
    assert "nmpc solved by real-time iteration" in text and log.meta["backend"] == "casadi-rti"


def test_ipopt_has_a_native_time_limit():
    c = PositionNmpc(PositionNmpcConfig(backend=Backend.IPOPT, N=10, solve_budget_ms=1e-3))
    assert c.native_time_limit
    x = _hover_state()
    x[0] = 0.5
    out = c.step(0.0, x, Hover(point=(0.0, 0.0, 1.0), duration=5.0), None)
    # stopped by max_wall_time at its first check: an unconverged iterate, not applied
    assert out.info["status"] == float(SolveStatus.MAX_ITER)
    assert out.info["overrun"] == 1.0 and np.all(np.isfinite(out.command))


def test_the_budget_is_validated():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="solve_budget_ms"):
            PositionNmpcConfig(solve_budget_ms=bad)


def test_the_recipes_pass_the_budget_on():
    from aerolearn.recipes import FlightSetting, LabelSettings, LearningOptions, build

    v = load_vehicle("tricopter-3dp")
    opts = LearningOptions(backend=Backend.CASADI_RTI, solve_budget_ms=7.5)
    built = build("nmpc", FlightSetting(v), LabelSettings(learning=opts))
    assert built.controller.config.solve_budget_ms == 7.5
    with pytest.raises(ConfigError, match=r"learning\.solve_budget_ms"):
        LearningOptions(solve_budget_ms=-1.0)


def test_the_cascade_delivers_its_fallback_on_an_overrun():
    import warnings

    from aerolearn.control.cascade import CascadeNmpc, CascadeNmpcConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        talon = load_vehicle("tricopter-talon")
    ctrl = CascadeNmpc(talon)
    ref = Hover(point=(0.0, 0.0, 1.0), duration=5.0)
    x = np.zeros(12)
    x[2], x[0] = 1.0, 0.2
    good = ctrl.step(0.0, x, ref, None)
    assert good.info["overrun"] == 0.0 and good.info["fallback"] == 0.0
    plan = ctrl._plan.copy()
    ctrl.config = replace(ctrl.config, solve_budget_ms=1e-6)
    late = ctrl.step(0.01, x, ref, None)
    assert late.info["overrun"] == 1.0 and late.info["fallback"] == 1.0
    assert late.info["overruns"] == 1.0 and late.info["status"] == float(SolveStatus.SUCCESS)
    assert late.command == pytest.approx(np.clip(plan[1], ctrl.lbu, ctrl.ubu))
    with pytest.raises(ConfigError, match="solve_budget_ms"):
        CascadeNmpcConfig(solve_budget_ms=0.0)
