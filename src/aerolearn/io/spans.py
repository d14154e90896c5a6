"""A recorded flight's airborne part, its resampling onto a uniform rate, and the hover-thrust fit.

They read a :class:`~aerolearn.log.Log` loaded by :func:`aerolearn.io.load_flight_log` and serve
the estimator replay (:mod:`aerolearn.replay`) and the learning data (:mod:`aerolearn.io.learning`).

Airborne part: the longest run of samples with ``ctrl["landed"] == 0`` and ``ctrl["armed"] == 1``
(each when logged) and a height ``z`` more than ``min_height_m`` above the median ``z`` of the first
second of the log. A log without one is refused with one message: ``no airborne segment: never
armed ...`` or ``no airborne segment: airborne 0.0 s ...``, with what the log shows instead.
"""

from __future__ import annotations

import numpy as np

from aerolearn.errors import LogFormatError
from aerolearn.log import Log
from aerolearn.models.params import GRAVITY


def resample_log(log: Log, rate_hz: float, hold_command: bool = False) -> Log:
    """``log`` linearly interpolated onto a uniform time base at ``rate_hz`` (Hz).

    Yaw is unwrapped before and wrapped after interpolation; ``ctrl`` columns ``landed`` and
    ``gap`` are held (zero order), and so are ``command`` and ``actuators`` with
    ``hold_command`` (a command applies from its sample to the next). A log already uniform at
    ``rate_hz`` is returned unchanged.
    """
    t = log.t
    dt = np.diff(t)
    if len(dt) and np.allclose(dt, 1.0 / rate_hz, rtol=1e-6, atol=1e-9):
        return log
    n = int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    grid = t[0] + np.arange(n) / rate_hz

    def lin(a: np.ndarray) -> np.ndarray:
        a2 = a.reshape(len(t), -1)
        return np.column_stack([np.interp(grid, t, a2[:, j]) for j in range(a2.shape[1])]).reshape(
            (n, *a.shape[1:])
        )

    def hold(a: np.ndarray) -> np.ndarray:
        return a[np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)]

    state = log.state.copy()
    state[:, 8] = np.unwrap(state[:, 8])
    state = lin(state)
    state[:, 8] = (state[:, 8] + np.pi) % (2 * np.pi) - np.pi
    ctrl = {k: (hold(v) if k in ("landed", "gap") else lin(v)) for k, v in log.ctrl.items()}
    return Log(
        t=grid,
        state=state,
        meas=state.copy(),
        ref_pos=lin(log.ref_pos),
        ref_vel=lin(log.ref_vel),
        ref_yaw=state[:, 8].copy(),
        command=hold(log.command) if hold_command else lin(log.command),
        actuators=(hold if hold_command else lin)(log.actuators)
        if log.actuators.shape[1]
        else np.zeros((n, 0)),
        truth=np.zeros((n, log.truth.shape[1])) if log.truth.shape[1] == 0 else lin(log.truth),
        estimate=np.zeros((n, 0)) if log.estimate.shape[1] == 0 else lin(log.estimate),
        ctrl=ctrl,
        est={k: lin(v) for k, v in log.est.items()},
        meta={**log.meta, "rates": {**log.meta.get("rates", {}), "log_hz": float(rate_hz)}},
    )


def airborne_span(log: Log, min_height_m: float = 0.15) -> tuple[int, int]:
    """Index range ``[i0, i1)`` of the longest airborne run of ``log`` (see the module docstring).

    A sample is airborne when it is ``min_height_m`` above the start, not landed
    (``ctrl["landed"]``, when logged) and armed (``ctrl["armed"]``, when logged). Raises
    :class:`~aerolearn.errors.LogFormatError` when no sample is: ``"no airborne segment: never
    armed ..."`` for a log whose vehicle never armed, else ``"no airborne segment: airborne
    0.0 s ..."`` with the height, land-detector and arming figures that were found.
    """
    z = log.state[:, 2]
    first = log.t < log.t[0] + 1.0
    z0 = float(np.median(z[first]))
    span_s = float(log.t[-1] - log.t[0]) if len(log.t) else 0.0
    high = z - z0 > min_height_m
    air = high.copy()
    if "landed" in log.ctrl:
        air &= log.ctrl["landed"] < 0.5
    if "armed" in log.ctrl:
        air &= log.ctrl["armed"] > 0.5
    if not air.any():
        dt = float(np.median(np.diff(log.t))) if len(log.t) > 1 else 0.0
        found = [
            f"the height rises at most {float(np.max(z) - z0):.2f} m above the start "
            f"(z0 = {z0:.2f} m; airborne needs {min_height_m:g} m)"
        ]
        if "landed" in log.ctrl:
            found.append(
                f"land detector: airborne {dt * float(np.sum(log.ctrl['landed'] < 0.5)):.1f} s"
            )
        if "armed" in log.ctrl and not np.any(log.ctrl["armed"] > 0.5):
            raise LogFormatError(
                f"no airborne segment: never armed (vehicle_status) in {span_s:.1f} s of log; "
                f"airborne 0.0 s; " + "; ".join(found)
            )
        if "armed" in log.ctrl:
            found.append(f"armed {dt * float(np.sum(log.ctrl['armed'] > 0.5)):.1f} s")
        raise LogFormatError(
            f"no airborne segment: airborne 0.0 s of {span_s:.1f} s of log; " + "; ".join(found)
        )
    edges = np.diff(np.r_[0, air.astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def hover_thrust_ls(thrust: np.ndarray, acc_z: np.ndarray) -> tuple[float, float]:
    """Batch least squares of ``acc_z = (g / T_h) thrust``: ``(T_h, its standard deviation)``.

    ``thrust`` normalized (n,), ``acc_z`` body-z specific force (n,) in m/s².
    """
    T, a = np.asarray(thrust, dtype=float), np.asarray(acc_z, dtype=float)
    if len(T) < 3 or not np.any(T > 0):
        raise LogFormatError("hover-thrust least squares: too few samples with thrust")
    k = float(T @ a / (T @ T))
    res = a - k * T
    sk = float(np.sqrt(res @ res / (len(T) - 1) / (T @ T)))
    h = GRAVITY / k
    return h, h * sk / k  # d(g/k) = g/k^2 dk
