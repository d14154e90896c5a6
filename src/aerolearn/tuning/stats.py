"""Statistics of tuning sessions (issue #22): distinct positive sets, trials to the k-th one,
Kaplan–Meier medians over sessions that never get there, a bootstrap interval of the ratio of
two arms' means, and the exact binomial interval of a pass rate.

A positive *set* is a distinct integer vector of the search space: a session that draws the same
positive vector twice (the neighbourhood of (6.7) rounds back onto its centre) has one set, two
positive episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from aerolearn.config import require
from aerolearn.tuning.exploration import Episode


def distinct_positive(episodes: Sequence[Episode]) -> list[Episode]:
    """The first episode of each distinct positive integer vector, in trial order."""
    seen: set[tuple[int, ...]] = set()
    out = []
    for e in episodes:
        key = tuple(int(v) for v in e.ints)
        if e.positive and key not in seen:
            seen.add(key)
            out.append(e)
    return out


def trials_to(episodes: Sequence[Episode], k: int) -> int | None:
    """Trials (1-based: the trial's index + 1) until the ``k``-th distinct positive set, or None
    if the session never found ``k``."""
    require(k >= 1, "k", "must be >= 1")
    sets = distinct_positive(episodes)
    if len(sets) < k:
        return None
    first = {e.episode: i for i, e in enumerate(episodes)}
    return first[sets[k - 1].episode] + 1


def kaplan_meier_median(times: Sequence[float | None], censored_at: Sequence[float]) -> float:
    """The Kaplan–Meier median of event times, some of them censored (trials).

    ``times[i]`` is session ``i``'s event time, or None where it was censored at
    ``censored_at[i]`` (the session ended first). The median is the first event time where the
    survival estimate falls to 0.5 or below; ``inf`` where it never does (more than half of the
    sessions never got there, as far as they were flown).
    """
    require(len(times) == len(censored_at), "censored_at", "one per session")
    obs = [
        (float(t), True) if t is not None else (float(c), False)
        for t, c in zip(times, censored_at, strict=True)
    ]
    if not obs:
        return math.nan
    surv = 1.0
    at_risk = len(obs)
    for t in sorted({t for t, _ in obs}):
        d = sum(1 for u, ev in obs if u == t and ev)
        c = sum(1 for u, ev in obs if u == t and not ev)
        if d:
            surv *= 1.0 - d / at_risk
            if surv <= 0.5 + 1e-12:
                return t
        at_risk -= d + c
    return math.inf


def bootstrap_ratio(
    a: Sequence[float], b: Sequence[float], n_boot: int = 10000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """The ratio of means ``mean(a) / mean(b)`` and its percentile bootstrap interval.

    Sessions are resampled with replacement within each arm, independently (``n_boot`` times, a
    seeded generator). A resample whose ``b`` mean is 0 gives a ratio of ``inf`` (or ``nan`` for
    0/0, counted as below every other ratio), so the upper bound is ``inf`` where ``b`` is often
    empty.

    Returns
    -------
    (ratio, low, high), dimensionless (``inf`` where ``mean(b)`` is 0)
    """
    require(n_boot >= 100, "n_boot", "must be >= 100")
    require(0 < level < 1, "level", "must be in (0, 1)")
    av, bv = np.asarray(a, float), np.asarray(b, float)
    require(av.size >= 1 and bv.size >= 1, "a", "each arm needs a session")

    def ratio(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.asarray(x / y, float)
        return np.where(np.isnan(r), -np.inf, r)

    point = float(ratio(np.array(av.mean()), np.array(bv.mean())))
    rng = np.random.default_rng(seed)
    ra = av[rng.integers(0, av.size, (n_boot, av.size))].mean(axis=1)
    rb = bv[rng.integers(0, bv.size, (n_boot, bv.size))].mean(axis=1)
    rs = np.sort(ratio(ra, rb))
    alpha = (1.0 - level) / 2.0
    lo = float(rs[math.floor(alpha * n_boot)])
    hi = float(rs[min(n_boot - 1, math.ceil((1.0 - alpha) * n_boot) - 1)])
    return (math.nan if point == -math.inf else point), max(lo, 0.0), hi


def binomial_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper–Pearson) interval of a rate ``k / n``."""
    from scipy.stats import beta

    require(n >= 1 and 0 <= k <= n, "k", "0 <= k <= n, n >= 1")
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi
