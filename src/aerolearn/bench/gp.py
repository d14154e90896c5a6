"""``aerolearn bench gp``: time of the chapter-5 GP in the control loop.

Two parts:

* **mixture** — the LSTM mixture of :mod:`aerolearn.learning.mixture` at the thesis's size (sub-GP1 =
  15 s at 50 Hz kept at every 3rd sample, 250 points; a full 200-sample window; D = 10, three
  axes), filled with (5.22) wind targets plus white noise (1 N). Timed, per control step: one
  three-axis update (a new sample into the mixture), the 16-step horizon prediction (the NMPC's
  0.3 s horizon at 0.02 s) with moment matching and without, and update + prediction together.
* **gp-nmpc** — the whole GP-NMPC step (target, update, prediction, per-stage parameters, NMPC
  RTI step) in a closed loop on the 6-state model of the 3.8 kg M100 in the wind (5.22), at
  50 Hz, on each available backend (acados in its own process: it cannot share one with
  CasADi's HPIPM). The step that runs the one-off sklearn hyperparameter fit is reported apart.

Both parts fly ``MixtureConfig(fit_latency_s=0)``: the background fit is joined in the step that
completes sub-GP1's data, so the mixture is full when the timing starts and ``fit_step_ms`` is
the whole fit (in a flight it runs off the loop, ``fit_latency_s`` later).

Every time is measured twice: wall clock (``time.perf_counter``) and the CPU time of the
calling thread (``time.thread_time``, keys ``*_cpu``). On a loaded shared machine the wall clock
of a 2 ms sequence often includes a scheduler time slice of another process; the CPU time is
the computation's own cost. Both are reported.

Targets (issue #11): update + prediction median <= 2 ms; GP-NMPC step median <= 3 ms on acados.
Each backend's result also carries, flat, what issue #26 asks of the GP beside the NMPC it
serves: ``gp_part_median_ms`` (target, mixture update, horizon prediction, per-stage
parameters), ``nmpc_solve_median_ms`` (the RTI step's preparation plus feedback),
``gp_over_nmpc`` (their ratio; target <= 1 on acados) and ``step_p99_ms`` (the whole GP-NMPC
step; target below half the 20 ms period). The mixture runs on its compiled path
(:mod:`aerolearn.learning.gp_native`) where a C compiler is available (``mixture.compiled``).
"""

from __future__ import annotations

import json
import multiprocessing
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from aerolearn.atomic import write_text
from aerolearn.bench.ocp import measurement12
from aerolearn.control.gp_nmpc import GpNmpc, GpNmpcConfig, chapter5_nmpc
from aerolearn.errors import BackendUnavailableError
from aerolearn.learning.gp import MixtureConfig
from aerolearn.learning.mixture import DisturbanceMixture
from aerolearn.models import GRAVITY, rk4, translational_ode
from aerolearn.models.layout import POS
from aerolearn.ocp import Backend
from aerolearn.references.paths import WallSurvey
from aerolearn.sim.wind import OutdoorWind

MASS_M100 = 3.8
HORIZON_STEPS = 16


def _stats(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms, float)
    return {
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
    }


def _filled_mixture(seed: int = 0):
    wind = OutdoorWind()
    rng = np.random.default_rng(seed)
    wind.reset(rng, 200.0)
    mix = DisturbanceMixture(MixtureConfig(fit_latency_s=0.0), n_axes=3, dt=0.02)
    n_fill = int(15.0 / 0.02) + 6 + 250
    for k in range(n_fill):
        t = k * 0.02
        mix.add(t, wind.force(t) + rng.standard_normal(3))
    return mix, wind, rng, n_fill


def mixture_bench(iterations: int = 300) -> dict:
    """Median/p99/max times (ms) of the mixture's update and horizon prediction."""
    mix, wind, rng, k0 = _filled_mixture()
    out: dict = {
        "compiled": bool(mix.compiled),
        "sub_gp1_points": int(mix._t1.size),
        "window": int(mix.config.window),
        "input_dim": int(mix.dim),
        "horizon_steps": HORIZON_STEPS,
    }
    keys = ("update", "predict_mm", "predict_naive", "update_predict_mm", "update_predict_naive")
    times: dict[str, list[float]] = {k: [] for k in keys}
    times |= {k + "_cpu": [] for k in keys}
    k = k0
    for i in range(iterations):
        k += 1
        t = k * 0.02
        xi = wind.force(t) + rng.standard_normal(3)
        mm = i % 2 == 0
        c0, t0 = time.thread_time(), time.perf_counter()
        mix.add(t, xi)
        c1, t1 = time.thread_time(), time.perf_counter()
        mix.predict_horizon(HORIZON_STEPS, moment_matching=mm)
        c2, t2 = time.thread_time(), time.perf_counter()
        p, up = (
            ("predict_mm", "update_predict_mm") if mm else ("predict_naive", "update_predict_naive")
        )
        for suffix, a, b, c in (("", t0, t1, t2), ("_cpu", c0, c1, c2)):
            times["update" + suffix].append((b - a) * 1e3)
            times[p + suffix].append((c - b) * 1e3)
            times[up + suffix].append((c - a) * 1e3)
    for key, v in times.items():
        out[key] = _stats(v)
    out["fallback_count"] = int(mix.fallback_count)
    return out


def gp_nmpc_bench(backend: str, duration: float, long_s: float) -> dict:
    """The whole GP-NMPC step in a closed loop on ``backend`` (see the module docstring)."""
    warnings.simplefilter("ignore")
    try:
        cfg = GpNmpcConfig(
            nmpc=chapter5_nmpc(MASS_M100, backend=Backend(backend)),
            mixture=MixtureConfig(long_s=long_s, fit_latency_s=0.0),
            rate_hz=50.0,
        )
        ctrl = GpNmpc(cfg)
    except BackendUnavailableError:
        raise
    wind = OutdoorWind()
    wind.reset(np.random.default_rng(1), duration + 1.0)
    ref = WallSurvey()
    plant = rk4(translational_ode(), 0.02, 10)
    x = np.concatenate([ref.evaluate(0.0).pos[0], np.zeros(3)])
    u = np.array([0.0, 0.0, 0.0, MASS_M100 * GRAVITY])
    steps, steps_cpu, fit, solve, gp_ms, err = [], [], [], [], [], []
    ctrl.reset()
    for k in range(round(duration / 0.02)):
        t = k * 0.02
        ready = ctrl.mixture.ready
        c0, t0 = time.thread_time(), time.perf_counter()
        out = ctrl.step(t, measurement12(x, u), ref, None)
        dt_ms = (time.perf_counter() - t0) * 1e3
        dc_ms = (time.thread_time() - c0) * 1e3
        u = out.command
        if out.info["gp_active"] > 0.5 and ready:
            steps.append(dt_ms)
            steps_cpu.append(dc_ms)
            solve.append(out.info["solve_time_ms"])
            gp_ms.append(out.info["gp_time_ms"])
        elif out.info["gp_ready"] > 0.5 and not ready:
            fit.append(dt_ms)
        err.append(float(np.linalg.norm(x[POS] - ref.evaluate(t).pos[0])))
        x = np.asarray(plant(x, u, np.array([MASS_M100, *wind.force(t)]))).ravel()
    gp_med, solve_med = float(np.median(gp_ms)), float(np.median(solve))
    return {
        "gp_part_median_ms": gp_med,
        "nmpc_solve_median_ms": solve_med,
        "step_p99_ms": float(np.percentile(steps, 99)),
        "gp_over_nmpc": gp_med / solve_med if solve_med > 0 else float("nan"),
        "step": _stats(steps),
        "step_cpu": _stats(steps_cpu),
        "gp_part": _stats(gp_ms),
        "nmpc_solve": _stats(solve),
        "fit_step_ms": float(fit[0]) if fit else None,
        "steps_timed": len(steps),
        "mean_error_m": float(np.mean(err)),
        "fallback_count": int(ctrl.mixture.fallback_count),
    }


def _isolated(fn, *args):
    """Run ``fn(*args)`` in a fresh process (acados and CasADi's HPIPM cannot share one)."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def run_gp_benchmark(quick: bool = False, out: Path | None = None) -> dict:
    """Run both parts; optionally write JSON to ``out``. Quick: fewer iterations, 3 s sub-GP1."""
    result: dict = {
        "mixture": _isolated(mixture_bench, 60 if quick else 400),
        "gp_nmpc": {},
        "targets_ms": {"update_predict_median": 2.0, "gp_nmpc_step_median_acados": 3.0},
    }
    duration, long_s = (6.0, 3.0) if quick else (25.0, 15.0)
    for backend in ("acados", "casadi-rti"):
        try:
            result["gp_nmpc"][backend] = _isolated(gp_nmpc_bench, backend, duration, long_s)
        except BackendUnavailableError as exc:
            result["gp_nmpc"][backend] = {"skipped": str(exc)}
    if out is not None:
        write_text(out, json.dumps(result, indent=2))
    return result


def format_table(result: dict) -> str:
    """A plain-text table of :func:`run_gp_benchmark`'s result."""
    m = result["mixture"]
    lines = [
        f"GP mixture: sub-GP1 {m['sub_gp1_points']} points + window {m['window']}, "
        f"D = {m['input_dim']}, 3 axes, {m['horizon_steps']}-step horizon",
        f"{'part':<24}{'median wall | CPU [ms]':>26}{'p99 wall | CPU [ms]':>26}",
    ]
    for key in (
        "update",
        "predict_mm",
        "predict_naive",
        "update_predict_mm",
        "update_predict_naive",
    ):
        s, c = m[key], m[key + "_cpu"]
        lines.append(
            f"{key:<24}{s['median_ms']:>16.3f} | {c['median_ms']:<7.3f}"
            f"{s['p99_ms']:>16.3f} | {c['p99_ms']:<7.3f}"
        )
    for backend, r in result["gp_nmpc"].items():
        if "skipped" in r:
            lines.append(f"GP-NMPC step {backend}: skipped: {r['skipped']}")
            continue
        s, c = r["step"], r["step_cpu"]
        fit = r["fit_step_ms"]
        lines.append(
            f"{'GP-NMPC ' + backend:<24}{s['median_ms']:>16.3f} | {c['median_ms']:<7.3f}"
            f"{s['p99_ms']:>16.3f} | {c['p99_ms']:<7.3f}"
            f"   (GP part median {r['gp_part']['median_ms']:.3f}, NMPC solve median "
            f"{r['nmpc_solve']['median_ms']:.3f}, fit step {fit if fit is None else round(fit)} ms)"
        )
        lines.append(
            f"{'':<24}GP part / NMPC solve (medians): gp_over_nmpc = {r['gp_over_nmpc']:.2f}; "
            f"step p99 {r['step_p99_ms']:.3f} ms against the 20 ms period"
        )
    return "\n".join(lines)
