"""Metrics on hand-built logs with known answers."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from aerolearn.errors import ConfigError
from aerolearn.experiments import aggregation, estimation_stats, metrics, solver_stats
from aerolearn.log import TRUTH_NAMES, Log
from aerolearn.references import Circle


def make_log(
    t: np.ndarray,
    pos: np.ndarray,
    ref_pos: np.ndarray,
    command: np.ndarray | None = None,
    estimate: np.ndarray | None = None,
    estimate_names: tuple[str, ...] = (),
    truth: np.ndarray | None = None,
    ctrl: dict[str, np.ndarray] | None = None,
    **meta,
) -> Log:
    n = len(t)
    state = np.zeros((n, 12))
    state[:, :3] = pos
    meas = state.copy()
    meas[::3] = np.nan  # dropouts: metrics must not read the measurement
    if truth is None:
        truth = np.tile([1.5, 0.0, 0.0, 0.0, 1.0, 1.0], (n, 1))
    return Log(
        t=np.asarray(t, dtype=float),
        state=state,
        meas=meas,
        ref_pos=np.asarray(ref_pos, dtype=float),
        ref_vel=np.zeros((n, 3)),
        ref_yaw=np.zeros(n),
        command=np.zeros((n, 4)) if command is None else command,
        actuators=np.zeros((n, 4)),
        truth=truth,
        estimate=np.zeros((n, 0)) if estimate is None else estimate,
        ctrl=ctrl or {},
        meta={
            "truth_names": list(TRUTH_NAMES),
            "estimate_names": list(estimate_names),
            "exit_status": "completed",
            **meta,
        },
    )


def offset_log(n: int = 10) -> Log:
    """Reference at the origin line, position offset by (0.3, 0.4, 0) then (0, 0, -0.2)."""
    t = np.arange(n) * 0.1
    ref = np.column_stack([t, np.zeros(n), np.ones(n)])
    pos = ref.copy()
    pos[: n // 2] += [0.3, 0.4, 0.0]
    pos[n // 2 :] += [0.0, 0.0, -0.2]
    return make_log(t, pos, ref)


def test_tracking_errors_known_values() -> None:
    log = offset_log()
    assert metrics.euclidean_error_mean_m(log) == pytest.approx((0.5 + 0.2) / 2)
    assert metrics.z_error_mean_m(log) == pytest.approx(0.1)
    assert metrics.abs_error_mean_m(log) == pytest.approx([0.15, 0.2, 0.1])
    # window: rows with 0.5 <= t < 1.0 are the second half
    assert metrics.euclidean_error_mean_m(log, (0.5, 1.0)) == pytest.approx(0.2)
    assert metrics.abs_error_mean_m(log, (0.0, 0.45)) == pytest.approx([0.3, 0.4, 0.0])
    with pytest.raises(ConfigError, match="window"):
        metrics.euclidean_error_mean_m(log, (5.0, 6.0))
    with pytest.raises(ConfigError, match="window"):
        metrics.euclidean_error_mean_m(log, (1.0, 0.0))


def test_path_error_is_distance_to_the_path_not_to_the_current_point() -> None:
    # reference moves along x; the robot lags 0.5 m behind on the path, 0.1 m to the side
    n = 50
    t = np.arange(n) * 0.1
    ref = np.column_stack([t, np.zeros(n), np.full(n, 1.0)])
    pos = ref + np.array([-0.5, 0.1, 0.0])
    log = make_log(t, pos, ref)
    eu = metrics.euclidean_error_mean_m(log)
    assert eu == pytest.approx(math.hypot(0.5, 0.1))
    # the first 5 samples lie before the path's start (x < 0): their closest point is the start
    expected = np.full(n, 0.1)
    expected[:5] = np.hypot(pos[:5, 0], 0.1)
    assert metrics.path_error_mean_m(log) == pytest.approx(float(np.mean(expected)))
    # the path covers the whole run even when the window is a part of it
    assert metrics.path_error_mean_m(log, (2.0, 5.0)) == pytest.approx(0.1)
    assert metrics.path_error_mean_m(log) <= eu


def test_path_error_circle_radial_offset_and_reference_sampling() -> None:
    ref = Circle(radius=1.5, speed=1.0)
    t = np.linspace(0.0, ref.duration, 120)
    s = ref.evaluate(t)
    lag = ref.evaluate(np.clip(t - 0.3, 0, None)).pos  # robot lags 0.3 s along the circle
    radial = lag - [0, 0, 1.5]
    pos = lag + 0.05 * radial / np.linalg.norm(radial, axis=1, keepdims=True)  # 5 cm outside
    log = make_log(t, pos, s.pos)
    # chord interpolation of a coarse log overestimates slightly; the dense reference is exact
    exact = metrics.path_error_mean_m(log, reference=ref, dt=0.001)
    assert exact == pytest.approx(0.05, abs=2e-4)
    assert metrics.path_error_mean_m(log) == pytest.approx(0.05, abs=2e-3)
    assert metrics.euclidean_error_mean_m(log) > 0.25
    # hover: all reference points identical -> distance to the point
    hover = make_log(t, np.tile([0.0, 0.3, 1.0], (len(t), 1)), np.tile([0, 0, 1.0], (len(t), 1)))
    assert metrics.path_error_mean_m(hover) == pytest.approx(0.3)


def _brute_force(P: np.ndarray, V: np.ndarray) -> np.ndarray:
    A, B = V[:-1][None], V[1:][None]
    AB = B - A
    s = np.clip(np.sum((P[:, None] - A) * AB, axis=2) / np.sum(AB * AB, axis=2), 0, 1)
    return np.min(np.linalg.norm(P[:, None] - A - s[..., None] * AB, axis=2), axis=1)


def test_distance_to_polyline_is_exact() -> None:
    rng = np.random.default_rng(1)
    P, V = rng.normal(size=(37, 3)), rng.normal(size=(23, 3))
    np.testing.assert_allclose(metrics.distance_to_polyline(P, V), _brute_force(P, V), rtol=1e-12)
    # mixed segment lengths (a step jump among dense samples), points near and far
    t = np.linspace(0, 6, 600)
    V2 = np.column_stack([np.cos(t), np.sin(t), np.where(t > 3, 1.0, 0.0)])
    P2 = V2[::7] + rng.normal(scale=0.3, size=(len(V2[::7]), 3))
    np.testing.assert_allclose(
        metrics.distance_to_polyline(P2, V2), _brute_force(P2, V2), rtol=1e-12
    )
    # and a dense resampling of the polyline
    dense = np.vstack(
        [a + np.linspace(0, 1, 2001)[:, None] * (b - a) for a, b in itertools.pairwise(V)]
    )
    d_ref = np.min(np.linalg.norm(P[:, None] - dense[None], axis=2), axis=1)
    np.testing.assert_allclose(metrics.distance_to_polyline(P, V), d_ref, atol=2e-3)


def test_constraint_violations_counted() -> None:
    n = 6
    t = np.arange(n) * 0.02
    cmd = np.zeros((n, 4))
    cmd[:, 3] = 10.0
    cmd[1, 0] = 0.5 + 1e-7  # within tolerance
    cmd[2, 0] = 0.6  # 0.1 above
    cmd[3, 1] = -0.8  # 0.3 below
    cmd[4, 3] = 30.0  # 10 above
    cmd[5, 2] = np.nan
    lo, hi = [-0.5, -0.5, None, 0.0], [0.5, 0.5, None, 20.0]
    log = make_log(
        t, np.zeros((n, 3)), np.zeros((n, 3)), command=cmd, command_lower=lo, command_upper=hi
    )
    cv = metrics.constraint_violations(log)
    assert cv == {"count": 3, "worst": pytest.approx(10.0), "nonfinite": 1}
    assert metrics.constraint_violations(log, (0.0, 0.05)) == {
        "count": 1,
        "worst": pytest.approx(0.1),
        "nonfinite": 0,
    }
    no_bounds = make_log(t, np.zeros((n, 3)), np.zeros((n, 3)), command=cmd)
    assert metrics.constraint_violations(no_bounds)["count"] == 0


def test_solver_statistics() -> None:
    n = 101
    t = np.arange(n) * 0.02
    st = np.arange(n, dtype=float)  # 0..100 ms
    status = np.zeros(n)
    status[[3, 50]] = 2
    status[60] = np.nan
    log = make_log(
        t, np.zeros((n, 3)), np.zeros((n, 3)), ctrl={"solve_time_ms": st, "status": status}
    )
    assert solver_stats.solve_time_ms(log) == {
        "median": 50.0,
        "p99": pytest.approx(99.0),
        "max": 100.0,
    }
    assert solver_stats.solver_failures(log) == 3
    assert solver_stats.solver_failures(log, (0.0, 0.1)) == 1
    bare = make_log(t, np.zeros((n, 3)), np.zeros((n, 3)))
    assert solver_stats.solve_time_ms(bare) is None and solver_stats.solver_failures(bare) is None


def estimation_log() -> Log:
    n = 100
    t = np.arange(n) * 0.1  # 10 s
    truth = np.tile([1.5, 0.0, 0.0, 0.0, 1.0, 1.0], (n, 1))
    truth[50:, 0] = 1.4  # payload drop at 5 s
    est = np.zeros((n, 2))
    est[:, 0] = truth[:, 0] + 0.02
    est[:20, 0] = np.nan  # estimator starts after 2 s
    est[:, 1] = 4.0  # Fx stuck at the upper bound
    est[:10, 1] = 0.0
    return make_log(
        t,
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        estimate=est,
        estimate_names=("m", "Fx"),
        truth=truth,
        estimate_bounds={"m": [0.5, 3.0], "Fx": [-4.0, 4.0]},
    )


def test_at_bound_fraction_is_relative_to_the_range() -> None:
    # K_tau-sized numbers (N m s^2): an absolute tolerance of 1e-6 would call every sample a bound
    t = np.linspace(0.0, 1.0, 10)
    est = np.column_stack([np.r_[np.full(8, 3.0e-7), np.full(2, 5.75e-7)]])
    log = make_log(
        t,
        np.zeros((10, 3)),
        np.zeros((10, 3)),
        estimate=est,
        estimate_names=("Ktau",),
        estimate_bounds={"Ktau": [2.47e-7, 5.75e-7]},
    )
    assert estimation_stats.estimate_at_bound_fraction(log, "Ktau") == pytest.approx(0.2)


def test_estimation_errors_and_bounds() -> None:
    log = estimation_log()
    assert estimation_stats.estimation_error_mean(log, "m") == pytest.approx(0.02)
    assert estimation_stats.estimation_error_mean(log, "Fx", transient_s=1.0) == pytest.approx(4.0)
    assert estimation_stats.estimation_error_mean(log, "Fx") == pytest.approx(0.9 * 4.0)
    assert estimation_stats.estimate_at_bound_fraction(log, "Fx") == pytest.approx(0.9)
    assert estimation_stats.estimate_at_bound_fraction(log, "Fx", transient_s=1.0) == 1.0
    assert estimation_stats.estimate_at_bound_fraction(log, "m") == 0.0
    with pytest.raises(ConfigError, match="name"):
        estimation_stats.estimation_error_mean(log, "KF")
    with pytest.raises(ConfigError, match="transient_s"):
        estimation_stats.estimation_error_mean(log, "m", transient_s=20.0)


def test_summary_is_json_ready_and_consistent() -> None:
    log = estimation_log()
    typed = metrics.summary(log, transient_s=1.0)
    s = typed.to_json()
    assert json.loads(json.dumps(s)) == s
    for k in (
        "euclidean_error_mean_m",
        "path_error_mean_m",
        "z_error_mean_m",
        "abs_error_mean_m",
        "constraint_violations",
        "exit_status",
    ):
        assert k in s
    assert "solve_time_ms" not in s and "solver_failures" not in s
    assert s["exit_status"] == "completed"
    assert s["estimation"]["Fx"] == {"mae": pytest.approx(4.0), "at_bound_fraction": 1.0}
    assert s["n_samples"] == 100
    # the typed fields are the row's values; the row is a fresh dict each time
    assert typed.exit_status == "completed" and typed.n_samples == 100
    assert typed.has_estimates and typed.estimation == s["estimation"]
    assert typed.solve_time_ms is None and typed.compute is None
    s["extra"] = 1
    assert "extra" not in typed.to_json()
    s2 = metrics.summary(offset_log(), window=(0.5, 1.0))
    assert s2.euclidean_error_mean_m == pytest.approx(0.2)
    assert s2.path_error_mean_m <= s2.euclidean_error_mean_m + 1e-12
    assert isinstance(s2.abs_error_mean_m[0], float)
    assert not s2.has_estimates and "estimation" not in s2.to_json()


def test_aggregate_repeats() -> None:
    sums = []
    for k, e in enumerate([0.1, 0.2, 0.3]):
        n = 10
        t = np.arange(n) * 0.1
        log = make_log(
            t,
            np.tile([e, 0.0, 1.0], (n, 1)),
            np.tile([0.0, 0.0, 1.0], (n, 1)),
            ctrl={"solve_time_ms": np.full(n, 1.0 + k), "status": np.zeros(n)},
            exit_status="completed" if k < 2 else "diverged",
        )
        sums.append(metrics.summary(log).to_json())
    agg = aggregation.aggregate(sums)
    assert json.loads(json.dumps(agg)) == agg
    m = agg["metrics"]
    assert agg["n_repeats"] == 3
    assert m["euclidean_error_mean_m"]["values"] == pytest.approx([0.1, 0.2, 0.3])
    assert m["euclidean_error_mean_m"]["mean"] == pytest.approx(0.2)
    assert m["euclidean_error_mean_m"]["std"] == pytest.approx(0.1)  # sample std
    assert m["abs_error_mean_m"]["mean"] == pytest.approx([0.2, 0.0, 0.0])
    assert m["solve_time_ms.median"]["mean"] == pytest.approx(2.0)
    assert m["constraint_violations.count"]["values"] == [0, 0, 0]
    assert m["exit_status"]["counts"] == {"completed": 2, "diverged": 1}
    one = aggregation.aggregate(sums[:1])["metrics"]["z_error_mean_m"]
    assert one["std"] == 0.0


def test_report_escapes_pipes_in_table_cells(tmp_path) -> None:
    from aerolearn.experiments.base import ExperimentResult, ThesisRow
    from aerolearn.experiments.report import write_report

    result = ExperimentResult(
        runs={"a": {"k": 1.0}},
        logs={},
        figures={},
        extra={},
        thesis=[ThesisRow("mean |z error| [m]", "0.1", "0.2")],
        notes=[],
    )
    write_report("x/y", "d", {"seed": 0}, result, tmp_path, seed=0, quick=True)
    rows = [ln for ln in (tmp_path / "report.md").read_text().splitlines() if "z error" in ln]
    assert rows == ["| mean \\|z error\\| [m] | 0.1 | 0.2 |"]
