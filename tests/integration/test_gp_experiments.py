"""Chapter-5 experiments (quick mode): every label flies them, reports carry the ch.5 metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aerolearn.experiments.run import run_experiment
from aerolearn.log import Log


def _metrics(tmp_path, name, config=None, **kw):
    cfg = None
    if config is not None:
        cfg = tmp_path / "cfg.toml"
        cfg.write_text(config)
    run_experiment(name, config_file=cfg, quick=True, out=tmp_path / "out", progress=False, **kw)
    return json.loads((tmp_path / "out" / "metrics.json").read_text()), tmp_path / "out"


def test_wind_wall_quick(tmp_path):
    m, out = _metrics(tmp_path, "gp/wind-wall", "compare_kernels = true\n")
    runs = m["runs"]
    assert set(runs) == {"nmpc", "nmpc-nmhe", "gp-nmpc", "nmpc-nmhe_thesis-ur", "gp-nmpc_pp"}
    for r in runs.values():
        assert r["exit_status"] == "ok"
    for key in ("gp-nmpc", "gp-nmpc_pp"):
        gp = runs[key]
        assert gp["gp_fallback_count"] == 0.0
        hp = gp["horizon_prediction_rmse_N"]
        assert len(hp["stage0_vs_truth"]) == 2 and min(hp["end_vs_truth"]) > 0
    assert "horizon_prediction_rmse_N" in runs["nmpc-nmhe"]
    for png in ("disturbance.png", "axis_errors.png", "trajectory.png"):
        assert (out / png).stat().st_size > 1000
    report = (out / "report.md").read_text()
    assert "55.29" in report and "GP-NMPC improvement over NMPC" in report
    # GP-NMPC beats NMPC: over the whole flight, and clearly once its fit has arrived (sub-GP1 on
    # 3 s of data, 1 s of fit latency: GP-NMPC flies the nominal model before; 12-13 % lower
    # error after on the quick flight, seed 0)
    nmpc = Log.load(out / "logs" / "nmpc.npz")
    for key in ("gp-nmpc", "gp-nmpc_pp"):
        gp = runs[key]
        assert gp["euclidean_error_mean_m"] < runs["nmpc"]["euclidean_error_mean_m"], key
        arrived = gp["gp_fit_arrived_s"]
        assert arrived is not None and 4.0 <= arrived < m["extra"]["duration_s"], key
        after = [_error_from(log, arrived) for log in (nmpc, Log.load(out / "logs" / f"{key}.npz"))]
        assert after[1] < 0.9 * after[0], (key, after)


def _error_from(log: Log, t0: float) -> float:
    """Mean Euclidean tracking error of ``log`` from ``t0`` s on, m."""
    sel = log.t >= t0
    return float(np.mean(np.linalg.norm(log.pos[sel] - log.ref_pos[sel], axis=1)))


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["quad-m100", "tricopter-3dp"])
def test_every_label_flies_the_wind_wall(tmp_path, vehicle):
    toml = (
        'controllers = ["pid", "flc", "sl-flc", "nmpc", "nmpc-nmhe", "gp-nmpc"]\n'
        "thesis_nmhe = false\n"
        f'[flight]\nvehicle = "{vehicle}"\n'
    )
    m, _ = _metrics(tmp_path, "gp/wind-wall", toml)
    runs = m["runs"]
    assert set(runs) == {"pid", "flc", "sl-flc", "nmpc", "nmpc-nmhe", "gp-nmpc"}
    # the quick survey at 3 N of wind: the M100 it was made for within 0.4 m on average (measured
    # 0.12-0.26 m), the 1.44 kg tricopter within 1 m (0.27-0.65 m)
    bound = {"quad-m100": 0.4, "tricopter-3dp": 1.0}[vehicle]
    for label, r in runs.items():
        assert r["exit_status"] == "ok", label
        assert 0 < r["euclidean_error_mean_m"] < bound, (label, r["euclidean_error_mean_m"])
        assert r["constraint_violations"]["count"] == 0, label
        if label in ("nmpc", "nmpc-nmhe", "gp-nmpc"):
            assert r["solver_failures"] == 0, label
    assert runs["gp-nmpc"]["gp_fallback_count"] == 0.0
    # on either vehicle, what learns the wind tracks closer than what does not
    err = {label: r["euclidean_error_mean_m"] for label, r in runs.items()}
    assert err["sl-flc"] < err["flc"]
    assert err["nmpc-nmhe"] < err["nmpc"] and err["gp-nmpc"] < err["nmpc"]


@pytest.mark.slow
def test_quarry_switch_and_sweep_quick(tmp_path):
    m, _ = _metrics(tmp_path / "q", "gp/quarry-switch")
    assert set(m["runs"]) == {"nmpc", "gp-nmpc"}
    r = m["runs"]["gp-nmpc"]
    # before the switch GP-NMPC is the NMPC, but its commands apply one tick later: its declared
    # computation latency (6.3 ms: 4 ticks) is NMPC's (4.3 ms: 3 ticks) plus the GP's, which
    # collects its data from the start (0.04 % apart on the quick flight)
    assert r["before_switch"]["euclidean_error_mean_m"] == pytest.approx(
        m["runs"]["nmpc"]["before_switch"]["euclidean_error_mean_m"], rel=5e-3
    )
    s, out = _metrics(tmp_path / "s", "gp/wind-sweep")
    grid = s["extra"]["grid_euclidean_error_cm"]
    assert set(grid) == {"nmpc", "nmpc-nmhe", "gp-nmpc"}
    assert len(grid["gp-nmpc"]) == 2 and len(grid["gp-nmpc"][0]) == 2
    assert (out / "improvement_vs_nmpc.png").stat().st_size > 1000
