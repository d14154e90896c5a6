"""tuning/calibrate (issue #22): p0(kappa) from stored criteria, the pre-declared rule, the decay
cap, the rejecting criterion, seeds disjoint from the benchmark's, and kappa read back."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.experiments.base import RunContext
from aerolearn.experiments.tuning.benchmark import Benchmark
from aerolearn.experiments.tuning.calibrate import (
    Calibrate,
    CalibrateConfig,
    calibration_draws,
    read_kappa,
)
from aerolearn.experiments.tuning.sessions import BenchmarkConfig, _spec
from aerolearn.tuning import calibration as cal
from aerolearn.tuning.exploration import ExplorationConfig, propose


def _draws(ratios: list[float]) -> np.ndarray:
    """Draws whose worst criterion is ``ratio`` times its tolerance (the sequential t_s)."""
    v = np.repeat(0.1 * cal.TABLE[None], len(ratios), axis=0)
    v[:, 2, 12] = np.asarray(ratios) * cal.TABLE[2, 12]
    return v


def test_p0_of_kappa_is_the_distribution_of_worst_ratios():
    v = _draws([0.5, 0.8, 1.2, 3.0])
    v[3, 0, 0] = math.inf  # a fly-away
    r = cal.worst_ratios(v)
    assert r[:3] == pytest.approx([0.5, 0.8, 1.2]) and r[3] == math.inf
    assert cal.pass_rate(r, 1.0) == 0.5
    assert list(cal.pass_rate(r, np.array([0.4, 0.5, 0.9, 10.0]))) == [0.0, 0.25, 0.5, 0.75]
    rej = cal.rejections(v, 1.0)
    assert rej[2, 12] == 0.5 and rej[0, 0] == 0.25
    assert cal.LABELS[int(np.argmax(rej))] == "sequential-setpoints.t_s"
    # the fly-away fails on every criterion: t_s is the only one rejecting draw 2
    assert cal.sole_rejections(v, 1.0)[2, 12] == 0.25


def test_choose_kappa_passes_exactly_k_of_K_and_the_cap_follows_6_8():
    r = np.array([0.9, 0.6, 2.0, 0.3, 1.5] + [5.0] * 995)
    k = cal.choose_kappa(r, 0.003)  # ceil(3) = 3 of 1000 pass
    assert cal.pass_rate(r, k) == 0.003
    assert k == pytest.approx(math.sqrt(0.9 * 1.5))
    assert cal.cap_sets(r, k) == pytest.approx(-50 * math.log(0.3 / k))
    assert cal.choose_kappa(np.array([math.inf] * 5), 0.2) == math.inf
    assert cal.cap_sets(np.array([math.inf]), 1.0) == -math.inf


def test_calibration_draws_are_random_search_draws_with_their_own_seeds():
    cfg = CalibrateConfig(draws=5)
    ints = calibration_draws(cfg, 7)
    assert ints.shape == (5, 10)
    assert np.array_equal(ints, calibration_draws(cfg, 7))
    # disjoint from every benchmark session: no session seed equals the calibration's
    bench = BenchmarkConfig(sessions=20)
    seeds = {
        _spec(s, 1000, i, bench, "db", "m", 7).exploration.seed
        for s in bench.settings
        for i in range(bench.sessions)
    }
    from aerolearn.parallel import derive_seed

    assert derive_seed(7, "calibrate") not in seeds
    ex = ExplorationConfig(epsilon=1.0, seed=derive_seed(7, "calibrate"))
    assert np.array_equal(ints[3], propose(ex, 3, None)[0])
    with pytest.raises(ValueError, match=r"grading\.kappa"):
        CalibrateConfig(grading=replace(cfg.grading, kappa=0.5))


def test_benchmark_reads_kappa_from_a_calibration_only(tmp_path):
    doc = {"experiment": "tuning/calibrate", "extra": {"kappa": 0.42, "p0": 0.003}}
    (tmp_path / "metrics.json").write_text(json.dumps(doc))
    assert read_kappa(tmp_path)[0] == 0.42
    (tmp_path / "b.json").write_text(json.dumps({"experiment": "tuning/benchmark", "extra": {}}))
    with pytest.raises(ValueError, match="not tuning/calibrate"):
        read_kappa(tmp_path / "b.json")
    (tmp_path / "n.json").write_text(json.dumps({**doc, "extra": {"kappa": None}}))
    with pytest.raises(ValueError, match="no finite kappa"):
        read_kappa(tmp_path / "n.json")
    with pytest.raises(ValueError, match=r"grading\.kappa"):
        BenchmarkConfig(
            calibration=str(tmp_path), grading=replace(BenchmarkConfig().grading, kappa=2)
        )
    # the sessions are graded with the calibration's kappa
    out = tmp_path / "bench"
    cfg = BenchmarkConfig(
        episodes=(2,), sessions=1, settings=("random",), plant="physics", scaling_sessions=0,
        calibration=str(tmp_path),
    )  # fmt: skip
    res = Benchmark().run(cfg, RunContext(out_dir=out, progress=False))
    assert res.extra["kappa"] == 0.42
    assert any("kappa = 0.42" in n for n in res.notes)


def test_quick_calibration_on_the_physics_plant(tmp_path):
    cfg = replace(Calibrate().quick_config(CalibrateConfig(plant="physics")), draws=3, chunk=2)
    ctx = RunContext(out_dir=tmp_path, progress=False, checkpoint_dir=tmp_path / "ck")
    res = Calibrate().run(cfg, ctx)
    d = np.load(tmp_path / "draws.npz")
    assert d["values"].shape == (3, 3, 13) and d["ints"].shape == (3, 10)
    # every mode was flown to its end: the sequential setpoints have criteria even for a set
    # that failed the hover
    assert np.all(np.isfinite(d["values"][:, 2, :12]) | (d["status"][:, 2:] != "ok"))
    r = cal.worst_ratios(d["values"])
    assert res.extra["kappa"] == pytest.approx(cal.choose_kappa(r, 0.25))
    assert res.extra["p0"] == pytest.approx(cal.pass_rate(r, res.extra["kappa"]))
    assert res.extra["draws"] == 3 and "p0_kappa" in res.figures
    assert len(list((tmp_path / "ck" / "calibrate").iterdir())) == 2  # one per chunk
