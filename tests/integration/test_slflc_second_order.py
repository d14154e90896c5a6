"""``slflc/second-order`` reproduces Fig. 4.1: SL-FLC matches NCP, d_hat -> 5, FLC keeps (4.6)'s
offset, FLC-I removes the error with more overshoot / a longer settling time."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.figure import Figure

from aerolearn.experiments import base
from aerolearn.experiments.base import RunContext
from aerolearn.experiments.slflc.second_order import (
    SecondOrderConfig,
    SecondOrderExperiment,
    flc_offset_prediction,
    simulate_second_order,
)


@pytest.fixture(scope="module")
def result():
    exp = SecondOrderExperiment()
    return exp.run(exp.quick_config(exp.default_config()), RunContext(quick=True))


def test_registered():
    assert base._REGISTRY["slflc/second-order"] is SecondOrderExperiment


def test_runs_and_metrics_are_plain_floats(result):
    assert set(result.runs) == {"ncp", "flc", "flc-i", "sl-flc"}
    keys = set(result.runs["ncp"])
    for metrics in result.runs.values():
        assert set(metrics) == keys
        assert all(type(v) is float for v in metrics.values())
    json.dumps({"runs": result.runs, "extra": result.extra}, allow_nan=False)
    assert result.logs == {}
    assert isinstance(result.figures["fig4-1"], Figure)
    assert len(result.figures["fig4-1"].axes) == 6
    assert len(result.thesis) >= 5


def test_sl_flc_learns_the_disturbance_and_removes_the_error(result):
    sl = result.runs["sl-flc"]
    assert sl["final_d_hat"] == pytest.approx(5.0, rel=0.10)
    assert sl["final_abs_e1"] < 0.01
    assert result.extra["d_hat_converged"] == 1.0
    assert result.extra["d_hat_convergence_time_s"] < result.extra["d_hat_convergence_run_s"]
    assert result.extra["d_hat_final_long_run"] == pytest.approx(5.0, rel=1e-3)


def test_flc_keeps_the_offset_predicted_by_4_6(result):
    lin, fixed = flc_offset_prediction(25.0, 5.0)
    assert lin == pytest.approx(-0.2)
    assert fixed == pytest.approx(-(25 - np.sqrt(605)) / 2)
    measured = result.runs["flc"]["final_e1"]
    assert measured == pytest.approx(lin, rel=0.10)
    assert measured == pytest.approx(fixed, rel=0.01)
    assert result.runs["ncp"]["final_abs_e1"] < 1e-4


def test_flci_removes_the_error_but_overshoots_more(result):
    fi, sl = result.runs["flc-i"], result.runs["sl-flc"]
    assert fi["overshoot"] > sl["overshoot"] or fi["settling_time_s"] > sl["settling_time_s"]
    assert fi["final_abs_e1"] < 0.05
    long = simulate_second_order(SecondOrderConfig(), "flc-i", duration=15.0)
    assert abs(long.x[-1, 0]) < 1e-3
    assert long.d_hat[-1] == pytest.approx(5.0, rel=1e-2)  # -k_int int(e1) cancels d


def test_sl_flc_tracks_nominal_performance_closer_than_flc(result):
    sl = simulate_second_order(SecondOrderConfig(), "sl-flc")
    ncp = simulate_second_order(SecondOrderConfig(), "ncp")
    flc = simulate_second_order(SecondOrderConfig(), "flc")
    tail = sl.t >= 3.0
    gap_sl = np.max(np.abs(sl.x[tail, 0] - ncp.x[tail, 0]))
    gap_flc = np.max(np.abs(flc.x[tail, 0] - ncp.x[tail, 0]))
    assert gap_sl < 0.1 * gap_flc
    assert result.extra["max_gap_slflc_ncp_x1"] == pytest.approx(
        np.max(np.abs(sl.x[:, 0] - ncp.x[:, 0]))
    )


def test_without_learning_rates_sl_flc_is_flc_with_initial_gains():
    # alpha = 0 freezes the gains; a tiny alpha_d barely learns: close to an FLC with k(0)
    cfg = SecondOrderConfig()
    cfg = replace(cfg, gains=replace(cfg.gains, alpha=(0.0, 0.0), alpha_d=1e-9))
    run = simulate_second_order(cfg, "sl-flc")
    np.testing.assert_allclose(run.k[-1], cfg.gains.k0)
    _, fixed = flc_offset_prediction(cfg.gains.k0[0], cfg.omega)
    assert -run.x[-1, 0] == pytest.approx(fixed, rel=0.02)
