"""Benchmark of the three-axis SL-FLC update (thesis §4.5: 100 Hz on a Raspberry Pi 3).

Two timings per step, both in microseconds:

* ``update`` — :meth:`~aerolearn.control.flc_aerial.AerialFlc.update`: velocity rotation, the three
  learning steps (4.17)/(4.19) and the attitude-thrust inversion, from plain floats (target:
  median <= 20 us);
* ``step`` — the full :meth:`~aerolearn.control.flc_aerial.AerialFlc.step` of the Controller
  protocol: input checks, the reference evaluation (NumPy), the update and the info record.

The measurements are a hover with small, seeded perturbations so that the dead-zone does not
short-cut the learning; each call is timed on its own with :func:`time.perf_counter_ns`.

Example
-------
>>> from aerolearn.bench.flc import format_table, run_flc_benchmark
>>> print(format_table(run_flc_benchmark(quick=True)))  # doctest: +SKIP
"""

from __future__ import annotations

import platform
import time
from typing import Any

import numpy as np

from aerolearn.control.flc import FlcMode
from aerolearn.control.flc_aerial import AerialFlc, AerialFlcConfig
from aerolearn.references.trajectories import Hover

__all__ = ["TARGET_MEDIAN_US", "format_table", "run_flc_benchmark"]

#: target median update time, us
TARGET_MEDIAN_US = 20.0


def _stats(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "min_us": float(np.min(us)),
        "mean_us": float(np.mean(us)),
    }


def run_flc_benchmark(quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Time the SL-FLC update and step.

    Parameters
    ----------
    quick : 2,000 timed steps instead of 50,000 (for tests)
    seed : seed of the measurement perturbations

    Returns
    -------
    dict with ``update`` and ``step`` (each ``median_us``, ``p99_us``, ``min_us``, ``mean_us``),
    ``n_steps``, ``target_median_us``, ``meets_target`` (update median <= target), ``mode``,
    ``python`` and ``machine``.
    """
    n = 2_000 if quick else 50_000
    warm = 200
    rng = np.random.default_rng(seed)
    ref = Hover(point=(0.0, 0.0, 1.5), duration=1e6)
    base = np.zeros(12)
    base[2] = 1.5
    pert = rng.normal(0.0, 1.0, (n + warm, 12)) * np.array(
        [0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.02, 0.02, 0.02, 0.1, 0.1, 0.1]
    )
    meas = base + pert
    meas_lists = meas.tolist()
    ctl = AerialFlc(AerialFlcConfig(mode=FlcMode.SL_FLC))
    rp, rv, ra = [0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    update = ctl.update
    clock = time.perf_counter_ns
    t_upd = np.empty(n, dtype=np.int64)
    for i in range(n + warm):
        s = meas_lists[i]
        t0 = clock()
        update(s, rp, rv, ra, 0.0)
        t1 = clock()
        if i >= warm:
            t_upd[i - warm] = t1 - t0
    ctl.reset()
    t_step = np.empty(n, dtype=np.int64)
    step = ctl.step
    for i in range(n + warm):
        m = meas[i]
        t0 = clock()
        step(0.01 * i, m, ref, None)
        t1 = clock()
        if i >= warm:
            t_step[i - warm] = t1 - t0
    upd = _stats(t_upd.astype(float))
    return {
        "update": upd,
        "step": _stats(t_step.astype(float)),
        "n_steps": n,
        "target_median_us": TARGET_MEDIAN_US,
        "meets_target": bool(upd["median_us"] <= TARGET_MEDIAN_US),
        "mode": FlcMode.SL_FLC.value,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def format_table(d: dict[str, Any]) -> str:
    """A plain-text table of a :func:`run_flc_benchmark` result."""
    lines = [
        f"SL-FLC (three axes) timing, {d['n_steps']} steps, Python {d['python']} on {d['machine']}",
        f"{'what':<8} {'median us':>10} {'p99 us':>10} {'min us':>10} {'mean us':>10}",
    ]
    for key in ("update", "step"):
        s = d[key]
        cols = " ".join(f"{s[c]:>10.2f}" for c in ("median_us", "p99_us", "min_us", "mean_us"))
        lines.append(f"{key:<8} {cols}")
    verdict = "meets" if d["meets_target"] else "MISSES"
    lines.append(f"update median {verdict} the target of {d['target_median_us']:g} us")
    return "\n".join(lines)
