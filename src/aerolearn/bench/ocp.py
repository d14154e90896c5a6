"""``aerolearn bench ocp``: step times and tracking of the position NMPC on every backend.

Benchmark problem (fixed): the 6-state translational model with ``m = 1.442`` kg, weights (3.6),
``u^r = [0, 0, 0, m g]``, ``0.5 m g <= F_z <= 1.7 m g``, ``|phi|, |theta| <= 20 deg``, ``Ts =
0.01`` s, RK4 with 2 steps, ``N = 30``; closed loop from rest at ``(0, 0, 0.5)`` on a circle of
radius 1.5 m at 1 m/s at ``z = 1.5`` m (centre ``(-1.5, 0)``, so it starts at the origin), for
10 s (1 s with ``quick``). The plant is the same model integrated by RK4 at 1 ms with the input
held over the sample. The peer is do-mpc (IPOPT, the same discrete model) when importable. The
NMHE benchmark times the §3.4.1.2 NMHE (``M = 40``, 30 Hz) on the acados (or casadi-rti) run.
For acados, the solver's own ``time_tot`` (preparation plus feedback) is reported beside the step
time, so the Python overhead per step is a measured number.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from aerolearn.atomic import write_text
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import BackendUnavailableError
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.interfaces import RefSample
from aerolearn.models import GRAVITY, rk4, rotation_zyx, translational_ode
from aerolearn.models.layout import POS, VEL
from aerolearn.ocp import Backend

MASS = 1.442
X0 = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class CircleReference:
    """Horizontal circle ``c + r [cos wt, sin wt]`` at height ``z`` (speed ``r w``), yaw 0."""

    radius: float = 1.5
    speed: float = 1.0
    z: float = 1.5
    center: tuple[float, float] = (-1.5, 0.0)
    duration: float = 10.0

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """Reference at times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = self.speed / self.radius
        c, s = np.cos(w * t), np.sin(w * t)
        r = self.radius
        pos = np.column_stack(
            [self.center[0] + r * c, self.center[1] + r * s, np.full_like(t, self.z)]
        )
        vel = np.column_stack([-r * w * s, r * w * c, np.zeros_like(t)])
        acc = np.column_stack([-r * w * w * c, -r * w * w * s, np.zeros_like(t)])
        return RefSample(t=t, pos=pos, vel=vel, acc=acc, yaw=np.zeros_like(t))

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """Reference at ``t0 + k dt``, ``k = 0..n-1``."""
        return self.evaluate(t0 + dt * np.arange(n))


@runtime_checkable
class _TimesItself(Protocol):
    """A solver that reports its own solve time (acados' ``time_tot``)."""

    @property
    def time_tot_ms(self) -> float:
        """The last solve's own time, ms."""
        ...


def bench_config(backend: Backend) -> PositionNmpcConfig:
    """The benchmark's NMPC configuration on ``backend``."""
    return PositionNmpcConfig(
        backend=backend, mass=MASS, bound_mass=MASS, phi_ref=0.0, yaw_from_reference=False
    )


def measurement12(x6: np.ndarray, u: np.ndarray) -> np.ndarray:
    """A 12-state measurement of the translational plant (attitude = last commanded attitude)."""
    vel_b = rotation_zyx(u[0], u[1], u[2]).T @ x6[VEL]
    return np.concatenate([x6[POS], vel_b, u[0:3], np.zeros(3)])


def closed_loop(backend: Backend, duration: float) -> dict:
    """Fly the benchmark with the position NMPC on ``backend``; return statistics and the log."""
    ctrl = PositionNmpc(bench_config(backend))
    plant = rk4(translational_ode(), 0.01, 10)
    p = np.array([MASS, 0.0, 0.0, 0.0])
    ref = CircleReference(duration=duration)
    n = round(duration / 0.01)
    x = X0.copy()
    u = np.array([0.0, 0.0, 0.0, MASS * GRAVITY])
    X, U, step_ms, fb_ms, wall_ms, status, tot_ms = [], [], [], [], [], [], []
    timer = ctrl.solver if isinstance(ctrl.solver, _TimesItself) else None
    for k in range(n):
        t = k * 0.01
        meas = measurement12(x, u)
        t0 = time.perf_counter()
        out = ctrl.step(t, meas, ref, None)
        wall_ms.append((time.perf_counter() - t0) * 1e3)
        if timer is not None:
            tot_ms.append(timer.time_tot_ms)
        u = out.command
        step_ms.append(out.info["solve_time_ms"])
        fb_ms.append(out.info["time_feedback_ms"])
        status.append(out.info["status"])
        X.append(x.copy())
        U.append(u.copy())
        x = np.asarray(plant(x, u, p)).ravel()
    Xa, Ua = np.array(X), np.array(U)
    err = np.linalg.norm(Xa[:, POS] - ref.evaluate(np.arange(n) * 0.01).pos, axis=1)
    return (
        _stats(step_ms, fb_ms, wall_ms, err, Ua, ctrl, status)
        | _own_time(step_ms, tot_ms)
        | {
            "_X": Xa,
            "_U": Ua,
        }
    )


def _own_time(step_ms: list[float], tot_ms: list[float]) -> dict:
    """acados' own ``time_tot`` beside the step time (empty for other backends)."""
    if not tot_ms:
        return {}
    tot = float(np.median(tot_ms))
    step = float(np.median(step_ms))
    return {
        "time_tot_median_ms": tot,
        "python_overhead_median_ms": float(np.median(np.subtract(step_ms, tot_ms))),
        "step_over_time_tot": step / tot if tot > 0 else math.nan,
    }


def _stats(step_ms, fb_ms, wall_ms, err, U, ctrl: PositionNmpc, status) -> dict:
    s = np.asarray(step_ms)
    viol = np.maximum(U - ctrl.ubu, 0) + np.maximum(ctrl.lbu - U, 0)
    return {
        "step_median_ms": float(np.median(s)),
        "step_p99_ms": float(np.percentile(s, 99)),
        "step_max_ms": float(np.max(s)),
        "feedback_median_ms": float(np.median(fb_ms)),
        "controller_median_ms": float(np.median(wall_ms)),
        "mean_error_m": float(np.mean(err)),
        "bound_violation": float(np.max(viol)),
        "failures": int(np.sum(np.asarray(status) != 0)),
    }


def dompc_closed_loop(duration: float) -> dict:
    """The same closed loop with do-mpc (IPOPT) on the same discrete model."""
    # do-mpc calls numpy functions on casadi values (casadi's legacy-conversion notice)
    warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")
    try:
        import do_mpc
    except ImportError as exc:
        raise BackendUnavailableError(f"do-mpc not importable: {exc}") from None
    cfg = bench_config(Backend.IPOPT)
    F = rk4(translational_ode(), cfg.Ts, cfg.rk4_steps)
    model = do_mpc.model.Model("discrete")
    x = model.set_variable("_x", "x", shape=(6, 1))
    u = model.set_variable("_u", "u", shape=(4, 1))
    xr = model.set_variable("_tvp", "xr", shape=(6, 1))
    model.set_rhs("x", F(x, u, np.array([MASS, 0, 0, 0])))
    model.setup()
    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = cfg.N
    mpc.settings.t_step = cfg.Ts
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes"}
    ur = np.array([0, 0, 0, MASS * GRAVITY])
    Wx, Wu, WN = (np.diag(w) for w in (cfg.W_x, cfg.W_u, cfg.W_N))
    ex, eu = x - xr, u - ur
    mpc.set_objective(lterm=0.5 * (ex.T @ Wx @ ex + eu.T @ Wu @ eu), mterm=0.5 * (ex.T @ WN @ ex))
    mpc.set_rterm(u=np.zeros(4))
    ctrl = PositionNmpc.__new__(PositionNmpc)
    tilt = math.radians(cfg.tilt_max_deg)
    ctrl.lbu = np.array([-tilt, -tilt, -np.inf, cfg.fz_min * MASS * GRAVITY])
    ctrl.ubu = np.array([tilt, tilt, np.inf, cfg.fz_max * MASS * GRAVITY])
    mpc.bounds["lower", "_u", "u"] = np.where(np.isfinite(ctrl.lbu), ctrl.lbu, -1e9)
    mpc.bounds["upper", "_u", "u"] = np.where(np.isfinite(ctrl.ubu), ctrl.ubu, 1e9)
    ref = CircleReference(duration=duration)
    tvp = mpc.get_tvp_template()
    state = {"t": 0.0}

    def tvp_fun(t_now: float):
        win = ref.window(state["t"], cfg.Ts, cfg.N + 1)
        for k in range(cfg.N + 1):
            tvp["_tvp", k, "xr"] = np.concatenate([win.pos[k], win.vel[k]])
        return tvp

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    plant = rk4(translational_ode(), 0.01, 10)
    xk = X0.copy()
    mpc.x0 = xk
    mpc.set_initial_guess()
    n = round(duration / 0.01)
    X, U, step_ms = [], [], []
    for k in range(n):
        state["t"] = k * 0.01
        t0 = time.perf_counter()
        uk = np.asarray(mpc.make_step(xk.reshape(-1, 1))).ravel()
        step_ms.append((time.perf_counter() - t0) * 1e3)
        X.append(xk.copy())
        U.append(uk.copy())
        xk = np.asarray(plant(xk, uk, np.array([MASS, 0, 0, 0]))).ravel()
    Xa, Ua = np.array(X), np.array(U)
    err = np.linalg.norm(Xa[:, POS] - ref.evaluate(np.arange(n) * 0.01).pos, axis=1)
    return _stats(step_ms, step_ms, step_ms, err, Ua, ctrl, [0] * n)


def nmhe_bench(log: dict, backend: Backend) -> dict:
    """Step times of the §3.4.1.2 NMHE (``M = 40``, 30 Hz) fed with a closed-loop log."""
    est = Nmhe(NmheConfig(backend=backend))
    X, U = log["_X"], log["_U"]
    every = round(100 / est.rate_hz)
    samples = list(range(0, len(X), every))
    times: list[float] = []
    tot: list[float] = []
    timer = est.solver if isinstance(est.solver, _TimesItself) else None
    i = 0
    # only full-window solves count; a short (quick) log is fed again until 60 solves are timed
    while len(times) < max(60, len(samples) - est.config.M - 5) and i < 20 * len(samples) + 200:
        k = samples[i % len(samples)]
        out = est.update(i * every * 0.01, measurement12(X[k], U[k]), U[k])
        if out.info["ready"] > 0.5:
            times.append(out.info["solve_time_ms"])
            if timer is not None:
                tot.append(timer.time_tot_ms)
        i += 1
    times, tot = times[5:], tot[5:]
    return {
        "step_median_ms": float(np.median(times)),
        "step_max_ms": float(np.max(times)),
        "estimate": [float(v) for v in out.params],
    } | _own_time(times, tot)


def _isolated(fn, *args):
    """Run ``fn(*args)`` in a fresh process, so that no backend's timings see another's state."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def run_ocp_benchmark(quick: bool = False, out: Path | None = None) -> dict:
    """Run the benchmark on every backend (and do-mpc); optionally write JSON to ``out``.

    Returns ``{"duration_s", "backends": {name: stats or {"skipped": reason}}, "nmhe": {...}}``.
    """
    duration = 1.0 if quick else 10.0
    result: dict = {"duration_s": duration, "backends": {}, "nmhe": {}}
    logs = {}
    for backend in (Backend.ACADOS, Backend.CASADI_RTI, Backend.IPOPT):
        try:
            r = _isolated(closed_loop, backend, duration)
        except BackendUnavailableError as exc:
            result["backends"][backend.value] = {"skipped": str(exc)}
            continue
        logs[backend] = r
        result["backends"][backend.value] = {k: v for k, v in r.items() if not k.startswith("_")}
    try:
        result["backends"]["do-mpc"] = _isolated(dompc_closed_loop, duration)
    except BackendUnavailableError as exc:
        result["backends"]["do-mpc"] = {"skipped": str(exc)}
    ref_log = logs.get(Backend.ACADOS) or logs.get(Backend.CASADI_RTI)
    for backend in (Backend.ACADOS, Backend.CASADI_RTI):
        if backend in logs and ref_log is not None:
            try:
                result["nmhe"][backend.value] = _isolated(nmhe_bench, ref_log, backend)
            except BackendUnavailableError as exc:
                result["nmhe"][backend.value] = {"skipped": str(exc)}
    b = result["backends"]
    if "step_median_ms" in b.get("acados", {}) and "step_median_ms" in b.get("do-mpc", {}):
        result["speedup_acados_vs_dompc"] = (
            b["do-mpc"]["step_median_ms"] / b["acados"]["step_median_ms"]
        )
    if out is not None:
        write_text(out, json.dumps(result, indent=2))
    return result


def format_table(result: dict) -> str:
    """A plain-text table of :func:`run_ocp_benchmark`'s result."""
    cols = (
        "step_median_ms",
        "step_p99_ms",
        "step_max_ms",
        "feedback_median_ms",
        "mean_error_m",
        "bound_violation",
        "failures",
    )
    head = f"{'backend':<12}" + "".join(f"{c:>20}" for c in cols)
    lines = [f"OCP benchmark, {result['duration_s']:.0f} s closed loop", head]
    for name, r in result["backends"].items():
        if "skipped" in r:
            lines.append(f"{name:<12}  skipped: {r['skipped']}")
            continue
        lines.append(f"{name:<12}" + "".join(f"{r[c]:>20.4g}" for c in cols))
    for name, r in result["backends"].items():
        if "time_tot_median_ms" in r:
            lines.append(_own_line(f"NMPC {name}", r))
    if "speedup_acados_vs_dompc" in result:
        lines.append(f"acados speed-up vs do-mpc: {result['speedup_acados_vs_dompc']:.1f}x")
    for name, r in result.get("nmhe", {}).items():
        if "skipped" in r:
            lines.append(f"NMHE {name:<12} skipped: {r['skipped']}")
        else:
            lines.append(
                f"NMHE {name:<12} step median {r['step_median_ms']:.3f} ms, max {r['step_max_ms']:.3f} ms"
            )
            if "time_tot_median_ms" in r:
                lines.append(_own_line(f"NMHE {name}", r))
    return "\n".join(lines)


def _own_line(label: str, r: dict) -> str:
    return (
        f"{label}: own time_tot median {r['time_tot_median_ms']:.3f} ms, step/time_tot "
        f"{r['step_over_time_tot']:.2f}, Python overhead median "
        f"{r['python_overhead_median_ms']:.3f} ms"
    )
