"""Thesis §3.4.2: learning-based cascade NMPC on the Talon tricopter (``nmhe/cascade-square``).

Run labels ``cascade`` (H-NMPC + L-NMPC with the nominal ``K_F, K_tau``) and ``cascade-nmhe``
(the 12-state NMHE feeding its estimates to both loops). The Talon starts on the ground with zero
state, climbs to the first corner of a 1.5 m square and flies it while ``K_F`` and ``K_tau``
jump by ±20 % in square waves (:class:`~aerolearn.sim.disturbances.CoefficientDrift`), with the
measurement noise of §3.4.2.2 (:data:`~aerolearn.sim.sensors.CASCADE_NOISE`), controller and
NMHE at 100 Hz.

Table 3.3 gives no rotor limit; the shipped Talon's ``omega_max = 1300 rad/s`` follows from
(3.9)-(3.11): the L-NMPC's 700 rad/s on top of the climb command at ``F_z* = m g`` and
``K_F - 20 %`` (918 rad/s) needs 1154 rad/s "without saturating the rotors" (the option
``omega_max`` overrides it; at 1000 rad/s the Talon crashes at the first K_F-low corner). Backend ``acados`` must run in a process where casadi's HPIPM was not
loaded (``aerolearn run nmhe/cascade-square`` in a fresh process; see docs/ocp.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.config import require
from aerolearn.experiments import metrics
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
    versus,
)
from aerolearn.experiments.flight import check_labels
from aerolearn.log import Log
from aerolearn.models import VehicleParams, load_vehicle
from aerolearn.ocp import Backend, acados_available
from aerolearn.parallel import derive_seed
from aerolearn.recipes import CASCADE_LABELS, build_cascade, declared_delays
from aerolearn.references import Square
from aerolearn.scenarios import FlightConfig, Scenario
from aerolearn.sim.disturbances import CoefficientDrift
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import simulate
from aerolearn.sim.sensors import CASCADE_NOISE
from aerolearn.sim.settings import RunnerConfig

LABELS = CASCADE_LABELS
#: §3.4.2.3: mean absolute errors x, y, z and mean Euclidean error (m), with NMHE
THESIS_ERRORS = (0.2204, 0.1202, 0.2639, 0.4278)
#: §3.4.2.3: L-NMPC mean absolute attitude errors phi, theta, psi (deg)
THESIS_ATTITUDE_DEG = (2.32, 4.05, 1.34)
#: §3.4.2.3: mean execution times NMHE, H-NMPC, L-NMPC, combined (ms, i7 3.4 GHz, ACADO)
THESIS_TIMES_MS = (2.0, 0.6, 0.7, 3.3)


@dataclass(frozen=True)
class CascadeSquareConfig:
    """``nmhe/cascade-square`` (thesis §3.4.2.3, Fig. 3.13).

    Attributes
    ----------
    vehicle : shipped parameter set (Table 3.3: ``tricopter-talon``)
    omega_max : rotor speed limit of the flown vehicle, rad/s; None = the parameter set's (see the
        module docstring)
    controllers : run labels, ``cascade`` and/or ``cascade-nmhe``
    backend : OCP backend of the three solvers (default acados, the fastest; where it cannot be
        loaded the run falls back to ``casadi-rti`` and the report says so)
    side, z, speed : square side (m), height (m), cruise speed (m/s)
    laps : laps of the square; t_start : hover time at the first corner before the square, s
    drift_amplitude : relative K_F and K_tau amplitude (thesis: 0.2)
    drift_period : square-wave period, s (K_tau lags by a quarter period)
    noise : measurement noise of §3.4.2.2 (else exact measurements)
    profile : the simulated world (``flight``: the Talon's mismatches of
        :mod:`aerolearn.sim.profile` with §3.4.2.2's noise; ``ideal``: the thesis's simulation)
    use_state_estimate : ``cascade-nmhe`` feeds back the NMHE's filtered state
    settle_s : estimation errors are averaged from this long after each switch, s
    """

    vehicle: str = "tricopter-talon"
    omega_max: float | None = None
    controllers: tuple[str, ...] = LABELS
    backend: Backend = Backend.ACADOS
    side: float = 1.5
    z: float = 1.0
    speed: float = 0.5
    laps: int = 2
    t_start: float = 3.0
    drift_amplitude: float = 0.2
    drift_period: float = 8.0
    noise: bool = True
    profile: PlantProfile = PlantProfile.FLIGHT
    use_state_estimate: bool = False
    settle_s: float = 1.0

    def __post_init__(self) -> None:
        check_labels(self.controllers, LABELS)
        require(isinstance(self.backend, Backend), "backend", "expected a Backend")
        require(
            self.omega_max is None or self.omega_max > 0, "omega_max", "must be positive (rad/s)"
        )
        require(self.side > 0 and self.speed > 0, "side", "side and speed must be positive")
        require(self.z > 0, "z", "must be positive (m)")
        require(self.laps >= 1, "laps", "must be >= 1")
        require(self.t_start >= 0, "t_start", "must be >= 0 (s)")
        require(0 <= self.drift_amplitude < 0.4, "drift_amplitude", "must be in [0, 0.4)")
        require(self.drift_period > 0, "drift_period", "must be positive (s)")
        require(self.settle_s >= 0, "settle_s", "must be >= 0 (s)")

    def reference(self) -> Square:
        """The square; its first corner is above the start point (0, 0)."""
        h = self.side / 2
        return Square(
            side=self.side,
            center=(h, h),
            z=self.z,
            speed=self.speed,
            laps=self.laps,
            t_start=self.t_start,
        )


#: the issue's band: estimates within 5 % of the truth from ``settle_s`` after a switch
BAND = 0.05


#: a change of a coefficient's truth between two samples larger than this share is a switch (the
#: flight profile's battery sag moves K_F by ~1e-6 per sample; the square waves by 20-40 %)
SWITCH_THRESHOLD = 1e-3


def switch_times(log: Log, names: tuple[str, ...]) -> np.ndarray:
    """Start of the log and every instant at which one of the truth columns ``names`` jumps (by
    more than :data:`SWITCH_THRESHOLD` of its value), s."""
    t = log.t
    jumps = []
    for n in names:
        x = log.truth_of(n)
        jumps.append(t[1:][np.abs(np.diff(x)) > SWITCH_THRESHOLD * np.abs(x[1:])])
    return np.unique(np.r_[t[0], *jumps])


def _series(log: Log, name: str, estimate: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Truth and estimate of coefficient ``name`` (``estimate``: a constant, e.g. the nominal)."""
    truth = log.truth_of(name)
    est = log.estimate_of(name) if estimate is None else np.broadcast_to(estimate, truth.shape)
    return truth, est


def band_entry_s(log: Log, name: str, estimate: np.ndarray | None = None) -> float:
    """Longest time after a switch of ``name`` until its estimate stays within :data:`BAND` up to
    the next switch of either coefficient, s (NaN without a switch)."""
    t = log.t
    truth, est = _series(log, name, estimate)
    every = switch_times(log, ("KF", "Ktau"))
    worst = float("nan")
    for s in switch_times(log, (name,))[1:]:
        later = every[every > s]
        seg = (t >= s) & (t < (later[0] if later.size else np.inf))
        bad = np.flatnonzero(~(np.abs(est[seg] / truth[seg] - 1.0) <= BAND))
        if not bad.size:
            entry = 0.0
        elif bad[-1] + 1 < seg.sum():
            entry = float(t[seg][bad[-1] + 1] - s)
        else:
            entry = float("inf")
        worst = entry if np.isnan(worst) else max(worst, entry)
    return worst


def coefficient_errors(
    log: Log, name: str, settle_s: float, estimate: np.ndarray | None = None
) -> dict[str, dict[str, float]]:
    """Relative error of coefficient ``name`` from ``settle_s`` s after each switch.

    Two readings of "after each switch": ``own`` (switches of ``name`` only; the other coefficient's
    switches then fall inside the window and their cross-coupling transients count) and ``any``
    (switches of either coefficient: every change of the plant restarts the settling time). Each
    gives ``mean``, ``p95`` and ``max`` of ``|estimate / truth - 1|`` and ``outside_band``, the share
    of samples beyond :data:`BAND`. ``estimate`` defaults to the logged estimate (a constant array
    scores the nominal value).
    """
    truth, est = _series(log, name, estimate)
    out: dict[str, dict[str, float]] = {}
    for reading, names in (("own", (name,)), ("any", ("KF", "Ktau"))):
        sw = switch_times(log, names)
        last = sw[np.searchsorted(sw, log.t, side="right") - 1]
        mask = (log.t - last >= settle_s) & np.isfinite(est)
        r = np.abs(est[mask] / truth[mask] - 1.0)
        if r.size == 0:
            out[reading] = dict.fromkeys(("mean", "p95", "max", "outside_band"), float("nan"))
            continue
        out[reading] = {
            "mean": float(np.mean(r)),
            "p95": float(np.percentile(r, 95)),
            "max": float(np.max(r)),
            "outside_band": float(np.mean(r > BAND)),
        }
    return out


def _median(x: np.ndarray) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def cascade_metrics(log: Log, settle_s: float, nominal: tuple[float, float]) -> dict[str, Any]:
    """Timings, L-NMPC attitude errors and coefficient errors of one run."""
    out: dict[str, Any] = {}
    ok = np.isfinite(log.ctrl["phi_star"])
    att = np.degrees(
        np.abs(
            log.state[ok, 6:9]
            - np.column_stack([log.ctrl[k][ok] for k in ("phi_star", "theta_star", "psi_star")])
        )
    )
    out["attitude_error_mean_deg"] = [float(v) for v in att.mean(axis=0)] if ok.any() else None
    times = {
        "h_nmpc": _median(log.ctrl["h_solve_time_ms"]),
        "l_nmpc": _median(log.ctrl["l_solve_time_ms"]),
    }
    total = log.ctrl["h_solve_time_ms"] + log.ctrl["l_solve_time_ms"]
    if "solve_time_ms" in log.est:
        times["nmhe"] = _median(log.est["solve_time_ms"])
        total = total + np.nan_to_num(log.est["solve_time_ms"])
        out["nmhe_failures"] = int(np.sum(log.est["status"] != 0))
    times["combined"] = _median(total)
    out["solve_time_median_ms"] = times
    out["fallback_steps"] = int(np.sum(log.ctrl["fallback"] > 0))
    detail: dict[str, dict[str, dict[str, float]]] = {}
    entry: dict[str, float] = {}
    for i, name in enumerate(("KF", "Ktau")):
        learned = name in log.meta.get("estimate_names", [])
        est = None if learned else np.asarray(nominal[i])
        detail[name] = coefficient_errors(log, name, settle_s, est)
        entry[name] = band_entry_s(log, name, est)
    out["coefficient_rel_error"] = detail
    out["coefficient_rel_error_mean"] = {n: d["own"]["mean"] for n, d in detail.items()}
    out["coefficient_band_entry_s"] = entry
    return out


def flown_vehicle(cfg: CascadeSquareConfig) -> VehicleParams:
    """The parameter set ``cfg.vehicle``, with ``cfg.omega_max`` when given."""
    if cfg.omega_max is None:
        return load_vehicle(cfg.vehicle)
    return load_vehicle(cfg.vehicle, omega_max=cfg.omega_max)


def cascade_scenario(cfg: CascadeSquareConfig) -> Scenario:
    """The Talon's square with K_F/K_tau drift and §3.4.2.2's noise (``talon-square.toml``)."""
    noise = CASCADE_NOISE if cfg.noise else (0.0,) * 12
    drift = CoefficientDrift(
        amplitude_kf=cfg.drift_amplitude,
        amplitude_ktau=cfg.drift_amplitude,
        period=cfg.drift_period,
    )
    return Scenario(
        name="Talon tricopter square with K_F / K_tau drift (thesis §3.4.2)",
        flight=FlightConfig(vehicle=cfg.vehicle, noise_std=noise, profile=cfg.profile),
        reference=cfg.reference(),
        disturbances=(drift,),
        x0=(0.0, 0.0, 0.0),
    )


def omega_max_note(omega_max: float, drift_amplitude: float) -> str:
    """The report's sentence on the rotor limit ``omega_max`` (rad/s) flown at the relative
    ``drift_amplitude`` of K_F and K_tau (the shipped Talon's limit is derived for the thesis's
    0.2; the module docstring)."""
    head = (
        f"Flown with omega_max = {omega_max:g} rad/s (not in Table 3.3; the shipped Talon's value "
        "is derived for the thesis's +-20 % drift: (3.9)-(3.11) need >= 1154 rad/s at K_F - 20 %)"
    )
    if abs(drift_amplitude - 0.2) < 1e-12:
        return head + "."
    return (
        head + f"; this run's drift is +-{drift_amplitude * 100:g} %, for which that derivation "
        "does not hold."
    )


def fly_cascade(label: str, cfg: CascadeSquareConfig, seed: int, progress: bool = False) -> Log:
    """One seeded flight of run label ``label``."""
    vehicle = flown_vehicle(cfg)
    scenario = cascade_scenario(cfg)
    world = scenario.flight.resolve_world(vehicle)
    delays = declared_delays(world)
    built = build_cascade(label, vehicle, cfg.backend, cfg.use_state_estimate, delays)
    ref = scenario.reference
    drift = scenario.disturbances[0]
    return simulate(
        vehicle,
        built.controller,
        ref,
        ref.duration,
        x0=np.zeros(12),
        estimator=built.estimator,
        disturbances=(drift, *world.disturbances),
        config=RunnerConfig(sensors=world.sensors),
        seed=seed,
        command_bounds=built.command_bounds,
        estimate_bounds=built.estimate_bounds or None,
        meta={
            "label": label,
            "experiment": CascadeSquareExperiment.name,
            "plant": world.meta(),
            "compute_latency_source": built.compute_latency_source,
        },
        initial_command=[0.0, 0.0, 0.0, 0.0],
        progress=progress,
        compute_latency_s=built.compute_latency_s,
    )


def coefficients_figure(logs: dict[str, Log]) -> Figure:
    """Estimated and true ``K_F, K_tau`` relative to nominal, with the bounds (3.12)."""
    fig = Figure(figsize=(8.0, 4.4), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    nominal = {"KF": 6.85e-6, "Ktau": 3.35e-7}
    for ax, name in zip(axes, ("KF", "Ktau"), strict=True):
        done = False
        for label, log in logs.items():
            if not done:
                ax.plot(log.t, log.truth_of(name) / nominal[name], "k--", lw=1.0, label="truth")
                done = True
            if name in log.meta.get("estimate_names", []):
                ax.plot(log.t, log.estimate_of(name) / nominal[name], lw=1.0, label=label)
                for b in log.meta["estimate_bounds"][name]:
                    ax.axhline(b / nominal[name], color="k", ls=":", lw=0.8)
        ax.set_ylabel(f"{name} / nominal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    axes[0].set_title("NMHE coefficient estimates (dotted: bounds (3.12))")
    axes[-1].set_xlabel("t [s]")
    return fig


def _f(v: Any, scale: float = 1.0, digits: int = 4) -> str:
    return "–" if v is None else f"{scale * v:.{digits}g}"


@register
class CascadeSquareExperiment(Experiment):
    """``nmhe/cascade-square``."""

    name = "nmhe/cascade-square"
    description = (
        "Cascade H-/L-NMPC with and without the K_F/K_tau NMHE, Talon tricopter on a 1.5 m "
        "square with ±20 % coefficient square waves (thesis §3.4.2, Fig. 3.13)."
    )
    config_cls = CascadeSquareConfig
    scenario_file = "talon-square"

    def scenario(self, cfg: CascadeSquareConfig) -> Scenario:
        """The flight of both cascade labels (:func:`cascade_scenario`)."""
        return cascade_scenario(cfg)

    def quick_config(self, cfg: CascadeSquareConfig) -> CascadeSquareConfig:
        return replace(cfg, laps=1, speed=1.0, t_start=1.5)

    def describe(self, cfg: CascadeSquareConfig) -> str:
        """The flown labels, vehicle, square and drift (the thesis's beside them)."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.vehicle}, a {cfg.side:g} m square at "
            f"{cfg.speed:g} m/s, z = {cfg.z:g} m, {cfg.laps} lap{'' if cfg.laps == 1 else 's'}, "
            f"with ±{100 * cfg.drift_amplitude:g} % K_F/K_tau square waves of "
            f"{cfg.drift_period:g} s (thesis §3.4.2, Fig. 3.13: the Talon, 1.5 m, ±20 %)."
        )

    def run(self, cfg: CascadeSquareConfig, ctx: RunContext) -> ExperimentResult:
        seed = derive_seed(ctx.seed, "flight")
        fallback: list[str] = []
        if cfg.backend is Backend.ACADOS:
            ok, why = acados_available()
            if not ok:
                fallback.append(f"acados unavailable ({why}): flown with casadi-rti.")
                cfg = replace(cfg, backend=Backend.CASADI_RTI)
        vehicle = flown_vehicle(cfg)
        nominal = (vehicle.KF, vehicle.Ktau)
        ref = cfg.reference()
        logs, runs = {}, {}
        for label in cfg.controllers:
            log = fly_cascade(label, cfg, seed, ctx.progress)
            logs[label] = log
            runs[label] = metrics.summary(log, reference=ref, transient_s=cfg.settle_s).to_json()
            runs[label] |= cascade_metrics(log, cfg.settle_s, nominal)
        rows = self._rows(runs)
        extra: dict[str, Any] = {
            "duration_s": ref.duration,
            "omega_max": vehicle.omega_max,
        }
        if all(lab in runs for lab in LABELS):
            a, b = (runs[lab]["euclidean_error_mean_m"] for lab in LABELS)
            extra["euclidean_improvement_pct"] = metrics.improvement_pct(a, b)
        delays = declared_delays(cascade_scenario(cfg).flight.resolve_world(vehicle))
        told = (
            [
                "The cascade labels are told this world's own loop delays and predict the state "
                f"over them (recipes.declared_delays): estimate latency {delays.measurement_s * 1e3:g}"
                f" ms, actuator delay {delays.actuator_s * 1e3:g} ms, motor lag "
                f"{delays.motor_lag_s * 1e3:g} ms, the plant profile's values, known exactly; how "
                "a wrong declaration fares is in docs/cascade.md."
            ]
            if delays.any
            else []
        )
        notes = [
            *told,
            "Actuator command: Omega_i = sqrt(Omega*_i^2 + Omega+_i^2) (thrusts add; a sum of "
            "speeds would give ~2 m g at the references).",
            omega_max_note(vehicle.omega_max, cfg.drift_amplitude),
            "Timings: this machine, backend "
            + cfg.backend.value
            + "; the thesis's are ACADO C code "
            "on a 3.4 GHz i7.",
            *fallback,
        ]
        figures = {"coefficients": coefficients_figure(logs)} if "cascade-nmhe" in logs else {}
        return ExperimentResult(
            runs=runs, logs=logs, figures=figures, extra=extra, thesis=rows, notes=notes
        )

    @staticmethod
    def _rows(runs: dict[str, dict[str, Any]]) -> list[ThesisRow]:
        rows: list[ThesisRow] = []
        for label in runs:
            r = runs[label]
            ax = r["abs_error_mean_m"]
            for i, c in enumerate("xyz"):
                rows.append(
                    ThesisRow(f"{label}: mean |{c} error| [m]", f"{THESIS_ERRORS[i]}", _f(ax[i]))
                )
            rows.append(
                ThesisRow(
                    f"{label}: mean Euclidean error [m]",
                    f"{THESIS_ERRORS[3]}",
                    _f(r["euclidean_error_mean_m"]),
                )
            )
            att = r.get("attitude_error_mean_deg") or [None] * 3
            for i, c in enumerate(("phi", "theta", "psi")):
                rows.append(
                    ThesisRow(
                        f"{label}: L-NMPC mean |{c} - {c}*| [deg]",
                        f"{THESIS_ATTITUDE_DEG[i]}",
                        _f(att[i], digits=3),
                    )
                )
            t = r["solve_time_median_ms"]
            for key, th in (("nmhe", 0), ("h_nmpc", 1), ("l_nmpc", 2), ("combined", 3)):
                if key in t:
                    rows.append(
                        ThesisRow(
                            f"{label}: {key} solve time, median [ms]",
                            f"{THESIS_TIMES_MS[th]} (mean)",
                            _f(t[key], digits=3),
                        )
                    )
            for name in ("KF", "Ktau"):
                for reading, what in (("own", "its own switches"), ("any", "any switch")):
                    e = r["coefficient_rel_error"][name][reading]
                    rows.append(
                        ThesisRow(
                            f"{label}: {name} relative error >= 1 s after {what}: "
                            "mean / p95 / max, share > 5 %",
                            "well assessed (Fig. 3.13d)",
                            f"{100 * e['mean']:.2f} / {100 * e['p95']:.1f} / {100 * e['max']:.1f} %,"
                            f" {100 * e['outside_band']:.1f} %",
                        )
                    )
                rows.append(
                    ThesisRow(
                        f"{label}: {name} longest time after its switch until within 5 % up to "
                        "the next switch [s]",
                        "–",
                        _f(r["coefficient_band_entry_s"][name], digits=3),
                    )
                )
        return rows
