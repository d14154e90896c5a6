"""``aerolearn bench gp``: structure of the result at the thesis's size (no timing asserted)."""

from __future__ import annotations

from aerolearn.bench.gp import format_table, mixture_bench


def test_mixture_bench_runs_at_thesis_size():
    r = mixture_bench(iterations=6)
    # sub-GP1: 15 s at 50 Hz at every 3rd sample; a full 200-sample window; D = 2 * 5 lags
    assert r["sub_gp1_points"] == 251 and r["window"] == 200 and r["input_dim"] == 10
    assert r["fallback_count"] == 0
    for key in ("update", "predict_mm", "update_predict_naive_cpu"):
        assert r[key]["median_ms"] > 0 and r[key]["max_ms"] >= r[key]["median_ms"]
    text = format_table({"mixture": r, "gp_nmpc": {"acados": {"skipped": "test"}}})
    assert "update_predict_mm" in text and "skipped: test" in text
