"""Estimation metrics of a run: each estimate's error against the truth and how long it sat at a
bound (after a transient)."""

from __future__ import annotations

import math

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.experiments.windows import BOUND_TOL, Window, _f, _select
from aerolearn.log import Log


def _estimate_names(log: Log) -> list[str]:
    if log.estimate.ndim < 2 or log.estimate.shape[1] == 0:
        return []
    return list(log.meta.get("estimate_names", []))


def _after_transient(log: Log, window: Window, transient_s: float) -> Log:
    if not (isinstance(transient_s, int | float) and transient_s >= 0):
        raise ConfigError(f"transient_s: must be >= 0, got {transient_s!r}")
    sub = _select(log, window)
    out = sub.window(float(sub.t[0]) + float(transient_s), np.inf)
    if len(out) == 0:
        raise ConfigError(f"transient_s: {transient_s} s leaves no samples in the window")
    return out


def estimation_error_mean(
    log: Log, name: str, window: Window = None, transient_s: float = 0.0
) -> float:
    """Mean absolute error of ``log.estimate_of(name)`` vs ``log.truth_of(name)``.

    Samples in the first ``transient_s`` s of the window are skipped, and so are samples where the
    estimate is not finite (the estimator not yet running). Units of the parameter (kg, N, ...);
    NaN if no sample remains.
    """
    if name not in _estimate_names(log):
        raise ConfigError(f"name: {name!r} is not an estimate of this log ({_estimate_names(log)})")
    if name not in list(log.meta.get("truth_names", [])):
        raise ConfigError(f"name: {name!r} has no truth column in this log")
    sub = _after_transient(log, window, transient_s)
    e = sub.estimate_of(name) - sub.truth_of(name)
    e = e[np.isfinite(e)]
    return _f(np.mean(np.abs(e))) if e.size else math.nan


def estimate_at_bound_fraction(
    log: Log, name: str, window: Window = None, transient_s: float = 0.0, tol: float = BOUND_TOL
) -> float | None:
    """Fraction of (finite) samples where the estimate ``name`` sits at a bound.

    Bounds come from ``log.meta["estimate_bounds"][name] = [lo, hi]``; an estimate is at a bound
    when within ``tol * (hi - lo)`` of it (or beyond; ``tol * max(1, |bound|)`` for a one-sided
    range), relative so that parameters of any scale (``K_tau ~ 3e-7 N m s^2``) are judged alike.
    None if the log has no such bounds.
    """
    bounds = log.meta.get("estimate_bounds", {}) or {}
    if name not in bounds:
        return None
    try:
        lo_raw, hi_raw = bounds[name]
    except (TypeError, ValueError):
        raise ConfigError(f"meta.estimate_bounds.{name}: expected [lo, hi]") from None
    lo = -math.inf if lo_raw is None else float(lo_raw)
    hi = math.inf if hi_raw is None else float(hi_raw)
    if name not in _estimate_names(log):
        raise ConfigError(f"name: {name!r} is not an estimate of this log ({_estimate_names(log)})")
    x = _after_transient(log, window, transient_s).estimate_of(name)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    if math.isfinite(hi - lo):
        eps_lo = eps_hi = tol * (hi - lo)
    else:
        eps_lo = tol * max(1.0, abs(lo)) if math.isfinite(lo) else 0.0
        eps_hi = tol * max(1.0, abs(hi)) if math.isfinite(hi) else 0.0
    return _f(np.mean((x <= lo + eps_lo) | (x >= hi - eps_hi)))


def estimation_summary(
    log: Log, window: Window = None, transient_s: float = 0.0
) -> dict[str, dict[str, float | None]]:
    """Per estimated parameter: ``mae`` (None without a truth column) and ``at_bound_fraction``."""
    out: dict[str, dict[str, float | None]] = {}
    truths = set(log.meta.get("truth_names", []))
    for name in _estimate_names(log):
        out[name] = {
            "mae": estimation_error_mean(log, name, window, transient_s)
            if name in truths
            else None,
            "at_bound_fraction": estimate_at_bound_fraction(log, name, window, transient_s),
        }
    return out
