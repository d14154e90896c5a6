"""Algorithm 1 on a toy search space with a planted optimum; SQLite resume after a kill."""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aerolearn.tuning.exploration import (
    SCALES,
    ExplorationConfig,
    SessionStore,
    propose,
    run_session,
    run_tpe_session,
    to_weights,
)

TARGET = np.array([60, 60, 35, 20, 20, 80, 45, 45, 70, 25])


class Toy:
    """Positive (and larger) near TARGET; the admissible radius shrinks like (6.8)."""

    def __init__(self, stop_at=None):
        self.stop_at, self.calls = stop_at, 0

    def __call__(self, weights, n_positive):
        self.calls += 1
        if self.stop_at is not None and self.calls > self.stop_at:
            raise KeyboardInterrupt("killed")
        n = np.asarray(weights) / np.asarray(SCALES)
        d = float(np.max(np.abs(n - TARGET) / TARGET))
        ok = d <= 0.8 * math.exp(-n_positive / 50)
        return (1.0 / (d + 0.01) if ok else -100.0), {"d": d}


def _run(tmp_path, name, cfg, ev=None):
    store = SessionStore(tmp_path / "s.sqlite")
    try:
        return run_session(name, cfg, ev or Toy(), store)
    finally:
        store.close()


def test_integers_then_scaled_and_symmetry_heuristic():
    cfg = ExplorationConfig(seed=3)
    for k in range(50):
        n, rand = propose(cfg, k, None)
        assert rand and n.min() >= 10 and n.max() <= 99
        for a, b in ((0, 1), (3, 4), (6, 7)):
            assert abs(n[b] - n[a]) <= 0.1 * n[a] + 0.5
    w = to_weights(np.full(10, 50))
    assert w[0] == 50 and w[3] == 5 and w[9] == pytest.approx(0.05)  # < 1e2, < 1e1, O(1e-2)
    # the thesis's tuned sets (sec. 6.6.1, 6.6.2) are integers of the space times its scales
    for tuned in (
        (16, 11, 13, 2.0, 2.1, 2.3, 17, 13, 76, 0.058),
        (17, 11, 14, 1.5, 1.8, 1.9, 20, 15, 68, 0.064),
    ):
        ints = np.asarray(tuned) / np.asarray(SCALES)
        assert np.allclose(ints, np.round(ints)) and ints.min() >= 10 and ints.max() <= 99
    # exploitation stays within lambda of the best set
    best = np.full(10, 50)
    n, rand = propose(ExplorationConfig(epsilon=0.0, lam=0.1, heuristic=False, seed=1), 7, best)
    assert not rand and np.all(np.abs(n - best) <= 5)


def test_planted_optimum_is_found_and_beats_random(tmp_path):
    act = _run(tmp_path, "active", ExplorationConfig(episodes=400, epsilon=0.5, seed=2))
    rnd = _run(tmp_path, "random", ExplorationConfig(episodes=400, epsilon=1.0, seed=2))

    def dist(table):
        return np.max(np.abs(np.asarray(table[0].ints) - TARGET) / TARGET)

    # the toy's first positives lie up to 80 % away; the best set found is within 20 %
    assert dist(act.table) < 0.2 and dist(act.table) < dist(rnd.table)
    assert len(act.table) >= 5 * max(1, len(rnd.table))
    assert act.summary()["positive_sets"] == len(act.table)


def test_resume_after_interruption_gives_the_same_table(tmp_path):
    cfg = ExplorationConfig(episodes=200, epsilon=0.5, seed=5)
    full = _run(tmp_path, "full", cfg)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, "cut", cfg, Toy(stop_at=120))
    store = SessionStore(tmp_path / "s.sqlite")
    assert len(store.episodes("cut")) == 120  # every finished episode was committed
    store.close()
    resumed = _run(tmp_path, "cut", cfg)
    assert [(e.ints, e.grade) for e in resumed.episodes] == [
        (e.ints, e.grade) for e in full.episodes
    ]
    assert [e.ints for e in resumed.table] == [e.ints for e in full.table]


def test_resume_after_sigkill(tmp_path):
    db = tmp_path / "k.sqlite"
    script = textwrap.dedent(
        f"""
        import sys, time
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_tuning_exploration import Toy
        from aerolearn.tuning.exploration import ExplorationConfig, SessionStore, run_session
        class Slow(Toy):
            def __call__(self, w, n):
                time.sleep(0.03)
                return super().__call__(w, n)
        run_session("k", ExplorationConfig(episodes=300, seed=9), Slow(), SessionStore({str(db)!r}))
        """
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    n = 0
    try:
        t0 = time.time()
        while time.time() - t0 < 60 and n < 30:
            time.sleep(0.1)
            if db.exists():
                s = SessionStore(db)
                n = len(s.episodes("k"))
                s.close()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    s = SessionStore(db)
    done = s.episodes("k")
    s.close()
    assert 30 <= len(done) < 300 and [e.episode for e in done] == list(range(len(done)))
    cfg = ExplorationConfig(episodes=300, seed=9)
    store = SessionStore(db)
    resumed = run_session("k", cfg, Toy(), store)
    store.close()
    fresh = _run(tmp_path, "fresh", cfg)
    assert [(e.ints, e.grade) for e in resumed.episodes] == [
        (e.ints, e.grade) for e in fresh.episodes
    ]
    assert [e.ints for e in resumed.table] == [e.ints for e in fresh.table]


def test_tpe_baseline_runs_and_resumes_without_loss(tmp_path):
    pytest.importorskip("optuna")
    store = SessionStore(tmp_path / "t.sqlite")
    with pytest.raises(KeyboardInterrupt):
        run_tpe_session("tpe", 60, 0, Toy(stop_at=30), store)
    first = [e.ints for e in store.episodes("tpe")]
    assert len(first) == 30
    r = run_tpe_session("tpe", 60, 0, Toy(), store)
    store.close()
    assert len(r.episodes) == 60 and [e.ints for e in r.episodes[:30]] == first
    for e in r.episodes:
        for a, b in ((0, 1), (3, 4), (6, 7)):
            assert abs(e.ints[b] - e.ints[a]) <= 0.1 * e.ints[a] + 0.5


def test_budget_of_failed_trials_only_counts_negative_grades(tmp_path):
    from aerolearn.tuning.exploration import Budget

    cfg = ExplorationConfig(episodes=60, epsilon=0.5, seed=2)
    trials = _run(tmp_path, "trials", cfg)
    failed = _run(tmp_path, "failed", replace(cfg, budget=Budget.FAILED))
    assert len(trials.episodes) == 60
    n_pos = len(failed.table)
    assert n_pos > 0 and len(failed.episodes) == 60 + n_pos
    assert sum(not e.positive for e in failed.episodes) == 60
    # the same draws while both run: the first 60 trials are the same trials
    assert [e.ints for e in failed.episodes[:60]] == [e.ints for e in trials.episodes]


def test_a_shorter_budget_is_the_start_of_a_longer_session(tmp_path):
    """budget_prefix cuts out exactly the session a smaller budget flies with the same seed."""
    from aerolearn.tuning.exploration import Budget, budget_prefix

    cfg = ExplorationConfig(episodes=50, epsilon=0.5, seed=4)
    long = _run(tmp_path, "long", cfg)
    short = _run(tmp_path, "short", replace(cfg, episodes=20))
    cut = budget_prefix(long.episodes, 20)
    assert [(e.ints, e.grade) for e in cut] == [(e.ints, e.grade) for e in short.episodes]
    assert len(long.table) > len(short.table) > 0  # the cut is not the whole session
    # counting only failed trials: the prefix ends at the 20th failure
    lf = _run(tmp_path, "lf", replace(cfg, budget=Budget.FAILED))
    sf = _run(tmp_path, "sf", replace(cfg, episodes=20, budget=Budget.FAILED))
    cut = budget_prefix(lf.episodes, 20, Budget.FAILED)
    assert [e.ints for e in cut] == [e.ints for e in sf.episodes]
    assert not cut[-1].positive and sum(not e.positive for e in cut) == 20
    with pytest.raises(ValueError, match="no prefix of 60"):
        budget_prefix(long.episodes, 60)


def test_a_shorter_tpe_session_is_the_start_of_a_longer_one(tmp_path):
    pytest.importorskip("optuna")
    from aerolearn.tuning.exploration import budget_prefix

    store = SessionStore(tmp_path / "t.sqlite")
    long = run_tpe_session("long", 40, 3, Toy(), store)
    short = run_tpe_session("short", 25, 3, Toy(), store)
    store.close()
    assert [e.ints for e in budget_prefix(long.episodes, 25)] == [e.ints for e in short.episodes]


def test_store_retries_a_locked_schema_set_up(tmp_path, monkeypatch):
    """Two workers opening a new store at once: 'database is locked' from the WAL switch is retried."""
    import sqlite3

    real, calls = SessionStore._create_schema, []

    def flaky(self):
        calls.append(1)
        if len(calls) <= 2:
            raise sqlite3.OperationalError("database is locked")
        real(self)

    monkeypatch.setattr(SessionStore, "_create_schema", flaky)
    store = SessionStore(tmp_path / "s.sqlite")
    assert len(calls) == 3 and store.open_session("a", {}) == []
    store.close()

    def broken(self):
        raise sqlite3.OperationalError("no such table: x")

    monkeypatch.setattr(SessionStore, "_create_schema", broken)
    with pytest.raises(sqlite3.OperationalError, match="no such table"):
        SessionStore(tmp_path / "t.sqlite")


def test_a_configured_search_space_bounds_every_draw_and_scales_the_weights(tmp_path):
    from aerolearn.config import from_mapping
    from aerolearn.errors import ConfigError
    from aerolearn.tuning.exploration import SearchSpace

    scales = (2.0, 2.0, 2.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0, 1e-4)
    sp = from_mapping(SearchSpace, {"int_low": 1, "int_high": 20, "scales": list(scales)})
    cfg = ExplorationConfig(episodes=80, epsilon=0.5, seed=4, space=sp)
    r = _run(tmp_path, "small", cfg, ev=lambda w, n: (float(w[0]), {}))
    ints = np.array([e.ints for e in r.episodes])
    assert ints.min() >= 1 and ints.max() <= 20 and ints.min() < 10  # below the default's 10
    for e in r.episodes:
        assert np.allclose(e.weights, np.asarray(e.ints) * np.asarray(scales))
    tstore = SessionStore(tmp_path / "t.sqlite")
    try:
        t = run_tpe_session("tpe", 30, 0, lambda w, n: (float(w[0]), {}), tstore, space=sp)
    finally:
        tstore.close()
    assert max(max(e.ints) for e in t.episodes) <= 20
    # the default space leaves stored configurations as they were before it existed; another one
    # is part of the session's identity
    assert "space" not in ExplorationConfig().stored() and "space" in cfg.stored()
    store = SessionStore(tmp_path / "s.sqlite")
    try:
        with pytest.raises(ValueError, match="another configuration"):
            run_session("small", replace(cfg, space=SearchSpace()), Toy(), store)
    finally:
        store.close()
    for bad, name in (
        ({"int_low": 0}, "int_low"),
        ({"scales": [1.0] * 9}, "scales"),
        ({"int_high": 5}, "int_high"),
    ):
        with pytest.raises(ConfigError, match=f"space.{name}"):
            from_mapping(SearchSpace, bad)
