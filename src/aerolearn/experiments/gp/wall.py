"""Pieces shared by chapter 5's experiments: the wind (5.22), the GP settings of the labels, the
wall-survey path, one set of seeded flights and its GP metrics."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.control.nmpc import InputReference
from aerolearn.experiments import metrics
from aerolearn.experiments.flight import FlightConfig, fly, guarded
from aerolearn.log import Log
from aerolearn.ocp.problem import Backend
from aerolearn.recipes import GpOptions, LabelSettings, LearningOptions, NmheParams, NmpcWeights
from aerolearn.references.paths import WallSurvey
from aerolearn.sim.runner import initial_state
from aerolearn.sim.wind import OutdoorWind, wind_shape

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
    s = wind_shape(t, wind.period, np.sin, np.cos)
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
        runs[key] = metrics.summary(log, window=window, reference=ref).to_json() | _gp_metrics(
            log, wind, t_from
        )
    return logs, runs
