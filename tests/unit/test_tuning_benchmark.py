"""tuning/benchmark's shared budgets and the simulation session that fine-tune/evaluate read."""

from dataclasses import replace
from types import SimpleNamespace

import pytest

from aerolearn.experiments.base import RunContext
from aerolearn.experiments.tuning.benchmark import Benchmark
from aerolearn.experiments.tuning.fine_tune import _sim_session
from aerolearn.experiments.tuning.sessions import BenchmarkConfig
from aerolearn.tuning.exploration import SessionStore


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    cfg = BenchmarkConfig(
        episodes=(3, 6), sessions=1, settings=("random",), plant="physics", scaling_sessions=0
    )
    res = Benchmark().run(cfg, RunContext(out_dir=out, progress=False))
    return out, res


def test_shared_budgets_fly_once_at_the_largest_budget(bench):
    out, res = bench
    store = SessionStore(out / "sessions.sqlite")
    try:
        names = [r[0] for r in store.db.execute("SELECT name FROM sessions")]
        eps = store.episodes("random_6_0")
    finally:
        store.close()
    assert names == ["random_6_0"] and len(eps) == 6
    for n in (3, 6):
        assert res.runs[f"random_{n}"]["sessions"] == 1
        assert res.runs[f"random_{n}"]["positive_sets_mean"] == sum(e.positive for e in eps[:n])
        wall = sum(e.wall_s for e in eps[:n])
        assert res.runs[f"random_{n}"]["session_wall_s_mean"] == pytest.approx(wall)
    assert any("first episodes of the 6-episode sessions" in n for n in res.notes)


def test_sim_session_cuts_a_stored_session_and_names_the_stored_ones(bench):
    out, _ = bench
    cfg = SimpleNamespace(from_db=str(out / "sessions.sqlite"), from_session="random_6_0")
    assert (
        len(_sim_session(SimpleNamespace(**vars(cfg), from_episodes=4), None, None).episodes) == 4
    )
    assert (
        len(_sim_session(SimpleNamespace(**vars(cfg), from_episodes=0), None, None).episodes) == 6
    )
    bad = SimpleNamespace(from_db=cfg.from_db, from_session="active_1000_0", from_episodes=500)
    with pytest.raises(ValueError, match="it has: random_6_0"):
        _sim_session(bad, None, None)


def test_scaling_flies_the_same_sessions_on_one_and_two_workers(tmp_path):
    pytest.importorskip("ray")
    from aerolearn.experiments.tuning.benchmark import _scaling

    cfg = BenchmarkConfig(plant="physics", scaling_sessions=2, scaling_episodes=2)
    ctx = RunContext(out_dir=tmp_path, progress=False, workers=2)
    sc = _scaling(cfg, ctx, None)
    assert sc["sessions"] == 2 and sc["workers"] == 2
    for key in ("1_worker", "n_workers"):
        assert sc[f"episodes_per_s_{key}"] == pytest.approx(4 / sc[f"wall_{key}_s"])
    assert sc["speedup"] == pytest.approx(sc["wall_1_worker_s"] / sc["wall_n_workers_s"])
    assert list(tmp_path.iterdir()) == []  # a scratch store, not the run's
    assert _scaling(cfg, RunContext(out_dir=tmp_path, progress=False), None) == {}


def test_resume_of_a_finished_benchmark_flies_nothing_again(tmp_path):
    """--resume after a finished run starts from the sessions kept beside the report."""
    import json

    from aerolearn.experiments.run import run_experiment
    from aerolearn.tuning import exploration

    cfg = tmp_path / "b.toml"
    cfg.write_text(
        'episodes = [2]\nsessions = 1\nsettings = ["random"]\nplant = "physics"\n'
        "scaling_sessions = 0\n"
    )
    out = tmp_path / "out"
    run_experiment("tuning/benchmark", cfg, out=out, progress=False)
    first = json.loads((out / "metrics.json").read_text())
    assert not (out / "checkpoints").exists() and (out / "sessions.sqlite").exists()
    calls = []
    real = exploration.propose
    exploration.propose = lambda *a, **k: calls.append(a) or real(*a, **k)
    try:
        run_experiment("tuning/benchmark", cfg, out=out, progress=False, resume=True)
    finally:
        exploration.propose = real
    assert calls == []  # no trial was drawn, let alone flown
    again = json.loads((out / "metrics.json").read_text())
    key = "random_2.session_wall_s_mean"
    assert again.get("extra", again)[key] == first.get("extra", first)[key]


def test_space_reaches_the_benchmark_sessions_and_fine_tuning_reads_the_stored_one(tmp_path):
    from aerolearn.config import from_mapping
    from aerolearn.experiments.tuning.fine_tune import session_space
    from aerolearn.experiments.tuning.sessions import _spec
    from aerolearn.tuning.exploration import SearchSpace

    cfg = from_mapping(BenchmarkConfig, {"space": {"int_low": 2, "int_high": 30}})
    spec = _spec("random", 5, 0, cfg, tmp_path / "s.sqlite", tmp_path / "m.pt", 0)
    assert spec.exploration.space == SearchSpace(2, 30)
    store = SessionStore(tmp_path / "s.sqlite")
    try:
        store.open_session("x", spec.exploration.stored())
        store.open_session("y", replace(spec.exploration, space=SearchSpace()).stored())
    finally:
        store.close()
    read = SimpleNamespace(from_db=str(tmp_path / "s.sqlite"), space=SearchSpace(5, 50))
    assert session_space(SimpleNamespace(**vars(read), from_session="x")) == SearchSpace(2, 30)
    assert session_space(SimpleNamespace(**vars(read), from_session="y")) == SearchSpace()
    own = SimpleNamespace(from_db="", space=SearchSpace(5, 50))
    assert session_space(own) == SearchSpace(5, 50)
