"""The ratios that ``aerolearn bench gp`` and ``bench sim`` report (structure, no timing asserted)."""

from __future__ import annotations

import pytest

from aerolearn.bench.gp import format_table, gp_nmpc_bench
from aerolearn.bench.sim import format_table as sim_table
from aerolearn.bench.sim import run_sim_benchmark


def test_sim_bench_reports_disturbed_over_clean():
    r = run_sim_benchmark(quick=True, repeats=2)
    clean = r["no disturbance"]
    assert clean["over_clean"] == 1.0 and len(clean["wall_all_s"]) == 2
    everything = r["all: payload + ground effect + fans + outdoor wind"]
    assert everything["wall_s"] == min(everything["wall_all_s"])
    assert r["disturbed_over_clean"] == pytest.approx(everything["wall_s"] / clean["wall_s"])
    assert "disturbed_over_clean" in sim_table(r)


def test_gp_nmpc_bench_reports_gp_over_nmpc():
    r = gp_nmpc_bench("casadi-rti", 3.0, 1.0)
    assert r["steps_timed"] > 50
    assert r["gp_part_median_ms"] == r["gp_part"]["median_ms"] > 0
    assert r["nmpc_solve_median_ms"] == r["nmpc_solve"]["median_ms"] > 0
    assert r["gp_over_nmpc"] == pytest.approx(r["gp_part_median_ms"] / r["nmpc_solve_median_ms"])
    assert r["step_p99_ms"] >= r["step"]["median_ms"]
    text = format_table({"mixture": _mixture_stub(), "gp_nmpc": {"casadi-rti": r}})
    assert "gp_over_nmpc" in text


def _mixture_stub() -> dict:
    stats = {"median_ms": 1.0, "p99_ms": 1.0, "max_ms": 1.0}
    keys = ("update", "predict_mm", "predict_naive", "update_predict_mm", "update_predict_naive")
    return {
        "sub_gp1_points": 1,
        "window": 1,
        "input_dim": 1,
        "horizon_steps": 1,
        **{k: stats for k in keys},
        **{k + "_cpu": stats for k in keys},
    }
