"""The ch. 6 experiments end to end in quick mode (train a small model, benchmark, fine-tune)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytest.importorskip("torch")
pytest.importorskip("optuna")


@pytest.mark.slow
def test_quick_tuning_pipeline(tmp_path):
    env_py = [sys.executable, "-m", "aerolearn.cli", "run"]
    subprocess.run(
        [*env_py, "tuning/train-model", "--quick", "--no-progress", "--out", str(tmp_path / "m")],
        check=True,
    )
    model = tmp_path / "m" / "model.pt"
    assert model.exists() and (tmp_path / "m" / "dataset.npz").exists()
    trained = json.loads((tmp_path / "m" / "metrics.json").read_text())
    # the training flights flew the default 'flight' world, and the metrics say so
    assert trained["extra"]["plant"]["profile"] == "flight"
    # a quick calibration on random draws alone fixes kappa; the quick benchmark reads it
    ccfg = tmp_path / "c.toml"
    ccfg.write_text(f'model = "{model}"\n')
    subprocess.run(
        [*env_py, "tuning/calibrate", "--quick", "--no-progress", "--config", str(ccfg),
         "--out", str(tmp_path / "c")],
        check=True,
    )  # fmt: skip
    calib = json.loads((tmp_path / "c" / "metrics.json").read_text())["extra"]
    assert calib["draws"] == 12 and calib["p0"] == pytest.approx(3 / 12)
    cfg = tmp_path / "b.toml"
    cfg.write_text(f'model = "{model}"\ncalibration = "{tmp_path / "c"}"\n')
    out = tmp_path / "b"
    subprocess.run(
        [*env_py, "tuning/benchmark", "--quick", "--no-progress", "--config", str(cfg),
         "--out", str(out)],
        check=True,
    )  # fmt: skip
    m = json.loads((out / "metrics.json").read_text())
    extra = m.get("extra", m)
    for s in ("active", "random", "no_heuristic", "tpe"):
        assert f"{s}_20.positive_sets_mean" in extra
        assert extra[f"{s}_20.sessions"] == 2
    assert (out / "sessions.sqlite").exists()
    # issue #22 point 7: the quick benchmark finds something to test, in the calibrated regime
    assert extra["kappa"] == calib["kappa"]
    assert m["runs"]["active_20"]["positive_sets_distinct_mean"] > 0
    assert extra["plant"]["profile"] == "flight"
    assert extra["plant"]["vehicle_class"] == "micro-quadrotor"
