"""The long-run benchmark (#13.8): what it measures (fast) and flat memory over a shorter run
(slow). The 10^5-step figures and their targets belong to ``aerolearn bench long``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aerolearn.bench.long import format_table, rss_mib, run_long_benchmark
from aerolearn.cli import main


def test_rss_is_read_and_grows_with_touched_memory():
    r0 = rss_mib()
    block = np.full(8 * 2**20, 1.0)  # 64 MiB, every page touched
    assert rss_mib() - r0 > 48.0
    del block


def test_cli_writes_the_figures(tmp_path, capsys):
    out = tmp_path / "long.json"
    assert main(["bench", "long", "--steps", "300", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["steps"] == 300 and d["steps_flown"] in (300, 301) and d["exit_status"] == "ok"
    assert d["checkpoints"] == [30, 300] and set(d["rss_mib"]) == {"30", "300"}
    assert d["traced_mib"]["300"]["peak"] >= d["traced_mib"]["300"]["current"] > 0
    assert len(d["step_time_deciles"]) == 10 and d["warmup_steps"] == 30
    p = d["step_time_deciles"][0]
    assert 0 < p["p50_ms"] <= p["p90_ms"] <= p["p99_ms"] <= p["max_ms"]
    assert [int(s["step"]) for s in d["memory_samples"]][:3] == [3, 6, 9]
    assert "RSS at step 30" in capsys.readouterr().out
    assert "drift" in format_table(d)


@pytest.mark.slow
def test_a_long_loop_keeps_its_memory_flat():
    # loose: the target (< 5 % from step 10^4 to 10^5) is the benchmark's
    d = run_long_benchmark(steps=5_000)
    assert d["exit_status"] == "ok" and d["tracking"]["mean_error_m"] < 0.3
    assert d["rss_growth_pct"] < 5.0
    assert d["traced_current_growth_mib"] < 2.0


def test_timings_without_tracemalloc(tmp_path, capsys):
    out = tmp_path / "long.json"
    assert main(["bench", "long", "--steps", "200", "--no-trace", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["tracemalloc"] is False and "traced_mib" not in d
    assert "tracemalloc off" in capsys.readouterr().out
