"""Saturation and fallbacks in every report: planted in a log, they must show in the notes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aerolearn.experiments import aggregation, metrics, solver_stats
from aerolearn.experiments.base import ExperimentResult, ThesisRow
from aerolearn.experiments.report import write_report
from aerolearn.log import TRUTH_NAMES, Log
from aerolearn.references import Circle


def planted_log(at_bound: float, fallbacks: int = 0, slow_steps: int = 0) -> Log:
    """A 300-row log whose mass estimate sits on its upper bound for ``at_bound`` of the rows."""
    ref = Circle(radius=1.5, speed=1.0)
    t = np.arange(0.0, 6.0, 0.02)
    n = len(t)
    s = ref.evaluate(t)
    state = np.zeros((n, 12))
    state[:, :3] = s.pos + 0.02
    m = np.full(n, 1.4)
    m[: round(at_bound * n)] = 2.0  # the bound
    fb = np.zeros(n)
    fb[:fallbacks] = 1.0
    st = np.full(n, 1.0)
    st[:slow_steps] = 25.0  # ms, above the 20 ms period
    return Log(
        t=t,
        state=state,
        meas=state.copy(),
        ref_pos=s.pos,
        ref_vel=s.vel,
        ref_yaw=s.yaw,
        command=np.tile([0.0, 0.0, 0.0, 14.0], (n, 1)),
        actuators=np.zeros((n, 4)),
        truth=np.tile([1.4, 0, 0, 0, 1, 1], (n, 1)),
        estimate=m[:, None],
        ctrl={"status": np.zeros(n), "fallback": fb, "solve_time_ms": st, "kkt": np.ones(n)},
        est={"status": np.zeros(n), "solve_time_ms": np.full(n, 2.0)},
        meta={
            "truth_names": list(TRUTH_NAMES),
            "estimate_names": ["m"],
            "estimate_bounds": {"m": [0.8, 2.0]},
            "controller_rate_hz": 50.0,
            "estimator_rate_hz": 30.0,
            "exit_status": "ok",
        },
    )


def _report(tmp_path, logs, quick=False, thesis=()):
    runs = {k: metrics.summary(v).to_json() for k, v in logs.items()}
    res = ExperimentResult(runs=runs, logs=logs, thesis=list(thesis), notes=["own note"])
    write_report("test/x", "planted", {}, res, tmp_path, seed=0, quick=quick)
    return (tmp_path / "report.md").read_text(), json.loads((tmp_path / "metrics.json").read_text())


def test_planted_saturation_is_warned_and_counted(tmp_path):
    text, doc = _report(tmp_path, {"nmpc-nmhe": planted_log(0.4), "clean": planted_log(0.0)})
    frac = doc["runs"]["nmpc-nmhe"]["reliability"]["at_bound_fraction"]["m"]
    assert frac == pytest.approx(0.4, abs=1 / 300)
    assert doc["reliability"]["clean"]["at_bound_fraction"]["m"] == 0.0
    assert "nmpc-nmhe: the estimate of m sat at a bound for 40.0 % of the flight" in text
    assert "clean: the estimate" not in text
    assert "own note" in text and any("40.0 %" in n for n in doc["notes"])


def test_below_threshold_is_not_warned_but_still_shown(tmp_path):
    text, _ = _report(tmp_path, {"a": planted_log(0.04)})
    assert "sat at a bound" not in text
    assert "| a | m | 4.0 % |" in text


def test_fallbacks_failures_and_overruns_per_1000_steps(tmp_path):
    log = planted_log(0.0, fallbacks=3, slow_steps=6)
    log.ctrl["status"][:2] = 3.0  # NaN detected
    log.ctrl["status"][2] = 1.0  # iteration limit: applied, not a failure
    rel = solver_stats.reliability(log)["solvers"]
    c = rel["controller"]
    assert c["steps"] == 300 and c["fallbacks"] == 3 and c["failures"] == 2
    assert c["fallbacks_per_1000"] == pytest.approx(10.0)
    assert c["period_ms"] == pytest.approx(20.0) and c["solve_time_overruns"] == 6
    assert c["solve_time_p99_ms"] == pytest.approx(25.0)
    assert rel["estimator"]["period_ms"] == pytest.approx(1000 / 30)
    text, doc = _report(tmp_path, {"nmpc": log})
    assert "nmpc: the controller fell back 3 times (10.0 per 1,000 steps)" in text
    assert "failed on 2 steps" in text
    assert "p99 solve time 25.00 ms exceeds its period 20.00 ms" in text
    assert doc["reliability"]["nmpc"]["solvers"]["controller"]["fallbacks"] == 3


def test_cascade_sub_solvers_and_pid_timing_only():
    log = planted_log(0.0)
    log.ctrl["h_status"] = np.full(len(log), 2.0)
    log.ctrl["h_solve_time_ms"] = np.ones(len(log))
    rel = solver_stats.solver_reliability(log)
    assert rel["controller:h"]["failures"] == len(log) and rel["controller:h"]["fallbacks"] is None
    pid = planted_log(0.0)
    pid.ctrl = {"solve_time_ms": np.full(len(pid), 0.05)}
    pid.est = {}
    r = solver_stats.solver_reliability(pid)
    assert list(r) == ["controller"] and r["controller"]["failures"] is None
    assert math.isclose(r["controller"]["solve_time_p99_over_period"], 0.05 / 20.0)


def test_quick_run_says_it_is_not_the_thesis_flight(tmp_path):
    row = ThesisRow("Euclidean error [cm]", "17.7", "8.9")
    text, _ = _report(tmp_path, {"a": planted_log(0.0)}, quick=True, thesis=[row])
    head = text.split("## The thesis beside ours")[1]
    assert "not the thesis's flight" in head.split("| quantity")[0]
    text, _ = _report(tmp_path, {"a": planted_log(0.0)}, quick=False, thesis=[row])
    assert "not the thesis's flight" not in text


def test_aggregated_repeats_warn_on_the_worst_repeat():
    agg = aggregation.aggregate(
        [metrics.summary(planted_log(0.0)).to_json(), metrics.summary(planted_log(0.3)).to_json()]
    )
    notes = solver_stats.reliability_notes("x", agg)
    assert any("30.0 %" in n for n in notes)


def test_estimator_resets_and_rejections_are_reported(tmp_path):
    log = planted_log(0.0)
    n = len(log)
    log.est["resets"] = np.r_[np.zeros(100), np.ones(100), np.full(n - 200, 2.0)]
    rej = np.zeros(n)
    rej[[10, 11, 12]] = 1.0
    log.est["rejected"] = rej
    rel = solver_stats.solver_reliability(log)["estimator"]
    assert rel["resets"] == 2 and rel["rejected_fraction"] == pytest.approx(3 / n)
    text, _ = _report(tmp_path, {"nmpc-nmhe": log})
    assert "the estimator reset 2 times" in text and "1.0 % of the logged estimator" in text
