"""Estimator replay: run an estimator over a recorded flight and write the usual report.

``aerolearn replay LOG --out DIR`` loads a flight log (:func:`aerolearn.io.load_flight_log`), finds
its airborne part, runs the estimator over it and writes ``metrics.json``, ``report.md``, figures
and the replayed log into ``DIR``.

What is estimated, and from which signals
------------------------------------------
A recorded flight gives thrust only as the autopilot's *normalized* command ``T`` (0..1), not in
newtons, so the quantity that the log determines is the **hover thrust** ``T_h``: the normalized
thrust whose force balances the weight (equivalently the thrust-to-weight ratio ``1 / T_h`` at full
thrust). With ``m a = F_max T R e_z - m g e_z`` and ``F_max = m g / T_h``:

``a = R e_z g T / T_h + f / T_h - g e_z``

which is aerolearn's translational model (``aerolearn.models.dynamics.translational_ode``) with the
input ``F_z = g T`` and the "mass" ``T_h`` (the world disturbance force ``[F_x, F_y]`` scales the
same way; ``a_dist = F / T_h`` is reported in m/s²).

* ``nmhe`` (default): the NMHE of thesis §3.4.1.2 (:class:`aerolearn.estimation.nmhe.Nmhe`)
  estimating ``[T_h, F_x, F_y]`` from the logged world velocity (``vehicle_local_position``), the
  logged attitude (``vehicle_attitude``) and the thrust command (``vehicle_thrust_setpoint``), at
  ``rate_hz`` over a window of ``M`` samples, with ``T_h`` bounded to ``hover_thrust_bounds``.
  The reported ``hover_thrust`` is the estimate at the end of the airborne part.
* ``ls``: batch linear least squares of the body-z specific force on the thrust command,
  ``acc_z = (g / T_h) T`` (``vehicle_acceleration``, ``vehicle_thrust_setpoint``) over the whole
  airborne part. It is also computed beside the NMHE as a cross-check (``hover_thrust_ls``).

PX4's own estimate (``hover_thrust_estimate``, a Kalman filter on the vertical acceleration) is
reported as ``px4_hover_thrust``: the median of its valid samples inside the airborne part.

Airborne part: :func:`aerolearn.io.spans.airborne_span` (the longest armed, not landed run above
the start).
"""

from __future__ import annotations

import enum
import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import write_text
from aerolearn.config import from_mapping, load_toml, require, to_mapping
from aerolearn.errors import ConfigError, LogFormatError
from aerolearn.estimation.nmhe import Nmhe, NmheConfig, velocity_ode
from aerolearn.experiments import plots
from aerolearn.experiments.base import ExperimentResult
from aerolearn.experiments.report import write_report
from aerolearn.io import load_flight_log
from aerolearn.io.spans import airborne_span, hover_thrust_ls, resample_log
from aerolearn.log import Log
from aerolearn.models.dynamics import rk4, to_translational
from aerolearn.models.layout import VEL
from aerolearn.models.params import GRAVITY, resolve_vehicle


class ReplayEstimator(enum.Enum):
    """Estimator of :func:`replay`."""

    NMHE = "nmhe"
    LS = "ls"


@dataclass(frozen=True)
class ReplayConfig:
    """Configuration of :func:`replay` (TOML-loadable).

    Attributes
    ----------
    estimator : which estimator to run (``nmhe`` or ``ls``)
    rate_hz : estimator rate and rate of the resampled log, Hz
    M : NMHE window length, samples
    hover_thrust_bounds : bounds of the hover-thrust estimate, normalized thrust
    force_bound : bound of the NMHE's ``|F_x|, |F_y|`` in the normalized model, m/s²
    min_height_m : height above the take-off point that counts as airborne, m
    """

    estimator: ReplayEstimator = ReplayEstimator.NMHE
    rate_hz: float = 30.0
    M: int = 40
    hover_thrust_bounds: tuple[float, float] = (0.05, 1.0)
    force_bound: float = 2.0
    min_height_m: float = 0.15

    def __post_init__(self) -> None:
        require(self.rate_hz > 0, "rate_hz", "must be positive (Hz)")
        require(self.M >= 2, "M", "must be >= 2")
        lo, hi = self.hover_thrust_bounds
        require(0 < lo < hi <= 1.0, "hover_thrust_bounds", "need 0 < lo < hi <= 1")
        require(self.force_bound > 0, "force_bound", "must be positive")
        require(self.min_height_m >= 0, "min_height_m", "must be >= 0 (m)")

    @classmethod
    def from_toml(cls, path: str | Path) -> ReplayConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


@dataclass
class ReplayResult:
    """What :func:`replay` returns.

    Attributes
    ----------
    metrics : the numbers written to ``metrics.json`` (``hover_thrust``, ``px4_hover_thrust``, ...)
    log : the airborne part of the flight with the estimates (``estimate``, ``est/*`` columns)
    figures : file stem -> matplotlib figure
    notes : plain-text remarks for the report
    """

    metrics: dict[str, Any]
    log: Log
    figures: dict[str, Any]
    notes: list[str]


def _run_nmhe(cfg: ReplayConfig, air: Log) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    nm = Nmhe(
        NmheConfig(
            M=cfg.M,
            rate_hz=cfg.rate_hz,
            estimate=("m", "Fx", "Fy"),
            mass_bounds=(cfg.hover_thrust_bounds[0], cfg.hover_thrust_bounds[1]),
            force_bound=cfg.force_bound,
        ),
        name="replay-nmhe",
    )
    n = len(air)
    est = np.empty((n, 3))
    info: dict[str, list[float]] = {}
    thrust = air.ctrl["thrust"]
    for i in range(n):
        out = nm.update(air.t[i], air.meas[i], np.array([0.0, 0.0, 0.0, GRAVITY * thrust[i]]))
        est[i] = out.params
        for k, v in out.info.items():
            if isinstance(v, int | float | bool):
                info.setdefault(k, []).append(float(v))
    return est, {k: np.asarray(v) for k, v in info.items() if len(v) == n}


def velocity_innovations(air: Log, hover: np.ndarray, f_xy: np.ndarray, dt: float) -> np.ndarray:
    """One-step velocity prediction errors (n, 3), m/s: measured ``v[k+1]`` minus the model's.

    The model is the normalized translational model of the module docstring with the estimates
    ``hover`` (n,) and ``f_xy`` (n, 2) of step ``k``; the last row is NaN-free zero-padded.
    """
    F = rk4(velocity_ode(), dt, steps=2)
    v = np.array([to_translational(x)[VEL] for x in air.meas])
    out = np.zeros((len(air), 3))
    for k in range(len(air) - 1):
        u = np.r_[air.meas[k, 6:9], GRAVITY * air.ctrl["thrust"][k]]
        p = np.r_[hover[k], f_xy[k], 0.0]
        out[k] = v[k + 1] - np.asarray(F(v[k], u, p)).ravel()
    return out


def _px4_value(log: Log, t0: float, t1: float) -> tuple[float | None, np.ndarray | None]:
    h = log.meta.get("px4_hover_thrust")
    if not h:
        return None, None
    t = np.asarray(h["t"])
    v = np.asarray(h["hover_thrust"])
    valid = np.asarray(h.get("valid", np.ones_like(v))) > 0.5
    inside = (t >= t0) & (t <= t1)
    pick = inside & valid if np.any(inside & valid) else inside
    if not pick.any():
        return None, None
    return float(np.median(v[pick])), np.column_stack(
        [t, v, np.asarray(h.get("hover_thrust_var", np.zeros_like(v)))]
    )


def replay(
    path: str | Path, config: ReplayConfig | None = None, vehicle: str | Path | None = None
) -> ReplayResult:
    """Replay the flight log ``path`` through the estimator of ``config``.

    ``vehicle`` (a vehicle TOML file or a shipped vehicle name) adds the thrust at full command in
    newtons, ``mass * g / T_h``. See the module docstring for what is estimated.
    """
    cfg = config or ReplayConfig()
    # the loader's warnings are held until the log is known to hold a flight: a log that cannot
    # be replayed gets its one error message alone
    with warnings.catch_warnings(record=True) as held:
        warnings.simplefilter("always")
        log = resample_log(load_flight_log(path, rate_hz=cfg.rate_hz), cfg.rate_hz)
        if "thrust" not in log.ctrl:
            raise LogFormatError(f"{path}: the log has no thrust command (ctrl['thrust'])")
        i0, i1 = airborne_span(log, cfg.min_height_m)
    for w in held:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    air = log.window(log.t[i0], log.t[i1 - 1] + 0.5 / cfg.rate_hz)
    if len(air) < cfg.M + 1:
        raise LogFormatError(
            f"{path}: only {len(air) / cfg.rate_hz:.2f} s airborne; the NMHE window needs "
            f"{(cfg.M + 1) / cfg.rate_hz:.2f} s"
        )
    notes: list[str] = []
    n_gap = int(np.sum(air.ctrl.get("gap", np.zeros(len(air))) > 0))
    if n_gap:
        notes.append(
            f"{n_gap} airborne samples lie inside a topic's gap (interpolated; see the warnings)"
        )
    metrics: dict[str, Any] = {
        "estimator": cfg.estimator.value,
        "airborne_from_s": float(air.t[0]),
        "airborne_to_s": float(air.t[-1]),
        "airborne_samples": len(air),
    }
    if "acc_z" in air.ctrl:
        h_ls, s_ls = hover_thrust_ls(air.ctrl["thrust"], air.ctrl["acc_z"])
        metrics["hover_thrust_ls"], metrics["hover_thrust_ls_std"] = h_ls, s_ls
    elif cfg.estimator is ReplayEstimator.LS:
        raise LogFormatError(f"{path}: the ls estimator needs the body specific force acc_z")
    else:
        h_ls = None
        notes.append("no accelerometer column (acc_z): no least-squares cross-check")
    n = len(air)
    lo, hi = cfg.hover_thrust_bounds
    if cfg.estimator is ReplayEstimator.NMHE:
        est, info = _run_nmhe(cfg, air)
        hover = est[:, 0]
        a_dist = est[:, 1:3] / est[:, :1]
        ready = info.get("ready", np.ones(n)) > 0.5
        metrics["hover_thrust"] = float(hover[-1])
        metrics["hover_thrust_median"] = float(np.median(hover[ready]))
        metrics["ax_dist_mps2"] = float(a_dist[-1, 0])
        metrics["ay_dist_mps2"] = float(a_dist[-1, 1])
        if "status" in info:
            metrics["solver_failures"] = int(np.sum(info["status"][ready] != 0))
        at_bound = np.isclose(hover[ready], lo) | np.isclose(hover[ready], hi)
        if at_bound.any():
            notes.append(
                f"the hover-thrust estimate sat on a bound in {int(at_bound.sum())} of "
                f"{int(ready.sum())} solved steps"
            )
        innov = velocity_innovations(air, hover, est[:, 1:3], 1.0 / cfg.rate_hz)
        f_xy = est[:, 1:3]
        notes.append(
            "before the first full window the NMHE returns its prior (clipped to the bounds); "
            "the innovation rms counts the first real-time iterations after it, which settle "
            "within a few samples; the median absolute innovation is the typical size"
        )
    else:
        assert h_ls is not None  # the ls estimator: acc_z was required above
        hover = np.full(n, h_ls)
        ready = np.ones(n, dtype=bool)
        a_dist = np.zeros((n, 2))
        f_xy = np.zeros((n, 2))
        info = {}
        metrics["hover_thrust"] = float(h_ls)
        innov = velocity_innovations(air, hover, f_xy, 1.0 / cfg.rate_hz)
    solved = ready if cfg.estimator is ReplayEstimator.NMHE else np.ones(n, dtype=bool)
    inn = innov[:-1][solved[:-1]]  # from the first full window on (before it, the prior)
    for j, ax in enumerate("xyz"):
        metrics[f"innovation_v{ax}_rms_mps"] = float(np.sqrt(np.mean(inn[:, j] ** 2)))
        metrics[f"innovation_v{ax}_median_abs_mps"] = float(np.median(np.abs(inn[:, j])))
    px4, px4_series = _px4_value(log, float(air.t[0]), float(air.t[-1]))
    metrics["px4_hover_thrust"] = px4
    if px4 is None:
        notes.append("the log has no hover-thrust estimate of its own (hover_thrust_estimate)")
    else:
        metrics["relative_difference"] = (metrics["hover_thrust"] - px4) / px4
    metrics["thrust_to_weight"] = 1.0 / metrics["hover_thrust"]
    if vehicle is not None:
        v = resolve_vehicle(vehicle)
        metrics["vehicle"] = v.name
        metrics["max_thrust_N"] = v.mass * GRAVITY / metrics["hover_thrust"]
    out_log = Log(
        t=air.t,
        state=air.state,
        meas=air.meas,
        ref_pos=air.ref_pos,
        ref_vel=air.ref_vel,
        ref_yaw=air.ref_yaw,
        command=air.command,
        actuators=air.actuators,
        truth=air.truth,
        estimate=np.column_stack([hover, a_dist]),
        ctrl=air.ctrl,
        est={
            # the solver record; est_m/est_Fx/est_Fy repeat `estimate` in the NMHE's names
            **{k: v for k, v in info.items() if not k.startswith("est_")},
            "innov_vx": innov[:, 0],
            "innov_vy": innov[:, 1],
            "innov_vz": innov[:, 2],
        },
        meta={
            **air.meta,
            "estimate_names": ["hover_thrust", "ax_dist", "ay_dist"],
            "estimate_bounds": {"hover_thrust": [lo, hi]},
            "label": f"replay-{cfg.estimator.value}",
        },
    )
    figures = {
        "flight": _flight_figure(log, air),
        "estimates": _estimate_figure(out_log, metrics, px4_series, h_ls),
        "innovations": _innovation_figure(out_log),
    }
    return ReplayResult(metrics=metrics, log=out_log, figures=figures, notes=notes)


def _figure(nrows: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, max(2.5, 2.3 * nrows)), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, np.atleast_1d(fig.subplots(nrows, 1, sharex=True))


def _flight_figure(log: Log, air: Log):
    fig, (a1, a2) = _figure(2)
    a1.plot(log.t, log.state[:, 2], "C0", lw=1.0, label="z (PX4 estimate)")
    a2.plot(log.t, log.ctrl["thrust"], "C1", lw=1.0, label="thrust command")
    for ax in (a1, a2):
        ax.axvspan(air.t[0], air.t[-1], color="0.85", label="airborne part")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    a1.set(ylabel="z [m] (up)", title="Recorded flight")
    a2.set(ylabel="thrust [-]", xlabel="t [s]")
    return fig


def _estimate_figure(log: Log, metrics: dict, px4: np.ndarray | None, h_ls: float | None):
    fig, axes = _figure(3)
    ax = axes[0]
    ax.plot(log.t, log.estimate[:, 0], "C0", lw=1.2, label=f"{metrics['estimator']} estimate")
    lo, hi = log.meta["estimate_bounds"]["hover_thrust"]
    ax.axhline(lo, color="k", ls=":", lw=1.0, label="bounds")
    ax.axhline(hi, color="k", ls=":", lw=1.0)
    if px4 is not None:
        m = (px4[:, 0] >= log.t[0]) & (px4[:, 0] <= log.t[-1])
        t, v, s = px4[m, 0], px4[m, 1], np.sqrt(np.maximum(px4[m, 2], 0))
        ax.plot(t, v, "C3", lw=1.2, label="PX4 hover_thrust_estimate")
        ax.fill_between(t, v - 2 * s, v + 2 * s, color="C3", alpha=0.2, label="PX4 ±2σ")
    if h_ls is not None:
        s = metrics.get("hover_thrust_ls_std", 0.0)
        ax.axhline(h_ls, color="C2", lw=1.0, ls="--", label="least squares (±2σ)")
        ax.axhspan(h_ls - 2 * s, h_ls + 2 * s, color="C2", alpha=0.15)
    est = log.estimate[:, 0]
    span = max(0.05, float(np.ptp(est[len(est) // 4 :])))
    mid = float(metrics["hover_thrust"])
    ax.set_ylim(max(0.0, mid - 4 * span), min(1.05, mid + 4 * span))
    ax.set(ylabel="hover thrust [-]", title="Hover thrust (normalized)")
    for j, name in enumerate(("ax_dist", "ay_dist")):
        axes[j + 1].plot(log.t, log.estimate[:, j + 1], f"C{j + 4}", lw=1.0, label=name)
        axes[j + 1].set(ylabel=f"{name} [m/s²]")
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(fontsize="small")
    axes[-1].set_xlabel("t [s]")
    return fig


def _innovation_figure(log: Log):
    fig, axes = _figure(3)
    for j, ax in enumerate("xyz"):
        v = log.est[f"innov_v{ax}"]
        axes[j].plot(log.t, v, f"C{j}", lw=1.0, label=f"rms {np.sqrt(np.mean(v**2)):.3f} m/s")
        axes[j].set(ylabel=f"$v_{ax}$ innov. [m/s]")
        axes[j].grid(True, alpha=0.3)
        axes[j].legend(fontsize="small")
    axes[0].set_title("One-step velocity innovations (measured − predicted)")
    axes[-1].set_xlabel("t [s]")
    return fig


def write_replay_report(
    result: ReplayResult, out_dir: str | Path, log_path: str | Path, config: ReplayConfig
) -> Path:
    """Write ``metrics.json``, ``report.md``, the figures and the replayed log; returns the report.

    ``metrics.json`` follows the layout of :mod:`aerolearn.experiments.report` (``runs`` holds one
    run, the estimator's label) and repeats ``hover_thrust`` and ``px4_hover_thrust`` at the top.
    """
    out = Path(out_dir)
    label = result.log.meta["label"]
    res = ExperimentResult(runs={label: result.metrics}, figures=result.figures, notes=result.notes)
    desc = f"Estimator replay of the flight log `{Path(log_path).name}`."
    write_report("replay", desc, config, res, out, seed=0, quick=False)
    plots.save(plots.commands({label: result.log}), out / "commands.png")
    result.log.save(out / "logs" / f"{label}.npz")
    doc = json.loads((out / "metrics.json").read_text())
    doc["log"] = str(log_path)
    doc["hover_thrust"] = result.metrics["hover_thrust"]
    doc["px4_hover_thrust"] = result.metrics["px4_hover_thrust"]
    write_text(out / "metrics.json", json.dumps(doc, indent=2, sort_keys=True) + "\n")
    report = out / "report.md"
    text = report.read_text()
    px4 = result.metrics["px4_hover_thrust"]
    summary = (
        f"\n**Hover thrust**: {result.metrics['hover_thrust']:.4f} ({result.metrics['estimator']})"
        + (f", PX4's own estimate {px4:.4f}" if px4 is not None else "")
        + (
            f", least squares {result.metrics['hover_thrust_ls']:.4f}"
            if "hover_thrust_ls" in result.metrics
            else ""
        )
        + ".\n"
    )
    text = text.replace("## Results\n", "## Results\n" + summary, 1)
    text += "\n![commands](commands.png)\n"
    write_text(report, text)
    return report


def config_from_args(estimator: str | None, config_file: str | None) -> ReplayConfig:
    """A :class:`ReplayConfig` from an optional TOML file and an optional estimator name."""
    data: dict[str, Any] = to_mapping(ReplayConfig())
    if config_file:
        data.update(load_toml(config_file))
    if estimator:
        valid = [e.value for e in ReplayEstimator]
        if estimator not in valid:
            raise ConfigError(f"--estimator {estimator}: expected one of {', '.join(valid)}")
        data["estimator"] = estimator
    return from_mapping(ReplayConfig, data, where=config_file or "replay")
