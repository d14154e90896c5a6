"""The OCP benchmark: table formatting (fast) and a quick end-to-end run (slow)."""

from __future__ import annotations

import json

import pytest

from aerolearn.bench.ocp import format_table, run_ocp_benchmark


def test_format_table_handles_skips():
    row = dict.fromkeys(
        (
            "step_median_ms",
            "step_p99_ms",
            "step_max_ms",
            "feedback_median_ms",
            "mean_error_m",
            "bound_violation",
        ),
        0.5,
    )
    result = {
        "duration_s": 1.0,
        "backends": {"casadi-rti": row | {"failures": 0}, "acados": {"skipped": "not installed"}},
        "nmhe": {"casadi-rti": {"step_median_ms": 1.0, "step_max_ms": 2.0}},
    }
    text = format_table(result)
    assert "casadi-rti" in text and "skipped: not installed" in text and "NMHE" in text


@pytest.mark.slow
def test_quick_benchmark_runs(tmp_path):
    out = tmp_path / "bench.json"
    result = run_ocp_benchmark(quick=True, out=out)
    assert json.loads(out.read_text())["duration_s"] == 1.0
    rti = result["backends"]["casadi-rti"]
    assert rti["failures"] == 0 and rti["bound_violation"] <= 1e-6
    assert "casadi-rti" in format_table(result)
