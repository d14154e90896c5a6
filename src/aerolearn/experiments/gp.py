"""Thesis chapter 5: GP-NMPC against NMPC and NMHE-NMPC in the outdoor wind (5.22).

Experiments (run labels ``nmpc``, ``nmpc-nmhe``, ``gp-nmpc`` by default; any label flies them):

* ``gp/wind-wall`` — the M100 flies the chalk-wall survey path (:class:`WallSurvey`, 0.5 m/s,
  4.5 m from the wall) in the wind (5.22) with δ = [0.5, 0.5, 0], f_m = 3 N, T = 10 s, σ_ω = 0.3
  (Fig. 5.4). The yaw is the path's constant wall-facing heading: the two inclined distance
  sensors are not modelled. Optional extra runs: the thesis's §5.5.1 NMHE-NMPC input reference
  (``nmpc-nmhe_thesis-ur``) and GP-NMPC with the pseudo-periodic kernel (``gp-nmpc_pp``).
* ``gp/wind-sweep`` — f_m x T grid (Fig. 5.4f) on Ray, heat maps of the improvement.
* ``gp/quarry-switch`` — §5.5.2's protocol: the NMPC flies 42 s collecting data, then GP-NMPC
  takes over in the same wind (label ``gp-nmpc`` with ``gp_switch_time``), against NMPC.

All NMPC variants fly the same weights so that the labels differ only in what they learn:
(3.6)'s by default (on this simulator they track better than ch.5's for every label, so using
ch.5's would weaken NMPC and NMHE-NMPC too), ch.5's with ``learning.nmpc_weights = "thesis-5"``.
The NMHE's bounds scale with the vehicle's mass.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.config import require
from aerolearn.control.nmpc import InputReference
from aerolearn.experiments import metrics, plots
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
    versus,
)
from aerolearn.experiments.flight import FlightConfig, check_labels, fly, guarded
from aerolearn.log import Log
from aerolearn.ocp.problem import Backend
from aerolearn.parallel import derive_seed, pmap
from aerolearn.recipes import GpOptions, LabelSettings, LearningOptions, NmheParams, NmpcWeights
from aerolearn.references.paths import WallSurvey
from aerolearn.scenarios import Scenario
from aerolearn.sim.disturbances import OutdoorWind
from aerolearn.sim.runner import initial_state

#: Fig. 5.4 (cm): Euclidean mean error of NMPC, NMHE-NMPC, GP-NMPC; per-axis errors
THESIS_EUCLIDEAN = {"nmpc": 55.29, "nmpc-nmhe": 46.31, "gp-nmpc": 35.63}
THESIS_AXES = {
    "nmpc": (42.62, 25.63, 2.93),
    "nmpc-nmhe": (36.29, 22.36, 2.39),
    "gp-nmpc": (27.48, 20.0, 1.97),
}
DEFAULT_LABELS = ("nmpc", "nmpc-nmhe", "gp-nmpc")


@dataclass(frozen=True)
class WindConfig:
    """The outdoor wind (5.22).

    Attributes
    ----------
    delta : direction weights (3,)
    f_m : mean force, N
    period : time period T, s
    sigma_w : standard deviation of the added white noise, N
    """

    delta: tuple[float, float, float] = (0.5, 0.5, 0.0)
    f_m: float = 3.0
    period: float = 10.0
    sigma_w: float = 0.3

    def disturbance(self) -> OutdoorWind:
        """The :class:`OutdoorWind` of these settings."""
        return OutdoorWind(delta=self.delta, f_m=self.f_m, period=self.period, sigma_w=self.sigma_w)


@dataclass(frozen=True)
class GpLearningOptions:
    """Controller settings shared by the chapter-5 experiments.

    Attributes
    ----------
    backend : OCP backend (``casadi-rti``, ``acados``; unset: acados wherever it loads)
    nmpc_rate_hz, nmhe_rate_hz : control and NMHE rates, Hz
    nmpc_weights : the weights of *every* NMPC label: ``thesis-3.6`` (default: the stronger set
        for all three on this simulator) or ``thesis-5`` (ch.5, W_N = 1.5 W_x)
    input_reference : NMPC input reference of ``nmpc``/``nmpc-nmhe`` (``feedforward``,
        ``constant`` or ``thesis-nmhe``)
    nmhe_params : NMHE parameters
    mass_bounds_rel : NMHE mass bounds as multiples of the vehicle mass
    force_bound : NMHE force bound, N
    gp_kernel : ``se`` or ``pseudo-periodic``
    gp_moment_matching : moment-matched horizon prediction
    gp_variance : ``tighten`` (bound back-off) or ``none``
    gp_long_s : sub-GP1's data, s (thesis 15)
    gp_fit_latency_s : simulated seconds from the end of sub-GP1's data until its hyperparameter
        fit (run off the loop) is used, s (:class:`aerolearn.learning.gp.MixtureConfig`; 10 s:
        the issue's 9.3 s on a quiet 2-core Xeon at 2.0 GHz, rounded up)
    gp_prior : a GP prior learned from a flight log (``aerolearn learn-gp``): sub-GP1 starts
        with its data and hyperparameters ("" = none)
    """

    backend: str | None = None
    nmpc_rate_hz: float = 50.0
    nmhe_rate_hz: float = 30.0
    nmpc_weights: str = "thesis-3.6"
    input_reference: str = "feedforward"
    nmhe_params: str = "m,Fx,Fy"
    mass_bounds_rel: tuple[float, float] = (0.8, 1.4)
    force_bound: float = 8.0
    gp_kernel: str = "se"
    gp_moment_matching: bool = True
    gp_variance: str = "tighten"
    gp_long_s: float = 15.0
    gp_fit_latency_s: float = 10.0
    gp_prior: str = ""

    def __post_init__(self) -> None:
        require(
            self.backend in (None, "casadi-rti", "acados"),
            "learning.backend",
            "casadi-rti or acados (unset: acados where it loads)",
        )
        require(self.nmpc_weights in ("thesis-5", "thesis-3.6"), "learning.nmpc_weights", "?")
        require(
            self.input_reference in ("feedforward", "constant", "thesis-nmhe"),
            "learning.input_reference",
            "'feedforward', 'constant' or 'thesis-nmhe'",
        )
        require(
            self.gp_kernel in ("se", "pseudo-periodic"), "learning.gp_kernel", "se|pseudo-periodic"
        )
        require(self.gp_variance in ("tighten", "none"), "learning.gp_variance", "tighten|none")
        require(
            0 < self.mass_bounds_rel[0] < 1 < self.mass_bounds_rel[1],
            "learning.mass_bounds_rel",
            "need lo < 1 < hi",
        )
        require(self.force_bound > 0 and self.gp_long_s > 0, "learning.force_bound", "> 0")
        require(self.gp_fit_latency_s >= 0, "learning.gp_fit_latency_s", "must be >= 0 (s)")

    @property
    def gp_from_s(self) -> float:
        """When a GP-NMPC without a prior can first fly its GP: ``gp_long_s + gp_fit_latency_s``."""
        return self.gp_long_s + self.gp_fit_latency_s

    def settings(
        self,
        mass: float,
        input_reference: str | None = None,
        gp_kernel: str | None = None,
        gp_switch_time: float = 0.0,
    ) -> LabelSettings:
        """The recipes' typed overrides for a vehicle of ``mass`` kg (and a variant's changes)."""
        learning = LearningOptions(
            backend=None if self.backend is None else Backend(self.backend),
            nmpc_rate_hz=self.nmpc_rate_hz,
            nmhe_rate_hz=self.nmhe_rate_hz,
            nmhe_params=NmheParams(self.nmhe_params),
            mass_bounds=(mass * self.mass_bounds_rel[0], mass * self.mass_bounds_rel[1]),
            force_bound=self.force_bound,
            input_reference=InputReference(input_reference or self.input_reference),
            nmpc_weights=NmpcWeights(self.nmpc_weights),
        )
        gp = GpOptions(
            kernel=gp_kernel or self.gp_kernel,
            moment_matching=self.gp_moment_matching,
            variance=self.gp_variance,
            switch_time=gp_switch_time,
            long_s=self.gp_long_s,
            fit_latency_s=self.gp_fit_latency_s,
            prior=self.gp_prior,
        )
        return LabelSettings(learning=learning, gp=gp)


@dataclass(frozen=True)
class WallPath:
    """The survey path (:class:`aerolearn.references.paths.WallSurvey`; thesis §5.5: 0.5 m/s, 4.5 m).

    Attributes
    ----------
    speed : m/s; wall_distance : m; width : pass length, m; z_min, z_max, row_spacing : m
    """

    speed: float = 0.5
    wall_distance: float = 4.5
    width: float = 6.0
    z_min: float = 1.5
    z_max: float = 3.5
    row_spacing: float = 1.0

    def reference(self) -> WallSurvey:
        """The reference path."""
        return WallSurvey(
            speed=self.speed,
            wall_distance=self.wall_distance,
            width=self.width,
            z_min=self.z_min,
            z_max=self.z_max,
            row_spacing=self.row_spacing,
        )


def _wind_shape(t: np.ndarray, wind: WindConfig) -> np.ndarray:
    """The noise-free part of (5.22) at times ``t``: (n, 3), N."""
    T = wind.period
    s = (
        0.5 * np.sin(4 * math.pi * t / T) ** 4
        + np.cos(math.pi * t / T) ** 3
        + np.sin(2 * math.pi * t / T) ** 2
        + np.sin(2 * math.pi * t / T)
    )
    return np.outer(wind.f_m * s, np.asarray(wind.delta))


def horizon_prediction_error(
    log: Log, wind: WindConfig, horizon_s: float = 0.3, t_from: float = 15.0
) -> dict[str, Any] | None:
    """RMS error (N, x and y) of the disturbance a run's NMPC assumed, at stage 0 and horizon end.

    GP-NMPC: its stage-0 and last-stage predictions; NMHE-NMPC: the estimate held constant over
    the horizon. Compared with the true force and with its noise-free part (5.22 without ω),
    from ``t_from`` s on (after sub-GP1 is built).
    """
    t = log.t
    k = round(horizon_s / float(np.median(np.diff(t))))
    sel = np.flatnonzero(t >= t_from)
    sel = sel[sel + k < len(t)]
    if sel.size < 10:
        return None
    if "gp_Fx" in log.ctrl:
        if np.nanmax(log.ctrl["gp_active"]) < 0.5:
            return None
        p0 = np.column_stack([log.ctrl["gp_Fx"], log.ctrl["gp_Fy"]])
        pe = np.column_stack([log.ctrl["gp_Fx_end"], log.ctrl["gp_Fy_end"]])
    elif "Fx" in log.meta.get("estimate_names", []):
        p0 = np.column_stack([log.estimate_of("Fx"), log.estimate_of("Fy")])
        pe = p0
    else:
        return None
    truth = log.truth[:, 1:3]
    smooth = _wind_shape(t, wind)[:, 0:2]

    def rms(a: np.ndarray) -> list[float]:
        return [float(v) for v in np.sqrt(np.nanmean(a * a, axis=0))]

    return {
        "stage0_vs_truth": rms(p0[sel] - truth[sel]),
        "end_vs_truth": rms(pe[sel] - truth[sel + k]),
        "stage0_vs_smooth": rms(p0[sel] - smooth[sel]),
        "end_vs_smooth": rms(pe[sel] - smooth[sel + k]),
        "horizon_s": horizon_s,
    }


def disturbance_figure(logs: dict[str, Log]) -> Figure:
    """Fig. 5.4e: learned (GP, with its 95 % band) and estimated (NMHE) forces against the truth."""
    fig = plots._new(2)
    axes = fig.subplots(2, 1, sharex=True)
    for i, (name, ax) in enumerate(zip(("Fx", "Fy"), axes, strict=True)):
        for j, (label, log) in enumerate(logs.items()):
            if j == 0:
                ax.plot(log.t, log.truth[:, 1 + i], color="0.6", lw=0.6, label="true")
            c = f"C{j % 10}"
            if "gp_Fx" in log.ctrl:
                key = "gp_" + name
                std = log.ctrl["gp_std_" + "xy"[i]]
                mean = log.ctrl[key]
                act = log.ctrl["gp_active"] > 0.5
                m = np.where(act, mean, np.nan)
                ax.plot(log.t, m, color=c, lw=0.9, label=f"{label} (GP, k=0)")
                ax.fill_between(
                    log.t,
                    m - 1.96 * std,
                    m + 1.96 * std,
                    color=c,
                    alpha=0.2,
                    lw=0,
                    label=f"{label} 95 %",
                )
            elif name in log.meta.get("estimate_names", []):
                ax.plot(log.t, log.estimate_of(name), color=c, lw=0.9, label=f"{label} (NMHE)")
        ax.set(ylabel=f"{name} [N]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=3)
    axes[0].set(title="Learned vs true disturbance")
    axes[-1].set(xlabel="t [s]")
    return fig


def axis_errors_figure(logs: dict[str, Log]) -> Figure:
    """Fig. 5.4c: absolute error per axis over time."""
    fig = plots._new(3)
    axes = fig.subplots(3, 1, sharex=True)
    for j, (label, log) in enumerate(logs.items()):
        e = np.abs(log.pos - log.ref_pos)
        for i, ax in enumerate(axes):
            ax.plot(log.t, e[:, i], color=f"C{j % 10}", lw=0.9, label=label)
    for i, ax in enumerate(axes):
        ax.set(ylabel=f"|{'xyz'[i]} error| [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    axes[-1].set(xlabel="t [s]")
    return fig


def _fmt_pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f} %"


def _cm(runs: dict[str, dict[str, Any]], key: str) -> str:
    v = runs.get(key, {}).get("euclidean_error_mean_m")
    return "–" if v is None else f"{100 * v:.2f}"


def _thesis_rows(runs: dict[str, dict[str, Any]]) -> list[ThesisRow]:
    rows = []
    for lab, val in THESIS_EUCLIDEAN.items():
        rows.append(ThesisRow(f"Euclidean mean error {lab} [cm]", f"{val}", _cm(runs, lab)))
    for lab, per_axis in THESIS_AXES.items():
        ours = runs.get(lab, {}).get("abs_error_mean_m")
        rows.append(
            ThesisRow(
                f"|x|, |y|, |z| mean error {lab} [cm]",
                ", ".join(f"{v}" for v in per_axis),
                "–" if ours is None else ", ".join(f"{100 * v:.2f}" for v in ours),
            )
        )

    def e(k):
        return runs.get(k, {}).get("euclidean_error_mean_m")

    rows.append(
        ThesisRow(
            "GP-NMPC improvement over NMPC (target >= 20 %)",
            "35.6 %",
            _fmt_pct(metrics.improvement_pct(e("nmpc"), e("gp-nmpc"))),
        )
    )
    rows.append(
        ThesisRow(
            "GP-NMPC improvement over NMHE-NMPC (target >= 10 %)",
            "23 %",
            _fmt_pct(metrics.improvement_pct(e("nmpc-nmhe"), e("gp-nmpc"))),
        )
    )
    if "nmpc-nmhe_thesis-ur" in runs:
        rows.append(
            ThesisRow(
                "GP-NMPC improvement over the thesis's NMHE-NMPC (u_r(4) = 1.2 m g - 2 F_z)",
                "23 %",
                _fmt_pct(metrics.improvement_pct(e("nmpc-nmhe_thesis-ur"), e("gp-nmpc"))),
            )
        )
    if "gp-nmpc_pp" in runs:
        rows.append(
            ThesisRow(
                "pseudo-periodic kernel vs SE (GP-NMPC Euclidean) [cm]",
                "– (future work §7.2)",
                f"{_cm(runs, 'gp-nmpc_pp')} vs {_cm(runs, 'gp-nmpc')}",
            )
        )
    gp = runs.get("gp-nmpc", {}).get("gp_step_time_ms")
    if gp:
        rows.append(
            ThesisRow(
                "GP update + horizon prediction per step, median [ms]",
                "≈ 59 (17 Hz on a laptop)",
                f"{gp['median']:.2f}",
            )
        )
    return rows


def _gp_metrics(log: Log, wind: WindConfig, t_from: float) -> dict[str, Any]:
    out: dict[str, Any] = {}
    hp = horizon_prediction_error(log, wind, t_from=t_from)
    if hp is not None:
        out["horizon_prediction_rmse_N"] = hp
    if "gp_time_ms" in log.ctrl:
        act = log.ctrl["gp_active"] > 0.5
        st = log.ctrl["gp_time_ms"][act]
        if st.size:
            out["gp_step_time_ms"] = {
                "median": float(np.median(st)),
                "p99": float(np.percentile(st, 99)),
                "max": float(np.max(st)),
            }
        out["gp_fallback_count"] = float(np.nanmax(log.ctrl["gp_fallback_count"]))
        out["gp_jitter_count"] = float(np.nanmax(log.ctrl["gp_jitter_count"]))
        out |= gp_fit_timing(log)
    return out


def gp_fit_timing(log: Log) -> dict[str, float | None]:
    """When a GP-NMPC run's background hyperparameter fit started (the end of sub-GP1's data) and
    when its result was used (s, None: never, or a prior made the GP ready from the start), and
    the longest its join blocked a step (ms, not counted as computation)."""

    def first(key: str) -> float | None:
        v = np.asarray(log.ctrl.get(key, []), dtype=float)
        v = v[np.isfinite(v)]
        return float(v[0]) if v.size else None

    wait = np.asarray(log.ctrl.get("offloop_wait_ms", []), dtype=float)
    wait = wait[np.isfinite(wait)]
    return {
        "gp_fit_started_s": first("gp_fit_started_s"),
        "gp_fit_arrived_s": first("gp_fit_arrived_s"),
        "gp_fit_wait_max_ms": float(np.max(wait)) if wait.size else None,
    }


def gp_fit_sentence(logs: dict[str, Log], latency_s: float) -> str | None:
    """The report's sentence on when each GP-NMPC run's hyperparameter fit arrived (None without
    a GP-NMPC run)."""
    parts = []
    for key, log in logs.items():
        if "gp_fit_started_s" not in log.ctrl:
            continue
        f = gp_fit_timing(log)
        t0, t1 = f["gp_fit_started_s"], f["gp_fit_arrived_s"]
        if t0 is None:
            parts.append(f"{key}: no fit in flight (a prior, or too short a flight)")
        elif t1 is None:
            parts.append(f"{key}: started at {t0:.2f} s, not used before the flight ended")
        else:
            wait = f["gp_fit_wait_max_ms"] or 0.0
            parts.append(
                f"{key}: started at {t0:.2f} s, used from {t1:.2f} s"
                + (f" (the step that joined it waited {wait:.0f} ms)" if wait >= 1.0 else "")
            )
    if not parts:
        return None
    realtime = any((lg.meta.get("compute") or {}).get("mode") == "realtime" for lg in logs.values())
    when = (
        "its own measured wall time later (--realtime)"
        if realtime
        else f"{latency_s:g} s later (learning.gp_fit_latency_s)"
    )
    return (
        "GP-NMPC's hyperparameter fit runs off the control loop, in a child process started "
        f"when sub-GP1's data are complete; its result is used {when}, and until then GP-NMPC "
        "flies the nominal model: " + "; ".join(parts) + ". A step's wait for the fit is not "
        "counted as its computation time."
    )


def _fly_set(
    name: str,
    runs_spec: list[tuple[str, str, LabelSettings]],
    flight: FlightConfig,
    ref: WallSurvey,
    wind: WindConfig,
    seed: int,
    progress: bool,
    duration: float | None = None,
    window: tuple[float, float] | None = None,
    t_from: float = 15.0,
) -> tuple[dict[str, Log], dict[str, dict[str, Any]]]:
    """Fly ``(key, label, settings)`` runs on the same seeded scenario.

    ``t_from`` (s): start of the horizon-prediction error statistics.
    """
    duration = ref.duration if duration is None else duration
    ev = ref.evaluate(0.0)
    x0 = initial_state(ev.pos[0], float(ev.yaw[0]))
    logs, runs = {}, {}
    for key, label, settings in runs_spec:
        log, error = guarded(
            functools.partial(
                fly,
                label,
                flight,
                ref,
                duration,
                (wind.disturbance(),),
                seed,
                x0=x0,
                settings=settings,
                meta={"experiment": name, "run": key},
                progress=progress,
            )
        )
        if log is None:  # a controller that raised ends its run, not the others
            runs[key] = error or {}
            continue
        logs[key] = log
        runs[key] = metrics.summary(log, window=window, reference=ref) | _gp_metrics(
            log, wind, t_from
        )
    return logs, runs


# ----------------------------------------------------------------------------- wind wall
@dataclass(frozen=True)
class WindWallConfig:
    """``gp/wind-wall`` (Fig. 5.4a-e).

    Attributes
    ----------
    flight : vehicle (the M100), sensors, plant
    controllers : run labels
    learning : controller settings
    wind : the wind (5.22)
    path : the survey path
    thesis_nmhe : also fly NMHE-NMPC with the thesis's §5.5.1 u_r (``nmpc-nmhe_thesis-ur``)
    compare_kernels : also fly GP-NMPC with the pseudo-periodic kernel (``gp-nmpc_pp``)
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    controllers: tuple[str, ...] = DEFAULT_LABELS
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    wind: WindConfig = field(default_factory=WindConfig)
    path: WallPath = field(default_factory=WallPath)
    thesis_nmhe: bool = True
    compare_kernels: bool = False

    def __post_init__(self) -> None:
        check_labels(self.controllers)


def _wall_specs(cfg: WindWallConfig) -> list[tuple[str, str, LabelSettings]]:
    m = cfg.flight.load_vehicle().mass
    specs = [(lab, lab, cfg.learning.settings(m)) for lab in cfg.controllers]
    if cfg.thesis_nmhe and "nmpc-nmhe" in cfg.controllers:
        specs.append(
            (
                "nmpc-nmhe_thesis-ur",
                "nmpc-nmhe",
                cfg.learning.settings(m, input_reference="thesis-nmhe"),
            )
        )
    if cfg.compare_kernels and "gp-nmpc" in cfg.controllers:
        specs.append(
            ("gp-nmpc_pp", "gp-nmpc", cfg.learning.settings(m, gp_kernel="pseudo-periodic"))
        )
    return specs


@register
class WindWallExperiment(Experiment):
    """``gp/wind-wall``."""

    name = "gp/wind-wall"
    description = (
        "NMPC vs NMPC-NMHE vs GP-NMPC, M100 surveying a chalk wall in the outdoor wind (5.22) "
        "(thesis §5.5.1, Fig. 5.4)."
    )
    config_cls = WindWallConfig
    scenario_file = "wind-wall-m100"

    def scenario(self, cfg: WindWallConfig) -> Scenario:
        """The M100's wall survey in the outdoor wind (``scenarios/wind-wall-m100.toml``)."""
        return Scenario(
            name="M100 wall survey in the outdoor wind (5.22) (thesis §5.5.1)",
            flight=cfg.flight,
            reference=cfg.path.reference(),
            disturbances=(cfg.wind.disturbance(),),
        )

    def describe(self, cfg: WindWallConfig) -> str:
        """The flown labels, vehicle, path and wind (the thesis's M100 and wind beside them)."""
        w = cfg.wind
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle} surveying a wall "
            f"({cfg.path.width:g} m passes at {cfg.path.speed:g} m/s) in the outdoor wind (5.22) "
            f"with f_m = {w.f_m:g} N, T = {w.period:g} s, sigma_w = {w.sigma_w:g} N (thesis "
            "§5.5.1, Fig. 5.4: the M100, f_m = 3 N, T = 10 s)."
        )

    def quick_config(self, cfg: WindWallConfig) -> WindWallConfig:
        return replace(
            cfg,
            path=replace(cfg.path, width=2.0, z_max=cfg.path.z_min),
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: WindWallConfig, ctx: RunContext) -> ExperimentResult:
        ref = cfg.path.reference()
        logs, runs = _fly_set(
            self.name,
            _wall_specs(cfg),
            cfg.flight,
            ref,
            cfg.wind,
            derive_seed(ctx.seed, "flight"),
            ctx.progress,
            t_from=cfg.learning.gp_from_s,
        )
        figures = {"disturbance": disturbance_figure(logs), "axis_errors": axis_errors_figure(logs)}
        notes = [
            f"Path: {ref.duration:.1f} s wall survey ({cfg.path.width} m passes at "
            f"z = {cfg.path.z_min}..{cfg.path.z_max} m, {cfg.path.speed} m/s, "
            f"{cfg.path.wall_distance} m from the wall); yaw = the constant wall-facing heading "
            "(the two distance sensors are not modelled).",
            f"All NMPC variants fly the same weights ({cfg.learning.nmpc_weights}); GP-NMPC "
            "uses bounds (5.21), NMPC/NMPC-NMHE (3.6)'s bounds scaled to the vehicle.",
            metrics.tilt_bound_sentence(logs),
            "GP-NMPC flies the nominal model until sub-GP1 is built (learning.gp_long_s s of "
            "data, then its hyperparameter fit's learning.gp_fit_latency_s s); the error means "
            "cover the whole flight.",
            "(5.18a)'s ||p_k||_Wp term is not used: p_k are data, the term is a constant. The GP "
            "variance backs the tilt/thrust bounds off instead (learning.gp_variance).",
        ]
        fit = gp_fit_sentence(logs, cfg.learning.gp_fit_latency_s)
        if fit:
            notes.append(fit)
        return ExperimentResult(
            runs=runs,
            logs=logs,
            figures=figures,
            extra={"duration_s": ref.duration},
            thesis=_thesis_rows(runs),
            notes=notes,
        )


# ----------------------------------------------------------------------------- quarry switch
@dataclass(frozen=True)
class QuarrySwitchConfig:
    """``gp/quarry-switch`` (§5.5.2): NMPC for ``switch_s`` s, then GP-NMPC in the same wind.

    Attributes
    ----------
    flight, learning, wind : as in ``gp/wind-wall``
    path : the survey path (long enough to fly well past the switch)
    switch_s : when GP-NMPC takes over, s (thesis: 42)
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    wind: WindConfig = field(default_factory=WindConfig)
    path: WallPath = field(default_factory=lambda: WallPath(width=12.0))
    switch_s: float = 42.0

    def __post_init__(self) -> None:
        require(self.switch_s >= 0, "switch_s", "must be >= 0 (s)")


@register
class QuarrySwitchExperiment(Experiment):
    """``gp/quarry-switch``."""

    name = "gp/quarry-switch"
    description = (
        "NMPC collects data for 42 s, then GP-NMPC takes over in the same wind (thesis §5.5.2, "
        "Fig. 5.5), against NMPC throughout."
    )
    config_cls = QuarrySwitchConfig

    def describe(self, cfg: QuarrySwitchConfig) -> str:
        """The switch time, vehicle and wind (the thesis's 42 s beside them)."""
        w = cfg.wind
        return (
            f"NMPC on the {cfg.flight.vehicle} collects data for {cfg.switch_s:g} s, then GP-NMPC "
            f"takes over in the same wind (f_m = {w.f_m:g} N, T = {w.period:g} s), against NMPC "
            "throughout (thesis §5.5.2, Fig. 5.5: 42 s)."
        )

    def quick_config(self, cfg: QuarrySwitchConfig) -> QuarrySwitchConfig:
        return replace(
            cfg,
            path=replace(cfg.path, width=6.0, z_max=cfg.path.z_min),
            switch_s=5.0,
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: QuarrySwitchConfig, ctx: RunContext) -> ExperimentResult:
        ref = cfg.path.reference()
        require(ref.duration > cfg.switch_s + 5, "switch_s", "the path ends too soon after it")
        m = cfg.flight.load_vehicle().mass
        specs = [
            ("nmpc", "nmpc", cfg.learning.settings(m)),
            ("gp-nmpc", "gp-nmpc", cfg.learning.settings(m, gp_switch_time=cfg.switch_s)),
        ]
        seed = derive_seed(ctx.seed, "flight")
        logs, runs = _fly_set(
            self.name, specs, cfg.flight, ref, cfg.wind, seed, ctx.progress, t_from=cfg.switch_s
        )
        after = {}
        for key, log in logs.items():
            s = metrics.summary(log, window=(cfg.switch_s, math.inf), reference=ref)
            b = metrics.summary(log, window=(0.0, cfg.switch_s), reference=ref)
            runs[key]["after_switch"] = {
                k: s[k] for k in ("euclidean_error_mean_m", "abs_error_mean_m")
            }
            runs[key]["before_switch"] = {
                k: b[k] for k in ("euclidean_error_mean_m", "abs_error_mean_m")
            }
            after[key] = s["euclidean_error_mean_m"]
        rows = [
            ThesisRow("NMPC Euclidean mean error [cm]", "50.24", _cm(runs, "nmpc")),
            ThesisRow(
                "GP-NMPC Euclidean mean error after the switch [cm] (NMPC same window)",
                "39.10",
                f"{100 * after['gp-nmpc']:.2f} (NMPC {100 * after['nmpc']:.2f})",
            ),
            ThesisRow(
                "improvement after the switch",
                "22.2 % (real flight, calmer day)",
                _fmt_pct(metrics.improvement_pct(after["nmpc"], after["gp-nmpc"])),
            ),
        ]
        notes = [
            "The thesis's numbers are from its real flight (a calmer day than (5.22)'s f_m = 3 N); "
            "ours are simulated in (5.22). Both runs fly the same seeded wind.",
            f"Before {cfg.switch_s} s both runs are the same NMPC (GP-NMPC collects data only).",
        ]
        fit = gp_fit_sentence(logs, cfg.learning.gp_fit_latency_s)
        if fit:
            notes.append(fit)
        return ExperimentResult(
            runs=runs,
            logs=logs,
            figures={"disturbance": disturbance_figure(logs)},
            extra={"switch_s": cfg.switch_s, "duration_s": ref.duration},
            thesis=rows,
            notes=notes,
        )


# ----------------------------------------------------------------------------- sweep
@dataclass(frozen=True)
class WindSweepConfig:
    """``gp/wind-sweep`` (Fig. 5.4f): f_m x T grid, σ_ω = 0.3.

    Attributes
    ----------
    flight, controllers, learning, path : as in ``gp/wind-wall``
    f_m : mean forces, N
    periods : time periods T, s
    sigma_w : wind noise, N
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    controllers: tuple[str, ...] = DEFAULT_LABELS
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    path: WallPath = field(default_factory=WallPath)
    f_m: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)
    periods: tuple[float, ...] = (2.0, 5.0, 10.0, 15.0, 20.0)
    sigma_w: float = 0.3

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(len(self.f_m) > 0 and min(self.f_m) >= 0, "f_m", "non-empty, >= 0 (N)")
        require(len(self.periods) > 0 and min(self.periods) > 0, "periods", "non-empty, > 0 (s)")


def _sweep_cell(job: tuple) -> dict[str, float]:
    """One (f_m, T) cell: every label's Euclidean mean error (m). Module level for Ray."""
    flight, labels, learning, path, wind, seed = job
    ref = path.reference()
    m = flight.load_vehicle().mass
    specs = [(lab, lab, learning.settings(m)) for lab in labels]
    _, runs = _fly_set(
        "gp/wind-sweep", specs, flight, ref, wind, seed, False, t_from=learning.gp_from_s
    )
    return {k: float(v["euclidean_error_mean_m"]) for k, v in runs.items()}


def sweep_figure(grid: dict[str, np.ndarray], f_m, periods, base: str) -> Figure:
    """Heat map of GP-NMPC's improvement over ``base`` (%) on the f_m x T grid."""
    fig = plots._new(1, height=4.0, width=6.0)
    ax = fig.subplots()
    imp = metrics.improvement_pct(grid[base], grid["gp-nmpc"])
    lim = float(np.nanmax(np.abs(imp))) if np.isfinite(imp).any() else 1.0
    im = ax.imshow(imp, origin="lower", cmap="RdBu", vmin=-lim, vmax=lim, aspect="auto")
    for i in range(len(f_m)):
        for j in range(len(periods)):
            ax.text(j, i, f"{imp[i, j]:.0f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(periods)), [f"{p:g}" for p in periods])
    ax.set_yticks(range(len(f_m)), [f"{f:g}" for f in f_m])
    ax.set(xlabel="T [s]", ylabel="f_m [N]", title=f"GP-NMPC improvement over {base} [%]")
    fig.colorbar(im, ax=ax)
    return fig


@register
class WindSweepExperiment(Experiment):
    """``gp/wind-sweep``."""

    name = "gp/wind-sweep"
    description = "Euclidean error over the wind's f_m x T grid (thesis Fig. 5.4f), on Ray."
    config_cls = WindSweepConfig

    def quick_config(self, cfg: WindSweepConfig) -> WindSweepConfig:
        return replace(
            cfg,
            f_m=(1.0, 3.0),
            periods=(2.0, 10.0),
            path=replace(cfg.path, width=2.0, z_max=cfg.path.z_min),
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: WindSweepConfig, ctx: RunContext) -> ExperimentResult:
        jobs, keys = [], []
        for i, fm in enumerate(cfg.f_m):
            for j, T in enumerate(cfg.periods):
                wind = WindConfig(f_m=fm, period=T, sigma_w=cfg.sigma_w)
                seed = derive_seed(ctx.seed, "cell", i, j)
                jobs.append((cfg.flight, cfg.controllers, cfg.learning, cfg.path, wind, seed))
                keys.append((i, j))
        res = pmap(
            _sweep_cell,
            jobs,
            workers=ctx.workers,
            address=ctx.address,
            desc="wind cells",
            progress=ctx.progress,
            checkpoint_dir=ctx.checkpoint_dir,
        )
        shape = (len(cfg.f_m), len(cfg.periods))
        grid = {lab: np.full(shape, np.nan) for lab in cfg.controllers}
        for (i, j), r in zip(keys, res, strict=True):
            for lab, v in r.items():
                grid[lab][i, j] = v
        runs = {
            lab: {
                "euclidean_error_mean_m": float(np.nanmean(g)),
                "grid_euclidean_error_cm": (100 * g).round(2).tolist(),
            }
            for lab, g in grid.items()
        }
        figures = {}
        rows = []
        if "gp-nmpc" in grid:
            for base in ("nmpc", "nmpc-nmhe"):
                if base in grid:
                    figures[f"improvement_vs_{base}"] = sweep_figure(
                        grid, cfg.f_m, cfg.periods, base
                    )
                    imp = metrics.improvement_pct(grid[base], grid["gp-nmpc"])
                    wi, wj = np.unravel_index(np.nanargmin(imp), imp.shape)
                    rows.append(
                        ThesisRow(
                            f"GP-NMPC vs {base}: cells won / all, worst cell",
                            "weakest at f_m = 1 N, T = 2 s",
                            f"{int(np.sum(imp > 0))}/{imp.size}, worst {imp[wi, wj]:.1f} % at "
                            f"f_m = {cfg.f_m[wi]:g} N, T = {cfg.periods[wj]:g} s",
                        )
                    )
        return ExperimentResult(
            runs=runs,
            figures=figures,
            extra={
                "f_m": list(cfg.f_m),
                "periods": list(cfg.periods),
                "grid_euclidean_error_cm": {
                    k: (100 * g).round(2).tolist() for k, g in grid.items()
                },
            },
            thesis=rows,
            notes=["Rows of each grid: f_m; columns: T. One seed per cell."],
        )
