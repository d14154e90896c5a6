"""Run metrics as pure functions of a :class:`~aerolearn.log.Log`: tracking errors and the summary.

Every metric reads the *true* state (``log.state``), never the measurement (which may contain NaN
dropouts), and takes an optional evaluation ``window = (t0, t1)`` in s selecting the rows with
``t0 <= t < t1`` (``None``: the whole run; :mod:`aerolearn.experiments.windows`). Results are
plain Python floats, ints, lists and dicts, ready for JSON. A non-finite true state (a diverged
run) propagates as NaN rather than being hidden.

:func:`summary` gives the standard metrics of a run (a :class:`RunSummary`; ``to_json()`` is
its row of ``metrics.json``). The metrics it gathers from elsewhere:
:mod:`aerolearn.experiments.solver_stats` (how long each solver took, failed and fell back, the
runner's compute timing, :func:`~aerolearn.experiments.solver_stats.reliability` and its
sentences), :mod:`aerolearn.experiments.estimation_stats` (estimation errors and estimates at
their bounds); :func:`aerolearn.experiments.aggregation.aggregate` combines repeats.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from aerolearn.errors import ConfigError
from aerolearn.experiments.estimation_stats import _estimate_names, estimation_summary
from aerolearn.experiments.solver_stats import (
    compute_summary,
    reliability,
    solve_time_ms,
    solver_failures,
)
from aerolearn.experiments.windows import BOUND_TOL, Window, _f, _select
from aerolearn.interfaces import Reference
from aerolearn.log import Log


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


def _err(log: Log) -> np.ndarray:
    return log.pos - log.ref_pos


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


# --------------------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class RunSummary:
    """The standard metrics of one run (:func:`summary`); :meth:`to_json` is its row of
    ``metrics.json``.

    Attributes
    ----------
    euclidean_error_mean_m : mean Euclidean position error, m
    path_error_mean_m : mean distance to the reference's path, m
    z_error_mean_m : mean |z error|, m
    abs_error_mean_m : mean |error| per axis [x, y, z], m
    constraint_violations : ``{count, worst, nonfinite}`` of the commands against their bounds
    exit_status : the runner's exit status (``log.meta["exit_status"]``; None if absent)
    n_samples : samples in the window
    window : [t0, t1] actually covered, s
    reliability : :func:`~aerolearn.experiments.solver_stats.reliability` over the window
    solve_time_ms : ``{median, p99, max}`` of the controller's solve times (None: not logged)
    solver_failures : the controller's solver failures (None: not logged)
    has_estimates : the log has estimates (then ``estimation`` is in the JSON row)
    estimation : :func:`~aerolearn.experiments.estimation_stats.estimation_summary` after the
        transient (None: no estimates, or a run that ended within the transient)
    compute : :func:`~aerolearn.experiments.solver_stats.compute_summary` (None: the runner did
        not time the controller)
    """

    euclidean_error_mean_m: float
    path_error_mean_m: float
    z_error_mean_m: float
    abs_error_mean_m: list[float]
    constraint_violations: dict[str, Any]
    exit_status: str | None
    n_samples: int
    window: list[float]
    reliability: dict[str, Any]
    solve_time_ms: dict[str, float] | None = None
    solver_failures: int | None = None
    has_estimates: bool = False
    estimation: dict[str, Any] | None = None
    compute: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The JSON-ready row (a fresh dict: callers extend it with their own metrics); the
        optional keys only where they apply, in the order ``metrics.json`` has always had."""
        out: dict[str, Any] = {
            "euclidean_error_mean_m": self.euclidean_error_mean_m,
            "path_error_mean_m": self.path_error_mean_m,
            "z_error_mean_m": self.z_error_mean_m,
            "abs_error_mean_m": list(self.abs_error_mean_m),
            "constraint_violations": copy.deepcopy(self.constraint_violations),
            "exit_status": self.exit_status,
            "n_samples": self.n_samples,
            "window": list(self.window),
        }
        if self.solve_time_ms is not None:
            out["solve_time_ms"] = dict(self.solve_time_ms)
        if self.solver_failures is not None:
            out["solver_failures"] = self.solver_failures
        if self.has_estimates:
            out["estimation"] = copy.deepcopy(self.estimation)
        out["reliability"] = copy.deepcopy(self.reliability)
        if self.compute is not None:
            out["compute"] = copy.deepcopy(self.compute)
        return out


def summary(
    log: Log,
    window: Window = None,
    reference: Reference | None = None,
    transient_s: float = 0.0,
) -> RunSummary:
    """The standard metrics of one run (:class:`RunSummary`; ``.to_json()`` is its JSON row).

    Keys of the row: ``euclidean_error_mean_m``, ``path_error_mean_m``, ``z_error_mean_m``,
    ``abs_error_mean_m`` ([x, y, z]), ``constraint_violations`` ({count, worst, nonfinite}),
    ``exit_status`` (``log.meta["exit_status"]``, None if absent), ``n_samples``, ``window``
    ([t0, t1] actually covered, s); where logged, ``solve_time_ms`` ({median, p99, max}) and
    ``solver_failures``; where the log has estimates, ``estimation`` (see
    :func:`~aerolearn.experiments.estimation_stats.estimation_summary`, after ``transient_s``
    s); ``reliability`` (see :func:`~aerolearn.experiments.solver_stats.reliability`, over the
    window without the transient); where the runner timed the controller, ``compute`` (see
    :func:`~aerolearn.experiments.solver_stats.compute_summary`: mode, declared and measured step
    times in ms, late commands per 1,000 events, skipped events, the period in ms).

    Parameters
    ----------
    log : the run
    window : (t0, t1), s
    reference : optional reference for a densely sampled path (see :func:`path_error_mean_m`)
    transient_s : estimation transient skipped at the start of the window, s
    """
    sub = _select(log, window)
    estimation = None
    has_estimates = bool(_estimate_names(log))
    if has_estimates:
        # a run that ended (crashed, flew away) within the transient has no estimation figures
        late = sub.window(float(sub.t[0]) + float(transient_s), np.inf) if len(sub) else sub
        estimation = estimation_summary(log, window, transient_s) if len(late) else None
    return RunSummary(
        euclidean_error_mean_m=euclidean_error_mean_m(log, window),
        path_error_mean_m=path_error_mean_m(log, window, reference),
        z_error_mean_m=z_error_mean_m(log, window),
        abs_error_mean_m=abs_error_mean_m(log, window),
        constraint_violations=constraint_violations(log, window),
        exit_status=log.meta.get("exit_status"),
        n_samples=len(sub),
        window=[float(sub.t[0]), float(sub.t[-1])],
        solve_time_ms=solve_time_ms(log, window),
        solver_failures=solver_failures(log, window),
        has_estimates=has_estimates,
        estimation=estimation,
        reliability=reliability(log, window),
        compute=compute_summary(log, window),
    )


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
