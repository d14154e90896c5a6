"""Run metrics as pure functions of a :class:`~aerolearn.log.Log`.

Every metric reads the *true* state (``log.state``), never the measurement (which may contain NaN
dropouts), and takes an optional evaluation ``window = (t0, t1)`` in s selecting the rows with
``t0 <= t < t1`` (``None``: the whole run). Results are plain Python floats, ints, lists and dicts,
ready for JSON. A non-finite true state (a diverged run) propagates as NaN rather than being
hidden.

:func:`summary` gives the standard per-run dict, :func:`aggregate` combines repeats.
:func:`reliability` gives what a report must not hide: how long each estimate sat at a bound,
and each solver's fallbacks, failures and solve time against its period;
:func:`reliability_notes` turns them into plain sentences.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from aerolearn.errors import ConfigError
from aerolearn.interfaces import Reference
from aerolearn.log import Log

Window = tuple[float, float] | None

#: default tolerance of :func:`constraint_violations` (in the command's units)
BOUND_TOL = 1e-6

#: a report's notes warn when an estimate sits at a bound for more than this fraction of a flight
AT_BOUND_WARN = 0.05

#: status codes of :class:`aerolearn.ocp.info.SolveStatus` whose solution may be applied
_OK_CODES = (0.0, 1.0)


# ------------------------------------------------------------------------------------------ helpers
def improvement_pct(base: Any, learned: Any) -> Any:
    """How much smaller ``learned`` is than ``base``, in %: ``100 (base - learned) / base``.

    The one improvement figure of the reports (a learned controller's error against its
    baseline's; the units of the two cancel). Arrays (e.g. a sweep's grid) are taken elementwise
    as they are; for scalars the result is None when either value is missing (None) or ``base``
    is not positive (no relative improvement can be stated).
    """
    if isinstance(base, np.ndarray) or isinstance(learned, np.ndarray):
        b, x = np.asarray(base, dtype=float), np.asarray(learned, dtype=float)
        return 100.0 * (b - x) / b
    if base is None or learned is None or not base > 0:
        return None
    return 100.0 * (float(base) - float(learned)) / float(base)


def _select(log: Log, window: Window) -> Log:
    if window is None:
        sub = log
    else:
        try:
            t0, t1 = (float(v) for v in window)
        except (TypeError, ValueError):
            raise ConfigError(f"window: expected (t0, t1) in s, got {window!r}") from None
        if not t0 < t1:
            raise ConfigError(f"window: need t0 < t1, got ({t0}, {t1})")
        sub = log.window(t0, t1)
    if len(sub) == 0:
        raise ConfigError(f"window: no log samples in {window!r}")
    return sub


def _err(log: Log) -> np.ndarray:
    return log.pos - log.ref_pos


def _f(x: Any) -> float:
    return float(x)


# --------------------------------------------------------------------------------- tracking errors
def euclidean_error_mean_m(log: Log, window: Window = None) -> float:
    """Mean of ``||p(t) - p_ref(t)||`` over the window, m."""
    sub = _select(log, window)
    return _f(np.mean(np.linalg.norm(_err(sub), axis=1)))


def euclidean_error(log: Log) -> np.ndarray:
    """The Euclidean error ``||p(t) - p_ref(t)||`` per sample, (n,) m (for plots)."""
    return np.linalg.norm(_err(log), axis=1)


def z_error_mean_m(log: Log, window: Window = None) -> float:
    """Mean of ``|z(t) - z_ref(t)|`` over the window, m."""
    sub = _select(log, window)
    return _f(np.mean(np.abs(_err(sub)[:, 2])))


def abs_error_mean_m(log: Log, window: Window = None) -> list[float]:
    """Per-axis mean absolute error ``[mean|e_x|, mean|e_y|, mean|e_z|]``, m."""
    sub = _select(log, window)
    return [_f(v) for v in np.mean(np.abs(_err(sub)), axis=0)]


def _dedup(path: np.ndarray) -> np.ndarray:
    path = path[np.all(np.isfinite(path), axis=1)]
    if len(path) == 0:
        raise ConfigError("reference path: no finite reference positions")
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(path, axis=0)) > 1e-12, axis=1)
    return path[keep]


def _segment_distance(Q: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Row-wise distance of points ``Q`` to segments ``[A, B]`` (all (k, 3)), m."""
    AB = B - A
    L2 = np.einsum("ij,ij->i", AB, AB)
    s = np.clip(np.einsum("ij,ij->i", Q - A, AB) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    return np.linalg.norm(Q - A - s[:, None] * AB, axis=1)


def distance_to_polyline(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline through ``path`` (exact, point-to-segment), m.

    A k-d tree over the vertices prunes the segments: with ``d_v`` the distance to the nearest
    vertex and ``l_max`` the longest segment, the closest segment has an endpoint within
    ``d_v + l_max / 2``, so only segments adjacent to those vertices are measured. Long segments
    are subdivided first (same geometry) to keep that radius small.

    Parameters
    ----------
    points : (n, 3) query points, m
    path : (m, 3) polyline vertices, m (a single vertex is a point)

    Returns
    -------
    (n,) distances, m (NaN for non-finite points)
    """
    P = np.asarray(points, dtype=float)
    V = _dedup(np.asarray(path, dtype=float))
    out = np.full(len(P), np.nan)
    ok = np.all(np.isfinite(P), axis=1)
    if len(V) == 1:
        out[ok] = np.linalg.norm(P[ok] - V[0], axis=1)
        return out
    if not np.any(ok):
        return out
    Q = P[ok]
    seg = np.linalg.norm(np.diff(V, axis=0), axis=1)
    h = max(2.0 * float(np.median(seg)), float(np.sum(seg)) / 200_000)
    pieces = np.maximum(1, np.ceil(seg / h).astype(int))
    if np.any(pieces > 1):  # subdivide long segments (the polyline is unchanged)
        frac = [np.arange(k) / k for k in pieces]
        V = np.vstack(
            [a + f[:, None] * (b - a) for a, b, f in zip(V[:-1], V[1:], frac, strict=True)]
            + [V[-1:]]
        )
        seg = np.linalg.norm(np.diff(V, axis=0), axis=1)
    tree = cKDTree(V)
    d_v, _ = tree.query(Q)
    balls = tree.query_ball_point(Q, d_v + 0.5 * float(seg.max()) + 1e-12, return_sorted=False)
    counts = np.fromiter((len(b) for b in balls), dtype=int, count=len(balls))
    verts = np.fromiter(itertools.chain.from_iterable(balls), dtype=int, count=int(counts.sum()))
    Qr = np.repeat(Q, counts, axis=0)  # grouped by query, each group non-empty
    m = len(V) - 1  # segments j = [V_j, V_j+1]; vertex i touches segments i - 1 and i
    before, after = np.clip(verts - 1, 0, m - 1), np.clip(verts, 0, m - 1)
    d = np.minimum(
        _segment_distance(Qr, V[before], V[before + 1]),
        _segment_distance(Qr, V[after], V[after + 1]),
    )
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out[ok] = np.minimum(np.minimum.reduceat(d, starts), d_v)
    return out


def reference_path(log: Log, reference: Reference | None = None, dt: float = 0.01) -> np.ndarray:
    """The reference path of the whole run as polyline vertices, (m, 3) m.

    From ``reference`` sampled every ``dt`` s over ``[t_0, t_end]`` of the log when given,
    otherwise the logged ``ref_pos`` of every row (the polyline interpolates between samples).
    """
    if reference is None:
        return np.asarray(log.ref_pos, dtype=float)
    if not dt > 0:
        raise ConfigError(f"dt: must be > 0, got {dt!r}")
    t0, t1 = float(log.t[0]), float(log.t[-1])
    n = max(2, math.ceil((t1 - t0) / dt) + 1)
    return reference.evaluate(np.linspace(t0, t1, n)).pos


def path_error_mean_m(
    log: Log, window: Window = None, reference: Reference | None = None, dt: float = 0.01
) -> float:
    """Mean distance to the closest point of the reference path, m (thesis Remark 8).

    The path is the reference's positions over the *whole* run (not only the window), joined into a
    polyline (see :func:`reference_path`); the mean is over the window's samples. Because the
    current reference point is on the path, ``path_error_mean_m <= euclidean_error_mean_m``.
    Consecutive samples are joined by straight segments, so a step reference (sequential
    setpoints) counts the straight line between two setpoints as part of its path.

    Parameters
    ----------
    log : the run
    window : (t0, t1), s
    reference : if given, the path is this reference sampled every ``dt`` s instead of the logged
        ``ref_pos``
    dt : sampling step of ``reference``, s
    """
    sub = _select(log, window)
    d = distance_to_polyline(sub.pos, reference_path(log, reference, dt))
    if reference is not None:  # the logged reference point is on the path too
        d = np.minimum(d, np.linalg.norm(_err(sub), axis=1))
    return _f(np.mean(d))


# ----------------------------------------------------------------------------------- constraints
def _bounds(log: Log, key: str, fill: float) -> np.ndarray:
    m = log.command.shape[1]
    raw = log.meta.get(key)
    if raw is None:
        return np.full(m, fill)
    vals = np.array([fill if v is None else float(v) for v in raw], dtype=float)
    if vals.shape != (m,):
        raise ConfigError(f"meta.{key}: expected {m} bounds, got {len(vals)}")
    return vals


def constraint_violations(
    log: Log, window: Window = None, tol: float = BOUND_TOL
) -> dict[str, Any]:
    """Commands outside ``[meta["command_lower"], meta["command_upper"]]``.

    Parameters
    ----------
    log : the run (missing bounds, or ``None`` entries, mean unbounded)
    window : (t0, t1), s
    tol : tolerance in the command's units

    Returns
    -------
    dict
        ``count``: number of command entries (sample × channel) beyond a bound by more than
        ``tol``; ``worst``: the largest excess over a bound (0.0 if none), in the command's units;
        ``nonfinite``: number of NaN/inf command entries (not counted as violations).
    """
    sub = _select(log, window)
    lo = _bounds(sub, "command_lower", -np.inf)
    hi = _bounds(sub, "command_upper", np.inf)
    u = np.asarray(sub.command, dtype=float)
    finite = np.isfinite(u)
    with np.errstate(invalid="ignore"):
        excess = np.where(finite, np.maximum(lo - u, u - hi), -np.inf)
    bad = excess > tol
    worst = float(np.max(excess[bad])) if np.any(bad) else 0.0
    return {"count": int(np.sum(bad)), "worst": worst, "nonfinite": int(np.sum(~finite))}


# ---------------------------------------------------------------------------------------- solver
def solve_time_ms(log: Log, window: Window = None) -> dict[str, float] | None:
    """Median, 99th percentile and maximum of ``ctrl/solve_time_ms`` (ms); None if not logged.

    Non-finite entries (steps without a solve) are ignored.
    """
    if "solve_time_ms" not in log.ctrl:
        return None
    x = np.asarray(_select(log, window).ctrl["solve_time_ms"], dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    return {
        "median": _f(np.median(x)),
        "p99": _f(np.percentile(x, 99.0)),
        "max": _f(np.max(x)),
    }


def _ran(log: Log) -> np.ndarray:
    """Rows at which the controller ran a step (not skipped while it was busy, see
    :mod:`aerolearn.sim.runner`): a skipped row's controller info is NaN, no failure."""
    skipped = log.ctrl.get("compute_skipped")
    if skipped is None:
        return np.ones(len(log), dtype=bool)
    return ~(np.asarray(skipped, dtype=float) > 0.5)


def solver_failures(log: Log, window: Window = None) -> int | None:
    """Number of steps with ``ctrl/status != 0`` (NaN counts as a failure); None if not logged.

    Rows at which the controller did not run (busy with an earlier step) are not steps."""
    if "status" not in log.ctrl:
        return None
    sub = _select(log, window)
    s = np.asarray(sub.ctrl["status"], dtype=float)[_ran(sub)]
    return int(np.sum(~(s == 0)))


def compute_summary(log: Log, window: Window = None) -> dict[str, Any] | None:
    """How long the controller's steps took and how late their commands applied.

    Returns
    -------
    dict or None (a log without the runner's timing columns)
        ``mode`` (``declared``/``realtime``, :class:`~aerolearn.interfaces.ComputeTiming`),
        ``declared_ms`` (the declared latency, ms), ``median_ms``, ``p99_ms``, ``max_ms``
        (measured wall time of ``controller.step`` less its off-loop wait, ms; None where no
        step was timed), ``late_per_1000`` (per 1,000 controller events: steps whose command
        applied more than one controller period after their measurement, plus events skipped
        because the controller was still busy), ``skipped_events``, ``period_ms`` (one
        controller period, ms).
    """
    if "compute_latency_ms" not in log.ctrl:
        return None
    sub = _select(log, window)
    meta = log.meta.get("compute") or {}
    rate = log.meta.get("controller_rate_hz")
    period = meta.get("period_ms", 1e3 / float(rate) if rate else math.nan)
    ms = np.asarray(sub.ctrl.get("compute_ms", np.full(len(sub), np.nan)), dtype=float)
    ms = ms[np.isfinite(ms)]
    lat = np.asarray(sub.ctrl["compute_latency_ms"], dtype=float)
    skipped = int(np.sum(~_ran(sub)))
    late = int(np.sum(lat[np.isfinite(lat)] > period + 1e-9)) + skipped
    return {
        "mode": meta.get("mode"),
        "declared_ms": meta.get("declared_ms"),
        "median_ms": _f(np.median(ms)) if ms.size else None,
        "p99_ms": _f(np.percentile(ms, 99.0)) if ms.size else None,
        "max_ms": _f(np.max(ms)) if ms.size else None,
        "late_per_1000": _per_1000(late, len(sub)),
        "skipped_events": skipped,
        "period_ms": _f(period),
    }


# ------------------------------------------------------------------------------------ estimation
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


# ----------------------------------------------------------------------------------- reliability
def _solver_columns(log: Log) -> dict[str, tuple[Mapping[str, np.ndarray], str, float | None]]:
    """Solver name -> (columns, key prefix, period in ms) for every solver the log shows.

    ``controller`` and ``estimator`` read the unprefixed ``status``/``fallback``/``solve_time_ms``
    columns of ``ctrl``/``est``; a prefixed column (``h_status``, ``l_solve_time_ms``: the cascade's
    two NMPCs) is a sub-solver ``controller:h``.
    """
    rate_c = log.meta.get("controller_rate_hz")
    rate_e = log.meta.get("estimator_rate_hz")
    out: dict[str, tuple[Mapping[str, np.ndarray], str, float | None]] = {}
    for src, cols, rate in (("controller", log.ctrl, rate_c), ("estimator", log.est, rate_e)):
        period = 1e3 / float(rate) if rate else None
        prefixes = {""}
        for k in cols:
            for suffix in ("_status", "_solve_time_ms", "_fallback"):
                if k.endswith(suffix) and k != suffix[1:]:
                    prefixes.add(k[: -len(suffix)] + "_")
        for pre in sorted(prefixes):
            if any(pre + key in cols for key in ("status", "fallback", "solve_time_ms")):
                name = src if not pre else f"{src}:{pre[:-1]}"
                out[name] = (cols, pre, period)
    return out


def _per_1000(count: int, steps: int) -> float:
    return 1000.0 * count / steps if steps else math.nan


def solver_reliability(log: Log, window: Window = None) -> dict[str, dict[str, Any]]:
    """Per solver: fallbacks, failures and solve time against its period.

    A step is a log row (the controller's rate). The estimator's columns hold its latest update
    sampled at that rate, so its counts are per 1,000 *logged* steps and rows before its first
    update are not counted. A failure is a ``status`` whose solution may not be applied (neither
    success nor an iteration limit; NaN counts); a fallback is a step with ``fallback = 1``.

    Returns
    -------
    dict
        solver name (``controller``, ``controller:h``, ``estimator``, ...) -> ``steps``,
        ``failures``, ``failures_per_1000``, ``fallbacks``, ``fallbacks_per_1000`` (None where
        not logged), ``solve_time_p99_ms``, ``period_ms`` (one control or estimator period),
        ``resets`` and ``rejected_fraction`` where the estimator gates its samples,
        ``solve_time_p99_over_period`` and ``solve_time_overruns`` (steps slower than the period) where timed;
        ``budget_overruns`` and ``budget_overruns_per_1000`` where the solver has a time budget
        (``overrun`` column: a solve over its budget, whose fallback command was delivered; each
        is also a fallback).
    """
    sub = _select(log, window)
    out: dict[str, dict[str, Any]] = {}
    for name, (_, pre, period) in _solver_columns(sub).items():
        cols = sub.ctrl if name.startswith("controller") else sub.est
        rows = _ran(sub) if name.startswith("controller") else np.ones(len(sub), dtype=bool)
        if name.startswith("estimator") and cols:
            seen = np.zeros(len(sub), dtype=bool)
            for v in cols.values():
                seen |= np.isfinite(np.asarray(v, dtype=float))
            rows = np.cumsum(seen) > 0
        steps = int(np.sum(rows))
        rec: dict[str, Any] = {"steps": steps, "period_ms": period}
        if pre + "status" in cols:
            st = np.asarray(cols[pre + "status"], dtype=float)[rows]
            fails = int(np.sum(~np.isin(st, _OK_CODES)))
            rec |= {"failures": fails, "failures_per_1000": _per_1000(fails, steps)}
        else:
            rec |= {"failures": None, "failures_per_1000": None}
        if pre + "fallback" in cols:
            fb = np.asarray(cols[pre + "fallback"], dtype=float)[rows]
            n_fb = int(np.sum(fb > 0.5))
            rec |= {"fallbacks": n_fb, "fallbacks_per_1000": _per_1000(n_fb, steps)}
        else:
            rec |= {"fallbacks": None, "fallbacks_per_1000": None}
        if pre + "overrun" in cols:  # a solve over its time budget: the fallback was delivered
            ov = np.asarray(cols[pre + "overrun"], dtype=float)[rows]
            n_ov = int(np.sum(ov > 0.5))
            rec |= {"budget_overruns": n_ov, "budget_overruns_per_1000": _per_1000(n_ov, steps)}
        if pre + "resets" in cols:  # estimator gating (a cumulative count)
            r = np.asarray(cols[pre + "resets"], dtype=float)[rows]
            rec["resets"] = int(np.nanmax(r)) if np.any(np.isfinite(r)) else 0
        if pre + "rejected" in cols:
            rj = np.asarray(cols[pre + "rejected"], dtype=float)[rows]
            rec["rejected_fraction"] = _f(np.mean(rj > 0.5)) if steps else math.nan
        if pre + "solve_time_ms" in cols:
            tm = np.asarray(cols[pre + "solve_time_ms"], dtype=float)[rows]
            tm = tm[np.isfinite(tm)]
            p99 = _f(np.percentile(tm, 99.0)) if tm.size else math.nan
            rec["solve_time_p99_ms"] = p99
            rec["solve_time_p99_over_period"] = p99 / period if period else None
            rec["solve_time_overruns"] = int(np.sum(tm > period)) if period else None
        out[name] = rec
    return out


def reliability(log: Log, window: Window = None) -> dict[str, Any]:
    """What a report must show of one run: saturation of estimates and solver health.

    Returns
    -------
    dict
        ``at_bound_fraction``: per estimated parameter, the fraction of the (finite) samples at a
        bound (see :func:`estimate_at_bound_fraction`; None when the log records no bounds for it);
        ``solvers``: :func:`solver_reliability`.
    """
    return {
        "at_bound_fraction": {
            name: estimate_at_bound_fraction(log, name, window) for name in _estimate_names(log)
        },
        "solvers": solver_reliability(log, window),
    }


def flat_reliability(rel: Mapping[str, Any]) -> dict[str, Any]:
    """Flatten a :func:`reliability` dict, or the ``reliability.*`` metrics of :func:`aggregate`
    (worst repeat: the largest value), into ``{dotted key: value}``."""
    if "metrics" in rel:  # aggregated over repeats
        flat: dict[str, Any] = {}
        for k, v in rel["metrics"].items():
            if not k.startswith("reliability.") or not isinstance(v, Mapping):
                continue
            vals = [x for x in v.get("values", []) if _is_num(x) and not math.isnan(x)]
            flat[k[len("reliability.") :]] = max(vals) if vals else None
        return flat
    return _flatten(rel)


def reliability_notes(
    label: str, rel: Mapping[str, Any], at_bound_warn: float = AT_BOUND_WARN
) -> list[str]:
    """Plain sentences for a report: each estimate at a bound for more than ``at_bound_warn`` of
    the flight, each solver that fell back or failed, and each p99 solve time above its period.

    ``rel`` is a :func:`reliability` dict, or an aggregated run of :func:`aggregate` (then each
    figure is its worst repeat's).
    """
    flat = flat_reliability(rel)
    notes: list[str] = []
    for k, v in flat.items():
        if k.startswith("at_bound_fraction.") and _is_num(v) and v > at_bound_warn:
            notes.append(
                f"{label}: the estimate of {k.split('.', 1)[1]} sat at a bound for "
                f"{100 * v:.1f} % of the flight (warning above {100 * at_bound_warn:g} %): the "
                "bounds did not cover what the flight needed, so the estimate and the control "
                "that used it are not to be trusted there."
            )
    solvers = sorted({k.split(".")[1] for k in flat if k.startswith("solvers.")})
    for s in solvers:

        def g(key: str, s: str = s) -> Any:
            return flat.get(f"solvers.{s}.{key}")

        fb, fails = g("fallbacks"), g("failures")
        if _is_num(fb) and fb > 0:
            notes.append(
                f"{label}: the {s} fell back {int(fb)} times "
                f"({g('fallbacks_per_1000'):.1f} per 1,000 steps) instead of applying its solution."
            )
        if _is_num(fails) and fails > 0:
            notes.append(
                f"{label}: the {s}'s solver failed on {int(fails)} steps "
                f"({g('failures_per_1000'):.1f} per 1,000 steps)."
            )
        ov = g("budget_overruns")
        if _is_num(ov) and ov > 0:
            notes.append(
                f"{label}: the {s} overran its solve-time budget on {int(ov)} steps "
                f"({g('budget_overruns_per_1000'):.1f} per 1,000 steps); each time the fallback "
                "command was delivered instead of the late solution."
            )
        resets, rej = g("resets"), g("rejected_fraction")
        if _is_num(resets) and resets > 0:
            notes.append(
                f"{label}: the {s} reset {int(resets)} times (outliers in a row or a stale "
                "window); the controller flew its nominal parameters until the window refilled."
            )
        if _is_num(rej) and rej > 0:
            notes.append(
                f"{label}: {100 * rej:.1f} % of the logged {s} samples were rejected as outliers."
            )
        p99, per = g("solve_time_p99_ms"), g("period_ms")
        if _is_num(p99) and _is_num(per) and p99 > per:
            notes.append(
                f"{label}: the {s}'s p99 solve time {p99:.2f} ms exceeds its period "
                f"{per:.2f} ms ({int(g('solve_time_overruns') or 0)} steps overran): in real time it would "
                "miss its deadline."
            )
    return notes


#: CPU share of the flying thread below which a wall-clock overrun is put down to the machine
LOADED_CPU_SHARE = 0.8


def machine_load_note(label: str, meta: dict[str, Any]) -> str | None:
    """Whether ``label``'s wall-clock overruns were the machine's load, from ``meta["machine"]``.

    The runner records the share of the flight's wall time that the flying thread had a CPU
    (``cpu_share``), the machine's 1-minute load average at the start and end and the number of
    CPUs. A share below :data:`LOADED_CPU_SHARE` means the thread waited for a core that other
    processes held: the overruns are (at least partly) the machine's load, and the same flight on
    an idle machine would overrun less. None where the log has no such record.
    """
    m = meta.get("machine") or {}
    if not _is_num(m.get("cpu_share")):
        return None
    share = float(m["cpu_share"])
    loads = [v for v in m.get("load_average") or [] if _is_num(v)]
    cpus = m.get("cpus")
    load = (
        f"load average {max(loads):.1f} on {cpus} CPUs"
        if loads and cpus
        else "no load average recorded"
    )
    if share < LOADED_CPU_SHARE:
        return (
            f"{label}: the machine was loaded during this run ({load}): the flying thread had a "
            f"CPU for {100 * share:.0f} % of the wall time, so part of the wall-clock overruns is "
            "the machine's load, not the solver's own time; rerun on an idle machine to time it."
        )
    return (
        f"{label}: the flying thread had a CPU for {100 * share:.0f} % of the wall time ({load}): "
        "the wall-clock overruns are the solver's own time, not the machine's load."
    )


# --------------------------------------------------------------------------------------- summary
def summary(
    log: Log,
    window: Window = None,
    reference: Reference | None = None,
    transient_s: float = 0.0,
) -> dict[str, Any]:
    """The standard per-run metrics dict (JSON-ready).

    Keys: ``euclidean_error_mean_m``, ``path_error_mean_m``, ``z_error_mean_m``,
    ``abs_error_mean_m`` ([x, y, z]), ``constraint_violations`` ({count, worst, nonfinite}),
    ``exit_status`` (``log.meta["exit_status"]``, None if absent), ``n_samples``, ``window``
    ([t0, t1] actually covered, s); where logged, ``solve_time_ms`` ({median, p99, max}) and
    ``solver_failures``; where the log has estimates, ``estimation`` (see
    :func:`estimation_summary`, after ``transient_s`` s); ``reliability`` (see
    :func:`reliability`, over the window without the transient); where the runner timed the
    controller, ``compute`` (see :func:`compute_summary`: mode, declared and measured step times
    in ms, late commands per 1,000 events, skipped events, the period in ms).

    Parameters
    ----------
    log : the run
    window : (t0, t1), s
    reference : optional reference for a densely sampled path (see :func:`path_error_mean_m`)
    transient_s : estimation transient skipped at the start of the window, s
    """
    sub = _select(log, window)
    out: dict[str, Any] = {
        "euclidean_error_mean_m": euclidean_error_mean_m(log, window),
        "path_error_mean_m": path_error_mean_m(log, window, reference),
        "z_error_mean_m": z_error_mean_m(log, window),
        "abs_error_mean_m": abs_error_mean_m(log, window),
        "constraint_violations": constraint_violations(log, window),
        "exit_status": log.meta.get("exit_status"),
        "n_samples": len(sub),
        "window": [float(sub.t[0]), float(sub.t[-1])],
    }
    st = solve_time_ms(log, window)
    if st is not None:
        out["solve_time_ms"] = st
    fails = solver_failures(log, window)
    if fails is not None:
        out["solver_failures"] = fails
    if _estimate_names(log):
        # a run that ended (crashed, flew away) within the transient has no estimation figures
        late = sub.window(float(sub.t[0]) + float(transient_s), np.inf) if len(sub) else sub
        out["estimation"] = estimation_summary(log, window, transient_s) if len(late) else None
    out["reliability"] = reliability(log, window)
    comp = compute_summary(log, window)
    if comp is not None:
        out["compute"] = comp
    return out


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)


def _flatten_records(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """:func:`_flatten`, and a list of tables (``mass_check_3s_after_drops``: one table per
    check) becomes one entry per index and field, ``key.0.rel_error``, ``key.1.rel_error``..."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten_records(v, key + "."))
        elif isinstance(v, list | tuple) and v and all(isinstance(x, Mapping) for x in v):
            for i, x in enumerate(v):
                out.update(_flatten_records(x, f"{key}.{i}."))
        else:
            out[key] = v
    return out


def _aggregate_values(vals: list[Any]) -> dict[str, Any]:
    """One metric over the repeats (None where a repeat lacks it): see :func:`aggregate`."""
    present = [v for v in vals if v is not None]
    if not present:
        return {"values": vals, "mean": None, "std": None}
    if all(_is_num(v) for v in present):
        arr = np.asarray(present, dtype=float)
        return {
            "values": [
                None if v is None else (int(v) if isinstance(v, int | np.integer) else float(v))
                for v in vals
            ],
            "mean": _f(np.mean(arr)),
            "std": _f(np.std(arr, ddof=1)) if arr.size > 1 else 0.0,
        }
    if all(isinstance(v, list | tuple) and all(_is_num(x) for x in v) for v in present):
        values = [None if v is None else [float(x) for x in v] for v in vals]
        if len({len(v) for v in present}) == 1:
            arr = np.asarray(present, dtype=float)
            std = np.std(arr, axis=0, ddof=1) if len(arr) > 1 else np.zeros(arr.shape[1:])
            return {
                "values": values,
                "mean": [float(x) for x in np.mean(arr, axis=0)],
                "std": [float(x) for x in std],
            }
        # lists of different lengths (a repeat that ended early): no element-wise statistics
        return {"values": values, "mean": None, "std": None}
    if all(isinstance(v, str | bool) for v in present):
        counts: dict[str, int] = {}
        for v in vals:
            counts[str(v)] = counts.get(str(v), 0) + 1
        return {"values": vals, "counts": counts}
    # anything else (mixed kinds, lists of strings): kept per repeat, never dropped
    return {"values": vals}


def aggregate(summaries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Combine the :func:`summary` dicts of repeated runs.

    Nested dicts are flattened with dots (``constraint_violations.count``,
    ``solve_time_ms.p99``, ``estimation.m.mae``), and so are lists of dicts, by index
    (``mass_check_3s_after_drops.0.rel_error``). For each numeric metric: ``values`` (per repeat,
    None where a repeat lacks it), ``mean`` and ``std`` over the repeats that have it (sample
    standard deviation, ddof = 1; 0.0 for a single value; None if no repeat has it). List metrics
    (``abs_error_mean_m``) get element-wise mean and std (None when the repeats' lists differ in
    length). String and bool metrics (``exit_status``) get ``counts``. Any other kind keeps its
    per-repeat ``values``. A NaN value (a diverged repeat) propagates into the mean and std.

    Returns
    -------
    dict
        ``{"n_repeats": int, "metrics": {name: {...}}}``
    """
    if isinstance(summaries, Mapping) or not isinstance(summaries, Sequence):
        raise ConfigError("summaries: expected a list of summary dicts")
    flat = [_flatten_records(s) for s in summaries]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    metrics = {k: _aggregate_values([f.get(k) for f in flat]) for k in keys if k != "window"}
    return {"n_repeats": len(flat), "metrics": metrics}


def command_at_bound(log: Log, from_s: float = 0.0, rel_tol: float = 1e-3) -> dict[str, float]:
    """Per command channel with finite bounds: the fraction of the rows from ``from_s`` (s) on
    where the command sits within ``rel_tol`` of the bound range at a bound (or beyond it).

    Channels are named ``phi``, ``theta``, ``psi``, ``F_z`` for an attitude-thrust command, else
    ``u1`` to ``u4``.
    """
    lo = np.array([v if v is not None else -np.inf for v in log.meta.get("command_lower") or []])
    hi = np.array([v if v is not None else np.inf for v in log.meta.get("command_upper") or []])
    u = np.asarray(log.command, dtype=float)
    rows = np.asarray(log.t) >= from_s
    if lo.shape != (u.shape[1],) or hi.shape != lo.shape or not np.any(rows):
        return {}
    names = (
        ("phi", "theta", "psi", "F_z")
        if log.meta.get("command_kind") == "attitude-thrust"
        else tuple(f"u{i + 1}" for i in range(u.shape[1]))
    )
    out: dict[str, float] = {}
    for i, name in enumerate(names):
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i])):
            continue
        tol = rel_tol * (hi[i] - lo[i])
        c = u[rows, i]
        out[name] = float(np.mean((c <= lo[i] + tol) | (c >= hi[i] - tol)))
    return out


def tilt_bound_sentence(logs: Mapping[str, Log]) -> str:
    """One sentence on the tilt bounds of attitude-thrust runs, measured from their logs.

    Per label: the largest commanded tilt (max of |phi|, |theta|), its limit (the log's command
    bounds) and the share of the flight with a tilt command at the bound. Runs of another command
    kind, or without finite tilt bounds, are left out.
    """
    parts = []
    for label, log in logs.items():
        if log.meta.get("command_kind") != "attitude-thrust" or len(log) == 0:
            continue
        hi = log.meta.get("command_upper") or []
        if len(hi) < 2 or hi[0] is None or not math.isfinite(float(hi[0])):
            continue
        u = np.asarray(log.command, dtype=float)[:, :2]
        u = u[np.all(np.isfinite(u), axis=1)]
        if not len(u):
            continue
        at = command_at_bound(log)
        share = max(at.get("phi", 0.0), at.get("theta", 0.0))
        parts.append(
            f"{label} commands at most {math.degrees(float(np.max(np.abs(u)))):.1f}° of tilt "
            f"(limit {math.degrees(float(hi[0])):.1f}°), at the bound {100 * share:.1f} % of the "
            "flight"
        )
    if not parts:
        return "No run flies an attitude-thrust command with finite tilt bounds."
    return "Tilt bounds, as flown: " + "; ".join(parts) + "."
