"""``aerolearn bench long``: memory and step time of a long NMPC-NMHE closed loop.

Flies the ``nmpc-nmhe`` recipe (acados where it loads, else the backend that flies, named in
the result) on the 3D-printed tricopter around a 1 m circle at 0.5 m/s through the thesis's two
fans (level 2, with turbulence: :class:`~aerolearn.sim.wind.FanGust`) for ``steps``
controller steps (50 Hz: 10^5 steps are 2,000 s of flight). The controller is wrapped in a probe
that times every loop step (the wall time from one controller call to the next: plant, low-level
loop, estimator, controller and logging) and samples the resident set size (``/proc/self/statm``)
and, with ``trace``, :mod:`tracemalloc`'s current and peak traced memory every ``steps / 100``
steps. The log (one row per step) is preallocated and filled with NaN before the first step, so
its pages count from step 0 and growth after step ``steps / 10`` is not the log's.

Reported: RSS at ``steps / 10`` and ``steps`` and its growth (the target of issue #13 is < 5 %),
tracemalloc current and peak at both, the largest tracemalloc growths by source line between them,
and the loop step time's p50/p90/p99/max per decile of the run after a warm-up of
``min(500, steps / 10)`` steps (the NMHE solves nothing until its window is full; drift: the last
decile's median over the first's). Timings depend on the machine's load: the result records the load average.
"""

from __future__ import annotations

import math
import os
import time
import tracemalloc
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from aerolearn import recipes
from aerolearn.models import load_vehicle
from aerolearn.ocp import Backend
from aerolearn.ocp.solver import ClosesSolvers
from aerolearn.references import Circle, Reference
from aerolearn.sim.runner import simulate
from aerolearn.sim.settings import RunnerConfig
from aerolearn.sim.wind import FanGust


def rss_mib() -> float:
    """Resident set size of this process, MiB (Linux ``/proc/self/statm``; NaN elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, IndexError, ValueError):
        return math.nan
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


@dataclass
class _Probe:
    """Wraps a controller: loop step times and memory samples (see the module docstring)."""

    inner: Any
    steps: int
    every: int
    trace: bool
    k: int = 0
    loop_s: np.ndarray = field(init=False)
    samples: list[dict[str, float]] = field(default_factory=list)
    snapshots: dict[int, Any] = field(default_factory=dict)
    _last: float | None = None

    def __post_init__(self) -> None:
        self.name = self.inner.name
        self.rate_hz = self.inner.rate_hz
        self.loop_s = np.full(self.steps, np.nan)  # touched now: its pages are not growth

    def reset(self) -> None:
        self.inner.reset()

    def _sample(self, step: int) -> None:
        rec = {"step": float(step), "rss_mib": rss_mib()}
        if self.trace:
            cur, peak = tracemalloc.get_traced_memory()
            rec |= {"traced_current_mib": cur / 2**20, "traced_peak_mib": peak / 2**20}
            if step in (self.steps // 10, self.steps):
                self.snapshots[step] = tracemalloc.take_snapshot()
        self.samples.append(rec)

    def step(self, t, measurement, reference, estimate):
        now = time.perf_counter()
        if self._last is not None and 0 < self.k <= self.steps:
            self.loop_s[self.k - 1] = now - self._last
        out = self.inner.step(t, measurement, reference, estimate)
        self.k += 1
        if self.k % self.every == 0 or self.k == self.steps:
            self._sample(self.k)
        self._last = time.perf_counter()  # the sampling is not part of the next step
        return out


def _decile_stats(loop_ms: np.ndarray) -> list[dict[str, float]]:
    out = []
    for i, part in enumerate(np.array_split(loop_ms, 10)):
        part = part[np.isfinite(part)]
        if not part.size:
            continue
        p50, p90, p99 = np.percentile(part, [50.0, 90.0, 99.0])
        out.append(
            {
                "decile": i + 1,
                "p50_ms": float(p50),
                "p90_ms": float(p90),
                "p99_ms": float(p99),
                "max_ms": float(part.max()),
            }
        )
    return out


def run_long_benchmark(
    steps: int = 100_000,
    quick: bool = False,
    seed: int = 0,
    trace: bool = True,
    backend: Backend | None = None,
) -> dict[str, Any]:
    """Fly the long closed loop and return a JSON-ready dict (see the module docstring).

    Parameters
    ----------
    steps : controller steps (50 Hz); ``quick`` caps them at 2,000
    seed : seed of the sensors and the gusts
    trace : run :mod:`tracemalloc` (slows Python allocations; the timings are taken with it on)
    backend : OCP backend of NMPC and NMHE (None: the recipe's default, acados where it loads)
    """
    if quick:
        steps = min(steps, 2_000)
    if steps < 100:
        raise ValueError("steps: at least 100")
    vehicle = load_vehicle("tricopter-3dp")
    settings = recipes.LabelSettings(learning=recipes.LearningOptions(backend=backend))
    built = recipes.build("nmpc-nmhe", recipes.FlightSetting(vehicle), settings)
    probe = _Probe(built.controller, steps, max(1, steps // 100), trace)
    rate = float(built.controller.rate_hz)
    duration = steps / rate
    cfg = RunnerConfig(fly_away_m=1e6)
    load0 = os.getloadavg()
    if trace:
        tracemalloc.start()
    wall0 = time.perf_counter()
    try:
        log = simulate(
            vehicle,
            probe,
            # Circle.duration is Optional until __post_init__ resolves it from the laps
            cast(Reference, Circle(radius=1.0, speed=0.5)),
            duration,
            estimator=built.estimator,
            disturbances=(FanGust(),),
            config=cfg,
            seed=seed,
            command_bounds=built.command_bounds,
            estimate_bounds=built.estimate_bounds,
        )
    finally:
        wall = time.perf_counter() - wall0
        if trace:
            tracemalloc.stop()
    for part in (built.controller, built.estimator):  # nmpc-nmhe: both own OCP solvers
        cast(ClosesSolvers, part).close()
    by_step = {int(s["step"]): s for s in probe.samples}
    k1, k2 = steps // 10, steps
    s1, s2 = by_step.get(k1, {}), by_step.get(k2, {})
    out: dict[str, Any] = {
        "label": "nmpc-nmhe",
        "backend": built.backend,
        "vehicle": vehicle.name,
        "reference": "circle r = 1 m, 0.5 m/s",
        "disturbance": "FanGust level 2 (two fans, turbulence 10 %)",
        "steps": steps,
        "steps_flown": int(probe.k),
        "controller_rate_hz": rate,
        "simulated_s": duration,
        "wall_s": wall,
        "exit_status": log.meta["exit_status"],
        "tracking": log.meta["tracking"],
        "tracemalloc": trace,
        "load_average_start": list(load0),
        "load_average_end": list(os.getloadavg()),
        "checkpoints": [k1, k2],
        "rss_mib": {str(k1): s1.get("rss_mib"), str(k2): s2.get("rss_mib")},
    }
    if s1 and s2:
        out["rss_growth_pct"] = 100.0 * (s2["rss_mib"] - s1["rss_mib"]) / s1["rss_mib"]
    if trace and s1 and s2:
        out["traced_mib"] = {
            str(k): {"current": s["traced_current_mib"], "peak": s["traced_peak_mib"]}
            for k, s in ((k1, s1), (k2, s2))
        }
        out["traced_current_growth_mib"] = s2["traced_current_mib"] - s1["traced_current_mib"]
        if k1 in probe.snapshots and k2 in probe.snapshots:
            diff = probe.snapshots[k2].compare_to(probe.snapshots[k1], "lineno")
            out["traced_top_growth"] = [
                {"where": str(d.traceback), "size_diff_kib": d.size_diff / 1024.0} for d in diff[:5]
            ]
    warmup = min(500, steps // 10)
    loop_ms = 1e3 * probe.loop_s[warmup:]
    out["warmup_steps"] = warmup
    deciles = _decile_stats(loop_ms)
    out["step_time_deciles"] = deciles
    if len(deciles) >= 2:
        out["step_time_drift"] = deciles[-1]["p50_ms"] / deciles[0]["p50_ms"]
    out["memory_samples"] = probe.samples
    return out


def format_table(d: dict[str, Any]) -> str:
    """A human-readable table of :func:`run_long_benchmark`'s result."""
    k1, k2 = d["checkpoints"]
    lines = [
        f"{d['label']} on {d['backend']}, {d['vehicle']}, {d['reference']}, {d['disturbance']}",
        f"{d['steps_flown']} steps at {d['controller_rate_hz']:.0f} Hz ({d['simulated_s']:.0f} s "
        f"simulated) in {d['wall_s']:.0f} s wall, exit {d['exit_status']}, "
        f"load {d['load_average_start'][0]:.2f} -> {d['load_average_end'][0]:.2f}",
        f"RSS at step {k1}: {d['rss_mib'][str(k1)]:.1f} MiB, at step {k2}: "
        f"{d['rss_mib'][str(k2)]:.1f} MiB, growth {d.get('rss_growth_pct', math.nan):+.2f} %",
    ]
    if not d["tracemalloc"]:
        lines.append("tracemalloc off (--no-trace)")
    if "traced_mib" in d:
        t = d["traced_mib"]
        lines.append(
            f"tracemalloc current/peak at step {k1}: {t[str(k1)]['current']:.2f} / "
            f"{t[str(k1)]['peak']:.2f} MiB, at step {k2}: {t[str(k2)]['current']:.2f} / "
            f"{t[str(k2)]['peak']:.2f} MiB"
        )
        for g in d.get("traced_top_growth", [])[:3]:
            lines.append(f"  {g['size_diff_kib']:+9.1f} KiB  {g['where']}")
    lines.append(
        f"{'decile':>6s} {'p50 [ms]':>9s} {'p90 [ms]':>9s} {'p99 [ms]':>9s} {'max [ms]':>9s}"
    )
    for r in d["step_time_deciles"]:
        lines.append(
            f"{r['decile']:6d} {r['p50_ms']:9.3f} {r['p90_ms']:9.3f} {r['p99_ms']:9.3f} "
            f"{r['max_ms']:9.2f}"
        )
    if "step_time_drift" in d:
        lines.append(f"drift (last decile's p50 / first's): {d['step_time_drift']:.3f}")
    return "\n".join(lines)
