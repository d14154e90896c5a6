"""Statistics of tuning sessions (issue #22): distinct sets, trials to the k-th set, Kaplan–Meier
medians, the bootstrap interval of a ratio and the binomial interval of a pass rate."""

import math

import numpy as np
import pytest

from aerolearn.experiments.tuning.sessions import summarize_sessions
from aerolearn.tuning.exploration import Episode, SessionResult
from aerolearn.tuning.stats import (
    binomial_interval,
    bootstrap_ratio,
    distinct_positive,
    kaplan_meier_median,
    trials_to,
)


def _ep(k: int, ints: list[int], grade: float) -> Episode:
    return Episode(k, ints, [float(v) for v in ints], grade, True)


def _session(name: str, rows: list[tuple[list[int], float]]) -> SessionResult:
    return SessionResult(name, [_ep(k, i, g) for k, (i, g) in enumerate(rows)])


A, B, C = [10] * 10, [11] * 10, [12] * 10


def test_a_set_drawn_twice_is_one_distinct_set_and_two_positive_episodes():
    s = _session("s", [(A, 5.0), (B, -100.0), (A, 5.0), (C, 7.0), (B, 6.0), (C, 7.0)])
    assert [e.episode for e in distinct_positive(s.episodes)] == [0, 3, 4]
    assert s.summary()["positive_sets"] == 5 and s.summary()["positive_sets_distinct"] == 3
    summ = summarize_sessions([s, _session("t", [(B, -100.0)] * 6)])
    assert summ["positive_sets_mean"] == 2.5 and summ["positive_sets_distinct_mean"] == 1.5
    assert summ["positive_sets_distinct_max"] == 3 and summ["empty_sessions"] == 1
    # the pooled grades are the distinct sets' (5, 7, 6), not the episodes'
    assert summ["grade_mean"] == pytest.approx(6.0)


def test_trials_to_the_kth_distinct_set():
    s = _session("s", [(B, -100.0), (A, 5.0), (A, 5.0), (C, 7.0)])
    assert trials_to(s.episodes, 1) == 2
    assert trials_to(s.episodes, 2) == 4  # the repeat of A at trial 3 is not a second set
    assert trials_to(s.episodes, 3) is None


def test_kaplan_meier_median_with_censored_sessions():
    # no censoring: the empirical median (the first time the survival reaches 0.5)
    assert kaplan_meier_median([3, 1, 2, 4], [10] * 4) == 2
    # half of the sessions never get there: the survival stays at 0.5 -> that time
    assert kaplan_meier_median([5, None, 7, None], [10] * 4) == 7
    # more than half never get there: not reached
    assert kaplan_meier_median([5, None, None, None], [10] * 4) == math.inf
    # a session censored early leaves the risk set: S(4) = 3/4, S(6) = 3/4 * 1/2 -> 6
    assert kaplan_meier_median([4, None, 6, 8, None], [9, 2, 9, 9, 9]) == 6


def test_summary_gives_kaplan_meier_medians_of_trials_to_the_first_set():
    rows = [[(B, -100.0)] * k + [(A, 5.0)] + [(B, -100.0)] * (9 - k) for k in (0, 3, 5)]
    ss = [_session(f"s{i}", r) for i, r in enumerate(rows)] + [_session("e", [(B, -100.0)] * 10)]
    summ = summarize_sessions(ss, 10)
    assert summ["trials_to_first_median"] == 4  # 1, 4, 6, never
    assert summ["trials_to_5th_median"] == math.inf


def test_bootstrap_ratio_interval():
    rng = np.random.default_rng(1)
    a, b = rng.poisson(10.0, 20), rng.poisson(2.0, 20)
    r, lo, hi = bootstrap_ratio(a, b, seed=3)
    assert r == pytest.approx(a.mean() / b.mean())
    assert lo < r < hi and lo > 2.0 and hi < 10.0
    assert bootstrap_ratio(a, b, seed=3) == (r, lo, hi)  # seeded
    # an arm without any set: the ratio and its upper bound are infinite
    r0, _lo0, hi0 = bootstrap_ratio([1, 2, 0], [0, 0, 0])
    assert r0 == math.inf and hi0 == math.inf
    # equal arms: the interval covers 1
    _, lo1, hi1 = bootstrap_ratio(a, a, seed=0)
    assert lo1 < 1.0 < hi1


def test_binomial_interval_is_clopper_pearson():
    lo, hi = binomial_interval(1, 300)
    assert lo == pytest.approx(8.44e-5, rel=1e-2) and hi == pytest.approx(0.01843, rel=1e-2)
    assert binomial_interval(0, 10)[0] == 0.0 and binomial_interval(10, 10)[1] == 1.0
