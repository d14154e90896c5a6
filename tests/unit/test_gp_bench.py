"""``aerolearn bench gp``: the mixture it times at the thesis's size (no timing asserted)."""

from __future__ import annotations

import numpy as np

import aerolearn.bench.gp as gp_bench
from aerolearn.bench.gp import format_table, mixture_bench
from aerolearn.learning import gp_native


def test_mixture_bench_runs_at_thesis_size(monkeypatch):
    timed = []
    fill = gp_bench._filled_mixture

    def spy(seed: int = 0):  # the mixture the bench times, kept for the checks below
        timed.append(fill(seed))
        return timed[-1]

    monkeypatch.setattr(gp_bench, "_filled_mixture", spy)
    r = mixture_bench(iterations=6)
    # sub-GP1: 15 s at 50 Hz at every 3rd sample; a full 200-sample window; D = 2 * 5 lags
    assert r["sub_gp1_points"] == 251 and r["window"] == 200 and r["input_dim"] == 10
    assert r["fallback_count"] == 0
    for key in ("update", "predict_mm", "update_predict_naive_cpu"):
        assert r[key]["median_ms"] > 0 and r[key]["max_ms"] >= r[key]["median_ms"]
    text = format_table({"mixture": r, "gp_nmpc": {"acados": {"skipped": "test"}}})
    assert "update_predict_mm" in text and "skipped: test" in text

    ((mix, wind, rng, k),) = timed
    # the bench times the compiled path wherever it is built, and it agrees with the NumPy
    # reference path on the bench's own state (same arrays, the compiled kernels unbound)
    assert r["compiled"] is gp_native.available() is mix.compiled
    if mix.compiled:
        compiled = [mix.predict_horizon(16, mm) for mm in (True, False)]
        with mix.reference_path():
            assert not mix.compiled
            reference = [mix.predict_horizon(16, mm) for mm in (True, False)]
        assert mix.compiled
        (mc, vc), (nc, _) = compiled
        (mr, vr), (nr, _) = reference
        np.testing.assert_allclose(mc, mr, rtol=0, atol=1e-9)  # moment-matched mean
        np.testing.assert_allclose(vc, vr, rtol=0, atol=1e-9)  # one-step variance
        # the naive recursion feeds 15 predicted means back: ~1e-8 N apart at 2 N on this size
        np.testing.assert_allclose(nc, nr, rtol=0, atol=1e-7)
        assert np.max(np.abs(mc)) > 1.0  # a real prediction of the ~2.7 N wind, not zeros
    # what it times is a GP that learned the wind (5.22): its one-step prediction of the next
    # force is far better than none and better than the 1 N noise of the data it learned from
    err, force = [], []
    k += 6  # past the bench's own iterations
    for _ in range(50):
        k += 1
        t = k * 0.02
        mean, var = mix.predict()
        f = wind.force(t)
        err.append(mean - f)
        force.append(f)
        assert np.all(var > 0)
        mix.add(t, f + rng.standard_normal(3))
    rmse = np.sqrt(np.mean(np.square(err), axis=0))  # measured 0.47, 0.43, 0.36 N
    assert np.all(rmse < 0.7), rmse
    assert np.all(rmse[:2] < 0.25 * np.sqrt(np.mean(np.square(force), axis=0))[:2]), rmse
