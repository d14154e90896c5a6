"""The difficulty of the tuning problem, calibrated on random draws alone (issue #22).

Random weight sets (the draws of random search, ``eps = 1``) fly the three modes to their ends at
``N_w = 0`` and every one of their 39 criteria (3 modes x 13, :func:`episode_criteria`) is kept.
A draw passes Table 6.1 scaled by a uniform factor ``kappa`` iff each criterion is within
``kappa`` times its tolerance, that is iff its *worst ratio*

    ``r = max over the 39 criteria of value / Table 6.1 tolerance``

is at most ``kappa``. So the pass rate ``p0(kappa)`` of random search is the empirical
distribution function of the draws' worst ratios, known for every ``kappa`` without flying again.
Under the decay (6.8) a set of worst ratio ``r`` stays positive while
``kappa exp(-N_w / decay) >= r``: the best draw caps a session near
``N_w = -decay ln(r_min / kappa)`` sets (:func:`cap_sets`).

The rule that fixes ``kappa`` is declared before any benchmark: the ``k``-th smallest worst
ratio with ``k = max(1, ceil(target K))`` of ``K`` draws, taken halfway (geometrically) to the
next one, so that exactly ``k / K`` of the draws pass (:func:`choose_kappa`).
"""

from __future__ import annotations

import math

import numpy as np

from aerolearn.config import require
from aerolearn.tuning.episodes import MODES
from aerolearn.tuning.grading import CRITERIA, TABLE_6_1

#: Table 6.1 as a (3, 13) array in :data:`~aerolearn.tuning.episodes.MODES` order
TABLE = np.array([TABLE_6_1[m] for m in MODES], dtype=float)

#: "mode.criterion" labels of the 39 criteria, in (3, 13) order
LABELS: tuple[str, ...] = tuple(f"{m.value}.{c}" for m in MODES for c in CRITERIA)


def worst_ratios(values: np.ndarray) -> np.ndarray:
    """Each draw's worst criterion as a multiple of its Table 6.1 tolerance (dimensionless).

    Parameters
    ----------
    values : (K, 3, 13) criteria (non-finite: a flight that did not finish)

    Returns
    -------
    (K,) worst ratios (``inf`` for a draw with a non-finite criterion)
    """
    v = np.asarray(values, float)
    require(v.ndim == 3 and v.shape[1:] == TABLE.shape, "values", "must be (K, 3, 13)")
    r = np.where(np.isfinite(v), v, np.inf) / TABLE
    return np.max(r.reshape(r.shape[0], -1), axis=1) if r.shape[0] else np.zeros(0)


def pass_rate(ratios: np.ndarray, kappa: float | np.ndarray) -> np.ndarray | float:
    """``p0(kappa)``: the fraction of draws within ``kappa`` times Table 6.1."""
    r = np.asarray(ratios, float)
    k = np.asarray(kappa, float)
    out = np.mean(r[None, :] <= k.reshape(-1, 1), axis=1)
    return float(out[0]) if k.ndim == 0 else out


def choose_kappa(ratios: np.ndarray, target: float) -> float:
    """The pre-declared rule: the ``k``-th smallest worst ratio, ``k = max(1, ceil(target K))``,
    moved halfway (geometric mean) to the ``k+1``-th, so that ``p0 = k / K`` exactly (``inf`` if
    fewer than ``k`` draws have a finite ratio).
    """
    require(0 < target < 1, "target_p0", "must be in (0, 1)")
    r = np.sort(np.asarray(ratios, float))
    require(r.size >= 1, "ratios", "needs at least one draw")
    k = max(1, math.ceil(target * r.size - 1e-9))
    if k > r.size or not math.isfinite(r[k - 1]):
        return math.inf
    nxt = r[k] if k < r.size else math.inf
    if not math.isfinite(nxt):
        return float(r[k - 1] * 1.01)
    return float(math.sqrt(r[k - 1] * nxt))


def cap_sets(ratios: np.ndarray, kappa: float, decay: float = 50.0) -> float:
    """The decay cap (6.8) that the best draw implies at ``kappa``: ``-decay ln(r_min / kappa)``
    sets (negative where no draw passes)."""
    r_min = float(np.min(np.asarray(ratios, float)))
    if not math.isfinite(r_min):
        return -math.inf
    return -decay * math.log(r_min / kappa)


def rejections(values: np.ndarray, kappa: float) -> np.ndarray:
    """The fraction of draws each criterion rejects at ``kappa`` (beyond ``kappa`` times its
    tolerance, or non-finite), (3, 13)."""
    v = np.asarray(values, float)
    if v.shape[0] == 0:
        return np.zeros(TABLE.shape)
    bad = ~(np.where(np.isfinite(v), v, np.inf) <= kappa * TABLE[None])
    return np.mean(bad, axis=0)


def sole_rejections(values: np.ndarray, kappa: float) -> np.ndarray:
    """The fraction of draws that only this criterion rejects at ``kappa`` (3, 13): those it alone
    keeps from passing."""
    v = np.asarray(values, float)
    if v.shape[0] == 0:
        return np.zeros(TABLE.shape)
    bad = ~(np.where(np.isfinite(v), v, np.inf) <= kappa * TABLE[None])
    only = bad & (bad.reshape(bad.shape[0], -1).sum(axis=1) == 1)[:, None, None]
    return np.mean(only, axis=0)
