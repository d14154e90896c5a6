"""Checking a topic's timestamps, resampling topics onto one time base, and assembling a :class:`Log`.

Every check names the topic (or CSV column) it is about:

* non-finite, decreasing or duplicated timestamps raise :class:`~aerolearn.errors.LogFormatError`;
* a gap longer than ``gap_factor`` times the topic's median sample interval (and at least
  ``min_gap_s``) gives a :class:`LogWarning`, and the samples of the common time base that fall in
  it are flagged in the log's ``ctrl["gap"]`` column (1.0) — values there are interpolated across
  the gap, never NaN;
* NaN values in a field are dropped with a warning; a field with no finite value is an error.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from aerolearn.errors import LogFormatError
from aerolearn.log import Log
from aerolearn.models.dynamics import rotation_zyx


class LogWarning(UserWarning):
    """A flight log is usable but imperfect (a gap, dropped NaN samples); the message names the topic."""


@dataclass(frozen=True)
class Topic:
    """One topic (or table) of a flight log: time stamps and named value columns.

    Attributes
    ----------
    name : topic name (used in every error and warning)
    t : sample times, s, shape (n,)
    values : field name -> values, each shape (n,), in aerolearn units and frames
    """

    name: str
    t: np.ndarray
    values: dict[str, np.ndarray]


def check_timestamps(
    name: str, t: np.ndarray, gap_factor: float = 5.0, min_gap_s: float = 0.25
) -> list[tuple[float, float]]:
    """Check the time stamps ``t`` (s) of topic ``name``; return its gaps as ``(start, end)`` in s.

    Raises :class:`~aerolearn.errors.LogFormatError` for fewer than 2 samples, non-finite,
    decreasing or duplicated time stamps; warns (:class:`LogWarning`) for each gap longer than
    ``max(gap_factor * median interval, min_gap_s)``.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise LogFormatError(f"topic {name}: needs at least 2 samples, has {t.size}")
    if not np.all(np.isfinite(t)):
        raise LogFormatError(f"topic {name}: {int(np.sum(~np.isfinite(t)))} non-finite timestamps")
    dt = np.diff(t)
    if np.any(dt < 0):
        i = int(np.argmax(dt < 0))
        raise LogFormatError(
            f"topic {name}: timestamps go backwards at sample {i + 1} "
            f"({t[i]:.6f} s -> {t[i + 1]:.6f} s); the log is not monotonic"
        )
    if np.any(dt == 0):
        i = int(np.argmax(dt == 0))
        raise LogFormatError(
            f"topic {name}: {int(np.sum(dt == 0))} duplicated timestamps "
            f"(first at sample {i + 1}, t = {t[i]:.6f} s)"
        )
    limit = max(gap_factor * float(np.median(dt)), min_gap_s)
    gaps = [(float(t[i]), float(t[i + 1])) for i in np.flatnonzero(dt > limit)]
    for a, b in gaps:
        warnings.warn(
            f"topic {name}: gap of {b - a:.3f} s from {a:.3f} s to {b:.3f} s "
            f"(median interval {np.median(dt):.3f} s); samples there are interpolated and "
            "flagged in ctrl['gap']",
            LogWarning,
            stacklevel=2,
        )
    return gaps


def drop_nan(topic: Topic, fields: tuple[str, ...]) -> Topic:
    """``topic`` without the samples where any of ``fields`` is NaN (warns how many; error if all).

    Raises :class:`~aerolearn.errors.LogFormatError` naming the topic when a field is missing.
    """
    missing = [f for f in fields if f not in topic.values]
    if missing:
        raise LogFormatError(f"topic {topic.name}: missing field(s) {', '.join(missing)}")
    ok = np.ones(len(topic.t), dtype=bool)
    for f in fields:
        ok &= np.isfinite(topic.values[f])
    if not ok.any():
        raise LogFormatError(f"topic {topic.name}: no sample has finite {', '.join(fields)}")
    if not ok.all():
        warnings.warn(
            f"topic {topic.name}: dropped {int(np.sum(~ok))} of {len(ok)} samples with NaN in "
            f"{', '.join(fields)}",
            LogWarning,
            stacklevel=2,
        )
    return Topic(topic.name, topic.t[ok], {k: np.asarray(v)[ok] for k, v in topic.values.items()})


def common_grid(topics: list[Topic], rate_hz: float) -> np.ndarray:
    """A uniform time base (s) at ``rate_hz`` over the span every topic covers.

    Raises :class:`~aerolearn.errors.LogFormatError` when the topics share no common span.
    """
    if rate_hz <= 0:
        raise LogFormatError(f"rate_hz must be positive, got {rate_hz}")
    t0 = max(float(tp.t[0]) for tp in topics)
    t1 = min(float(tp.t[-1]) for tp in topics)
    if t1 - t0 < 2.0 / rate_hz:
        spans = ", ".join(f"{tp.name} {tp.t[0]:.2f}-{tp.t[-1]:.2f} s" for tp in topics)
        raise LogFormatError(f"the topics share no common time span: {spans}")
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9)) + 1
    return t0 + np.arange(n) / rate_hz


def resample(topic: Topic, field: str, grid: np.ndarray, hold: bool = False) -> np.ndarray:
    """Values of ``topic.values[field]`` on ``grid`` (s): linear, or zero-order hold if ``hold``.

    ``grid`` must lie inside the topic's span (see :func:`common_grid`).
    """
    if field not in topic.values:
        raise LogFormatError(f"topic {topic.name}: missing field {field}")
    v = np.asarray(topic.values[field], dtype=float)
    if hold:
        idx = np.clip(np.searchsorted(topic.t, grid, side="right") - 1, 0, len(v) - 1)
        return v[idx]
    return np.interp(grid, topic.t, v)


def gap_mask(grid: np.ndarray, gaps: list[tuple[float, float]]) -> np.ndarray:
    """1.0 where a time of ``grid`` (s) lies strictly inside one of ``gaps``, else 0.0."""
    m = np.zeros(len(grid))
    for a, b in gaps:
        m[(grid > a) & (grid < b)] = 1.0
    return m


def assemble_log(
    t: np.ndarray,
    pos: np.ndarray,
    vel_world: np.ndarray,
    euler: np.ndarray,
    rates: np.ndarray,
    command: np.ndarray,
    actuators: np.ndarray,
    ctrl: dict[str, np.ndarray],
    meta: dict,
) -> Log:
    """A :class:`Log` of a recorded flight, all arrays already on the time base ``t`` (s).

    ``pos`` (n, 3) m and ``vel_world`` (n, 3) m/s in aerolearn's world frame, ``euler`` (n, 3)
    ZYX angles (rad), ``rates`` (n, 3) body rates (rad/s), ``command`` (n, 4) ``[phi_sp,
    theta_sp, psi_sp, thrust_sp]`` (rad, normalized thrust 0..1), ``actuators`` (n, k) normalized
    motor commands. ``state`` and ``meas`` both hold the autopilot's state estimate (body
    velocity ``R^T v``); ``truth`` and ``estimate`` are empty; the references repeat the
    estimated state (a recorded flight has no aerolearn reference; ``meta["reference"]`` says so).
    """
    n = len(t)
    R = rotation_zyx(euler[:, 0], euler[:, 1], euler[:, 2])  # (3, 3, n)
    vel_b = np.einsum("jin,nj->ni", R, np.asarray(vel_world, dtype=float))
    state = np.column_stack([pos, vel_b, euler, rates])
    if not np.all(np.isfinite(state)):
        raise LogFormatError("the resampled state has non-finite values")
    if not np.all(np.isfinite(command)):
        raise LogFormatError("the resampled command has non-finite values")
    full_meta = {
        "truth_names": [],
        "estimate_names": [],
        "command_kind": "attitude-thrust-normalized",
        "command_names": [
            r"$\phi_{sp}$ [rad]",
            r"$\theta_{sp}$ [rad]",
            r"$\psi_{sp}$ [rad]",
            "thrust$_{sp}$ [-]",
        ],
        "command_lower": [None, None, None, 0.0],
        "command_upper": [None, None, None, 1.0],
        "reference": "none: ref_pos/ref_vel/ref_yaw repeat the estimated state",
        "exit_status": "recorded",
        **meta,
    }
    return Log(
        t=np.asarray(t, dtype=float),
        state=state,
        meas=state.copy(),
        ref_pos=pos.copy(),
        ref_vel=np.asarray(vel_world, dtype=float).copy(),
        ref_yaw=euler[:, 2].copy(),
        command=np.asarray(command, dtype=float),
        actuators=np.asarray(actuators, dtype=float),
        truth=np.zeros((n, 0)),
        estimate=np.zeros((n, 0)),
        ctrl={k: np.asarray(v, dtype=float) for k, v in ctrl.items()},
        meta=full_meta,
    )
