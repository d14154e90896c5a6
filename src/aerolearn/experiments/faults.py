"""``faults/campaign``: randomized fault injection on every run label, survival and excursion.

Each fault type of :class:`~aerolearn.sim.faults.FaultKind` is flown ``runs`` times on every run
label through the same scenario (default: the shipped ``circle``, shortened to ``flight_time``);
run ``i`` of a fault type draws its onset, duration, magnitude or sign, direction and seed from
``derive_seed(seed, "fault", kind, "run", i)`` (:func:`draw_fault`), so every label meets the
identical fault and the numbers do not depend on the number of workers. The recipes are built for
the nominal vehicle and are not told of the fault (a payload lost in flight is not announced).

The Talon cascade of :mod:`aerolearn.experiments.cascade` (``cascade``, ``cascade-nmhe``) flies the
model-mismatch faults (mass change, inertia mismatch, unmodelled drag; ``cascade_kinds``) on its
square with the thesis's K_F / K_tau drift and noise: its NMHE models the plant exactly and has no
process noise, so a mismatch shows what it does when the plant is not its model.

A run *survives* when its exit status is ``ok`` (:class:`~aerolearn.sim.runner.ExitStatus`: no
crash, fly-away, non-finite state, and it tracked within the runner's ``diverged`` thresholds). A
run that raises is recorded as the status ``exception`` with its type and message, never raised.
For a reference jump the runner's peak and fly-away thresholds are raised by the jump and its mean
threshold by the jump times 2 s over the flight (a 5 m step is covered in about 2 s): the jump itself
is not a loss. Per fault type and label the report gives runs survived of ``runs``, the
maximum position excursion from the reference after ``settle_s`` (m; for a reference jump it
includes the jump),
command-bound violations and the mean fraction of the flight an estimate sat at a bound,
fallbacks per 1,000 controller steps (the controller's ``fallback``, the PID's ``held``; the
estimator's separately), non-finite commands of the controllers themselves (before any actuator
saturation) and exceptions.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.atomic import jsonable, write_text
from aerolearn.config import require
from aerolearn.experiments import cascade as cas
from aerolearn.experiments import metrics, plots
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    FailurePolicy,
    RunContext,
    register,
)
from aerolearn.experiments.flight import fly_built
from aerolearn.log import Log
from aerolearn.models import GRAVITY
from aerolearn.ocp import Backend, acados_available
from aerolearn.parallel import derive_seed, pmap
from aerolearn.recipes import (
    CASCADE_LABELS,
    FlightSetting,
    GpOptions,
    LabelSettings,
    LearningOptions,
    build,
    build_cascade,
    check_labels,
    declared_delays,
)
from aerolearn.scenarios import mass_range, resolve
from aerolearn.sim.faults import Fault, FaultKind, applies, inject, low_level_scale
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import RunnerConfig

#: channel groups a sensor fault may hit (name -> state indices)
CHANNEL_GROUPS = {
    "all": tuple(range(12)),
    "position": (0, 1, 2),
    "velocity": (3, 4, 5),
    "attitude": (6, 7, 8),
    "rates": (9, 10, 11),
}

#: the status of a run that raised
EXCEPTION = "exception"

#: labels that take a declared measurement delay (the NMPC recipes)
DELAY_LABELS = ("nmpc", "nmpc-nmhe")


def delay_rows(delay_s: float) -> tuple[str, str]:
    """The table rows of the fixed-delay check: (undeclared, declared)."""
    return f"late-{delay_s:g}s", f"late-{delay_s:g}s-declared"


@dataclass(frozen=True)
class FaultCampaignConfig:
    """``faults/campaign``.

    Attributes
    ----------
    scenario : shipped scenario name or TOML path flown by ``labels``
    labels : run labels (recipes) flown on every fault type
    kinds : fault types (:class:`~aerolearn.sim.faults.FaultKind` values; ``none`` is the baseline)
    runs : randomized runs per fault type and label
    gp_runs : runs of ``gp-nmpc`` per fault type (None: ``runs``); its one-time GP
        hyperparameter fit costs 5-20 s of CPU per run, ten times a whole NMPC-NMHE flight
    gp_long_s : seconds of data in ``gp-nmpc``'s sub-GP1 (the recipe's ``gp.long_s``, thesis 15):
        the GP predicts from then on, so it is short enough for the faults to meet an active GP
    flight_time : flight length, s (the scenario's reference is cut there)
    cascade_labels : cascade labels flown on ``cascade_kinds`` (empty: none)
    cascade_kinds : fault types the cascade flies (the model mismatches and the baseline)
    cascade_laps : laps of the cascade's square (its flight is the square's whole duration)
    settle_s : the maximum excursion is measured from this time on, s (before it the vehicle
        takes off or joins the reference; every fault's onset is later, and the whole-flight
        model mismatches are measured from then on too)
    onset_fraction : (lo, hi) onset of a fault as a fraction of the flight
    duration_fraction : (lo, hi) duration of a transient fault as a fraction of the flight
    outlier_sigma : size of an outlier, multiples of the channel's noise sigma
    mass_change : relative mass change (random sign), to the end of the flight
    inertia_change : relative inertia mismatch (random sign), whole flight
    jump_m : reference jump, m (random horizontal direction), to the end of the flight
    wind_factor : (lo, hi) wind force as a multiple of the NMHE's force bound
    drag_range : (lo, hi) unmodelled linear drag coefficient, N s/m
    saturation_range : (lo, hi) thrust cap as a fraction of the hover thrust
    late_range : (lo, hi) extra measurement delay, s
    rate_range : (lo, hi) per-sample probability of NaN, drop and solver-failure faults
    outlier_rate_range : (lo, hi) per-sample probability of an outlier
    delay_check_s : extra measurement delay of the two fixed-delay rows, s (0: no such rows):
        ``late-<d>s`` (the delay over the whole flight, not declared to the controller) and
        ``late-<d>s-declared`` (the same delay declared: the NMPC predicts the state forward)
    delay_labels : labels flown on the fixed-delay rows (those that take a declared delay), where
        they are among ``labels``
    tilt_max_deg : the tilt limit of every recipe label, deg (one for all, so that a wind beyond
        ``m g tan(tilt)`` is beyond every label's authority alike; the recipes' own: 20, and 40
        for ``gp-nmpc``)
    profile : the simulated world every flight of the campaign flies in (the faults come on top)
    """

    scenario: str = "circle"
    profile: PlantProfile = PlantProfile.FLIGHT
    labels: tuple[str, ...] = ("pid", "sl-flc", "nmpc-nmhe", "gp-nmpc")
    kinds: tuple[str, ...] = tuple(k.value for k in FaultKind)
    runs: int = 10
    gp_runs: int | None = 5
    gp_long_s: float = 3.0
    flight_time: float = 20.0
    cascade_labels: tuple[str, ...] = CASCADE_LABELS
    cascade_kinds: tuple[str, ...] = (
        "none",
        "mass-change",
        "inertia-mismatch",
        "unmodelled-drag",
    )
    cascade_laps: int = 1
    settle_s: float = 4.0
    onset_fraction: tuple[float, float] = (0.25, 0.5)
    duration_fraction: tuple[float, float] = (0.05, 0.25)
    outlier_sigma: float = 10.0
    mass_change: float = 0.4
    inertia_change: float = 0.2
    jump_m: float = 5.0
    wind_factor: tuple[float, float] = (1.25, 2.0)
    drag_range: tuple[float, float] = (0.3, 1.0)
    saturation_range: tuple[float, float] = (0.8, 1.2)
    late_range: tuple[float, float] = (0.05, 0.3)
    rate_range: tuple[float, float] = (0.3, 1.0)
    outlier_rate_range: tuple[float, float] = (0.05, 0.3)
    delay_check_s: float = 0.3
    delay_labels: tuple[str, ...] = ("nmpc-nmhe",)
    tilt_max_deg: float = 20.0

    def __post_init__(self) -> None:
        check_labels(self.labels)
        require(0 < self.tilt_max_deg < 90, "tilt_max_deg", "must be in (0, 90) deg")
        require(0 <= self.delay_check_s <= 1.0, "delay_check_s", "must be in [0, 1] s")
        if self.delay_check_s > 0:
            check_labels(self.delay_labels, DELAY_LABELS)
        if self.cascade_labels:
            check_labels(self.cascade_labels, CASCADE_LABELS)
        known = {k.value for k in FaultKind}
        for name in ("kinds", "cascade_kinds"):
            bad = [k for k in getattr(self, name) if k not in known]
            require(
                not bad, name, f"unknown fault type(s) {bad}; known: {', '.join(sorted(known))}"
            )
        require(
            len(self.kinds) > 0 or bool(self.cascade_labels and self.cascade_kinds),
            "kinds",
            "needs at least one fault type",
        )
        require(isinstance(self.runs, int) and self.runs >= 1, "runs", "must be an integer >= 1")
        require(
            self.gp_runs is None or (isinstance(self.gp_runs, int) and self.gp_runs >= 1),
            "gp_runs",
            "must be an integer >= 1 or unset",
        )
        require(self.gp_long_s > 0, "gp_long_s", "must be positive (s)")
        require(
            math.isfinite(self.flight_time) and self.flight_time > 1.0,
            "flight_time",
            "must be > 1 s",
        )
        require(self.cascade_laps >= 1, "cascade_laps", "must be >= 1")
        require(self.settle_s >= 0, "settle_s", "must be >= 0 (s)")
        for name in (
            "onset_fraction",
            "duration_fraction",
            "wind_factor",
            "drag_range",
            "saturation_range",
            "late_range",
            "rate_range",
            "outlier_rate_range",
        ):
            lo, hi = getattr(self, name)
            require(
                0 <= lo <= hi and math.isfinite(hi), name, "must be (lo, hi) with 0 <= lo <= hi"
            )
        require(self.onset_fraction[1] < 1, "onset_fraction", "the onset must be inside the flight")
        for name in ("rate_range", "outlier_rate_range"):
            require(getattr(self, name)[1] <= 1, name, "probabilities are <= 1")
        require(0 <= self.mass_change < 1, "mass_change", "must be in [0, 1)")
        require(0 <= self.inertia_change < 1, "inertia_change", "must be in [0, 1)")
        require(self.jump_m >= 0 and self.outlier_sigma >= 0, "jump_m", "sizes must be >= 0")


def draw_fault(
    kind: FaultKind,
    rng: np.random.Generator,
    flight_time: float,
    cfg: FaultCampaignConfig,
    force_bound: float,
    seed: int,
) -> Fault:
    """One randomized fault of ``kind`` for a flight of ``flight_time`` s.

    ``force_bound`` is the NMHE's force bound, N (the wind is a multiple of it).
    """
    u = rng.uniform
    onset = u(*cfg.onset_fraction) * flight_time
    duration = u(*cfg.duration_fraction) * flight_time
    sign = float(rng.choice((-1.0, 1.0)))
    group = CHANNEL_GROUPS[str(rng.choice(list(CHANNEL_GROUPS)))]
    azimuth = u(0.0, 2.0 * math.pi)
    base: dict[str, Any] = {"kind": kind, "onset_s": onset, "duration_s": duration, "seed": seed}
    k = FaultKind
    if kind is k.NONE:
        return Fault(k.NONE, seed=seed)
    if kind is k.NAN_MEASUREMENT:
        value = math.nan if rng.random() < 0.5 else math.inf
        return Fault(**base, magnitude=value, sign=sign, rate=u(*cfg.rate_range), channels=group)
    if kind is k.DROPPED_MEASUREMENT:
        return Fault(**base, rate=u(*cfg.rate_range))
    if kind is k.LATE_MEASUREMENT:
        return Fault(**base, magnitude=u(*cfg.late_range))
    if kind is k.OUTLIER:
        return Fault(
            **base, magnitude=cfg.outlier_sigma, rate=u(*cfg.outlier_rate_range), channels=group
        )
    if kind is k.SOLVER_FAILURE:
        return Fault(**base, rate=u(*cfg.rate_range))
    if kind is k.ACTUATOR_SATURATION:
        return Fault(**base, magnitude=u(*cfg.saturation_range))
    if kind is k.MASS_CHANGE:
        return Fault(**(base | {"duration_s": math.inf}), magnitude=cfg.mass_change, sign=sign)
    if kind is k.WIND_BEYOND_BOUNDS:
        return Fault(**base, magnitude=u(*cfg.wind_factor) * force_bound, azimuth_rad=azimuth)
    if kind is k.FROZEN_SENSOR:
        return Fault(**base, channels=group)
    if kind is k.REFERENCE_JUMP:
        return Fault(**(base | {"duration_s": math.inf}), magnitude=cfg.jump_m, azimuth_rad=azimuth)
    if kind is k.INERTIA_MISMATCH:
        return Fault(kind, magnitude=cfg.inertia_change, sign=sign, seed=seed)
    if kind is k.UNMODELLED_DRAG:
        return Fault(kind, magnitude=u(*cfg.drag_range), seed=seed)
    raise AssertionError(kind)  # pragma: no cover - every kind is drawn above


def runner_for(fault: Fault, base: RunnerConfig, flight_time: float) -> RunnerConfig:
    """The runner settings of a faulted flight (see the module docstring for the jump)."""
    cfg = base
    if fault.kind is FaultKind.INERTIA_MISMATCH:
        ll = base.plant.low_level
        k = low_level_scale(fault)
        cfg = replace(
            cfg,
            plant=replace(base.plant, low_level=replace(ll, rate_authority=ll.rate_authority * k)),
        )
    if fault.kind is FaultKind.REFERENCE_JUMP:
        j = fault.magnitude
        cfg = replace(
            cfg,
            fly_away_m=cfg.fly_away_m + j,
            diverged_peak_m=cfg.diverged_peak_m + j,
            diverged_mean_m=cfg.diverged_mean_m + j * 2.0 / flight_time,
        )
    return cfg


@dataclass(frozen=True)
class FaultJob:
    """One faulted flight (picklable: it may run as a Ray task).

    Attributes
    ----------
    label : run label
    fault : the fault
    seed : the flight's seed (sensor noise, disturbances)
    scenario : scenario of a recipe label
    flight_time : s (a cascade label flies its whole square)
    cascade_laps : laps of a cascade label's square
    gp_long_s : ``gp-nmpc``'s sub-GP1 duration, s
    settle_s : the excursion is measured from then on, s
    row : the table row ("": the fault type's name)
    declared_delay_s : measurement delay declared to the recipe, s
    tilt_max_deg : tilt limit of a recipe label, deg (None: the recipe's own)
    profile : the simulated world of the flight
    """

    label: str
    fault: Fault
    seed: int
    scenario: str
    flight_time: float
    cascade_laps: int = 1
    gp_long_s: float = 15.0
    settle_s: float = 0.0
    row: str = ""
    declared_delay_s: float = 0.0
    tilt_max_deg: float | None = None
    profile: PlantProfile = PlantProfile.FLIGHT

    @property
    def row_name(self) -> str:
        """The table row of this flight."""
        return self.row or self.fault.kind.value


def _count(log: Log, *keys: str) -> int:
    for key in keys:
        if key in log.ctrl:
            return int(np.sum(np.asarray(log.ctrl[key], dtype=float) > 0.5))
    return 0


def excursion_m(log: Log, settle_s: float = 0.0) -> float:
    """Peak distance of the true position from the reference over ``t >= settle_s``, m.

    NaN when no finite row is left (a run that ended before ``settle_s``: then the whole run).
    """
    e = np.linalg.norm(np.asarray(log.pos) - np.asarray(log.ref_pos), axis=1)
    ok = np.isfinite(e)
    late = ok & (np.asarray(log.t) >= settle_s)
    use = late if np.any(late) else ok
    return float(np.max(e[use])) if np.any(use) else math.nan


def run_summary(log: Log, settle_s: float = 0.0, onset_s: float = 0.0) -> dict[str, Any]:
    """The per-run figures of a campaign from one log (JSON-ready).

    ``settle_s`` : the excursion is measured from then on, s (the take-off and the start of the
    reference are not a fault's doing); ``onset_s`` : the fault's onset, s (the time at a command
    bound is counted from the later of the two)
    """
    tr = log.meta.get("tracking") or {}
    raw = np.asarray(log.ctrl.get("raw_nonfinite", np.zeros(len(log.t))), dtype=float)
    logged = ~np.all(np.isfinite(log.command), axis=1)
    est_fb = 0
    if "fallback" in log.est:
        est_fb = int(np.sum(np.asarray(log.est["fallback"], dtype=float) > 0.5))
    fractions = [
        metrics.estimate_at_bound_fraction(log, n) for n in log.meta.get("estimate_names") or []
    ]
    at_bound = [v for v in fractions if v is not None and math.isfinite(v)]
    return {
        "status": log.meta.get("exit_status"),
        "exit_time_s": float(log.meta.get("exit_time", math.nan)),
        "excursion_m": excursion_m(log, settle_s),
        "mean_error_m": float(tr.get("mean_error_m", math.nan)),
        "steps": len(log.t),
        "fallbacks": _count(log, "fallback", "held"),
        "estimator_fallbacks": est_fb,
        "non_finite_commands": int(np.sum((raw > 0) | logged)),
        "command_bound_violations": metrics.constraint_violations(log)["count"],
        "estimate_at_bound_fraction": max(at_bound) if at_bound else None,
        "command_at_bound_fraction": metrics.command_at_bound(log, max(settle_s, onset_s)),
        "frozen_detections": frozen_detections(log),
        "exception": None,
    }


def wind_authority(
    fault: Fault, mass: float, reference: Any, duration: float, tilt_max_deg: float
) -> dict[str, Any]:
    """Whether a wind fault asks more horizontal force than the tilt limit gives.

    The required horizontal force is the largest ``|m a_ref,xy - F_wind|`` (N) over the fault's
    window (the reference's acceleration against the wind); the authority is
    ``m g tan(tilt_max_deg)`` (N: the horizontal force of a thrust vector that still carries the
    weight at that tilt). ``mass`` is the true mass, kg.
    """
    t1 = min(duration, fault.onset_s + fault.duration_s)
    ts = np.linspace(fault.onset_s, max(fault.onset_s, t1), 200)
    acc = np.atleast_2d(np.asarray(reference.evaluate(ts).acc, dtype=float))[:, :2]
    wind = fault.magnitude * fault.direction[:2]
    need = float(np.max(np.linalg.norm(mass * acc - wind, axis=1)))
    have = float(mass * GRAVITY * math.tan(math.radians(tilt_max_deg)))
    return {
        "required_horizontal_force_n": need,
        "authority_n": have,
        "beyond_authority": bool(need > have),
    }


def frozen_detections(log: Log) -> dict[str, int]:
    """Onsets of frozen measurements the controller's hold and the estimator detected (their
    logged cumulative ``frozen_detections``; a side that does not detect is left out)."""
    out: dict[str, int] = {}
    for side, cols in (("controller", log.ctrl), ("estimator", log.est)):
        v = np.asarray(cols.get("frozen_detections", []), dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            out[side] = int(np.max(v))
    return out


def _build(job: FaultJob) -> tuple[Any, Any, Any, Any, float, tuple, RunnerConfig, dict]:
    """Vehicle, built controller, reference, x0, duration, disturbances, runner, simulate kwargs."""
    if job.label in CASCADE_LABELS:
        ccfg = cas.CascadeSquareConfig(
            controllers=(job.label,), laps=job.cascade_laps, profile=job.profile
        )
        if not acados_available()[0]:
            ccfg = replace(ccfg, backend=Backend.CASADI_RTI)
        vehicle = cas.flown_vehicle(ccfg)
        scen = cas.cascade_scenario(ccfg)
        world = scen.flight.resolve_world(vehicle)
        delays = declared_delays(world)
        built = build_cascade(job.label, vehicle, ccfg.backend, ccfg.use_state_estimate, delays)
        ref = scen.reference
        runner = RunnerConfig(sensors=world.sensors)
        extra = {"x0": np.zeros(12), "initial_command": np.zeros(4), "plant": world.meta()}
        dists = (*scen.disturbances, *world.disturbances)
        return vehicle, built, ref, scen, ref.duration, dists, runner, extra
    scen = resolve(job.scenario)
    scen = replace(scen, flight=replace(scen.flight, profile=job.profile))
    vehicle = scen.flight.load_vehicle()
    duration = min(job.flight_time, scen.flight_time)
    ref = scen.reference
    setting = FlightSetting(
        vehicle,
        mass_range(vehicle, scen.disturbances, ref, duration),
        measurement_delay_s=job.declared_delay_s,
    )
    built = build(
        job.label,
        setting,
        LabelSettings(gp=GpOptions(long_s=job.gp_long_s), tilt_max_deg=job.tilt_max_deg),
    )
    world = scen.flight.resolve_world(vehicle)
    extra = {"x0": scen.initial_state(), "plant": world.meta()}
    return (
        vehicle,
        built,
        ref,
        scen,
        duration,
        (*scen.disturbances, *world.disturbances),
        scen.flight.runner_config(world=world),
        extra,
    )


def fly_faulted(job: FaultJob) -> dict[str, Any]:
    """Fly one faulted flight and summarize it; an exception becomes the status ``exception``."""
    t0 = time.perf_counter()
    out: dict[str, Any]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            vehicle, built, ref, _scen, duration, dist, runner, extra = _build(job)
            plant_meta = extra.pop("plant")
            ff = inject(
                job.fault,
                vehicle,
                built.controller,
                built.estimator,
                ref,
                dist,
                duration,
                runner.sensors.noise_std,
            )
            log = fly_built(
                replace(built, controller=ff.controller, estimator=ff.estimator),
                ff.plant,
                ff.reference,
                duration,
                ff.disturbances,
                job.seed,
                label=job.label,
                config=runner_for(job.fault, runner, duration),
                meta={
                    "experiment": FaultCampaign.name,
                    "fault": job.fault.kind.value,
                    "plant": plant_meta,
                },
                **extra,
            )
            out = run_summary(log, job.settle_s, job.fault.onset_s)
            if job.fault.kind is FaultKind.WIND_BEYOND_BOUNDS and job.label not in CASCADE_LABELS:
                tilt = job.tilt_max_deg if job.tilt_max_deg is not None else math.nan
                out |= wind_authority(job.fault, ff.plant.mass, ff.reference, duration, tilt)
        except Exception as exc:  # a crash is a result of the campaign, never its end
            out = {"status": EXCEPTION, "exception": f"{type(exc).__name__}: {exc}"[:300]}
    out["warnings"] = sorted({str(w.message)[:160] for w in caught})[:3]
    out["wall_s"] = time.perf_counter() - t0
    return out


def aggregate(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Campaign figures of the runs of one fault type and label (see the module docstring)."""
    n = len(results)
    statuses = Counter(str(r["status"]) for r in results)
    exc = [r for r in results if r["status"] == EXCEPTION]
    flown = [r for r in results if r["status"] != EXCEPTION]
    exc_m = [r["excursion_m"] for r in flown if math.isfinite(r["excursion_m"])]
    steps = sum(r["steps"] for r in flown)

    def per_1000(c):
        return 1000.0 * c / steps if steps else None

    at_b = [
        r["estimate_at_bound_fraction"]
        for r in flown
        if r["estimate_at_bound_fraction"] is not None
    ]
    lost = [r for r in flown if r["status"] != "ok"]
    at_cmd: dict[str, float] = {}
    for name in sorted({k for r in lost for k in r.get("command_at_bound_fraction") or {}}):
        vals = [r["command_at_bound_fraction"].get(name) for r in lost]
        vals = [v for v in vals if v is not None]
        at_cmd[name] = float(np.mean(vals)) if vals else math.nan
    return {
        "runs": n,
        "survived": statuses.get("ok", 0),
        "lost_command_at_bound_fraction": at_cmd,
        "max_excursion_m": max(exc_m) if exc_m else None,
        "median_excursion_m": float(np.median(exc_m)) if exc_m else None,
        "fallbacks_per_1000": per_1000(sum(r["fallbacks"] for r in flown)),
        "estimator_fallbacks_per_1000": per_1000(sum(r["estimator_fallbacks"] for r in flown)),
        "non_finite_commands": sum(r["non_finite_commands"] for r in flown),
        "command_bound_violations": sum(r["command_bound_violations"] for r in flown),
        "estimate_at_bound_fraction": float(np.mean(at_b)) if at_b else None,
        "exceptions": len(exc),
        "statuses": dict(sorted(statuses.items())),
        "exception_messages": sorted({r["exception"] for r in exc})[:3],
        "frozen_detections": {
            side: sum(int((r.get("frozen_detections") or {}).get(side, 0)) for r in flown)
            for side in sorted({k for r in flown for k in r.get("frozen_detections") or {}})
        },
        "beyond_authority": sum(1 for r in flown if r.get("beyond_authority")),
        "beyond_authority_lost": sum(
            1 for r in flown if r.get("beyond_authority") and r["status"] != "ok"
        ),
        "within_authority_lost": sum(
            1 for r in flown if r.get("beyond_authority") is False and r["status"] != "ok"
        ),
        "authority_n": max((r["authority_n"] for r in flown if "authority_n" in r), default=None),
        "required_horizontal_force_n_max": max(
            (r["required_horizontal_force_n"] for r in flown if "required_horizontal_force_n" in r),
            default=None,
        ),
        "runs_with_frozen_detection": sum(
            1 for r in flown if any((r.get("frozen_detections") or {}).values())
        ),
        "excursions_m": [r.get("excursion_m") for r in results],
        "wall_s_mean": float(np.mean([r["wall_s"] for r in results])) if results else None,
    }


#: the survival a cell must reach (runs ok of N) not to be named in the notes
TARGET_SURVIVAL = 0.9


def survival_table(table: dict[str, dict[str, dict[str, Any]]], labels: list[str]) -> list[str]:
    """The campaign's table as Markdown lines: fault row x label, ``k/N`` runs survived
    (``–``: not flown), a cell below :data:`TARGET_SURVIVAL` in bold."""
    lines = ["| fault | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for kind, row in table.items():
        cells = []
        for lab in labels:
            a = row.get(lab)
            if a is None or not a["runs"]:
                cells.append("–")
                continue
            text = f"{a['survived']}/{a['runs']}"
            cells.append(f"**{text}**" if a["survived"] < TARGET_SURVIVAL * a["runs"] else text)
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    return lines


def survival_figure(table: dict[str, dict[str, dict[str, Any]]], labels: list[str]) -> Figure:
    """Heat map of the fraction of runs survived, fault type x label, annotated ``k/N``."""
    kinds = list(table)
    frac = np.full((len(kinds), len(labels)), np.nan)
    fig = Figure(figsize=(1.6 + 1.3 * len(labels), 1.2 + 0.42 * len(kinds)), layout="constrained")
    ax = fig.subplots()
    for i, k in enumerate(kinds):
        for j, lab in enumerate(labels):
            a = table[k].get(lab)
            if a is None or not a["runs"]:
                ax.text(j, i, "n/a", ha="center", va="center", fontsize=8, color="0.4")
                continue
            frac[i, j] = a["survived"] / a["runs"]
            ax.text(j, i, f"{a['survived']}/{a['runs']}", ha="center", va="center", fontsize=8)
    im = ax.imshow(frac, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(labels)), labels, rotation=20)
    ax.set_yticks(range(len(kinds)), kinds)
    ax.set_title("runs survived (exit status ok) of N")
    fig.colorbar(im, ax=ax, label="fraction survived")
    return fig


def excursion_figure(per_run: list[dict[str, Any]]) -> Figure:
    """Box plots of the per-run maximum excursion (m, log scale): one group per fault type, one
    box per label (``per_run``: records with ``fault``, ``label`` and ``excursion_m``)."""
    box: dict[str, dict[str, list[float]]] = {}
    for r in per_run:
        v = r.get("excursion_m")
        if isinstance(v, int | float) and math.isfinite(v):
            box.setdefault(r["fault"], {}).setdefault(r["label"], []).append(float(v))
    fig = plots.boxplot(
        box, ylabel="max position excursion [m]", title="excursion from the reference per run"
    )
    fig.set_size_inches(min(18.0, 2.0 + 1.1 * len(box)), 5.0)
    ax = fig.axes[0]
    ax.set_yscale("log")
    for t in ax.get_xticklabels():
        t.set_rotation(30)
        t.set_horizontalalignment("right")
    return fig


def _notes(table: dict[str, dict[str, dict[str, Any]]], cfg: FaultCampaignConfig) -> list[str]:
    notes = [
        f"{cfg.runs} randomized runs per fault type and label on '{cfg.scenario}' "
        f"({cfg.flight_time:g} s flights); the cascade labels fly their Talon square "
        f"({cfg.cascade_laps} lap(s), K_F / K_tau drift and noise of §3.4.2). Survived: exit "
        "status 'ok' (the runner's thresholds; for a reference jump raised by the jump).",
        "No thesis counterpart: the thesis reports no fault campaign.",
        f"gp-nmpc flies {cfg.gp_runs or cfg.runs} runs per fault type with a {cfg.gp_long_s:g} s "
        "sub-GP1 (the thesis: 15 s), so that the faults meet an active GP; its one-time "
        "hyperparameter fit costs about ten NMPC-NMHE flights.",
        f"The wind is {cfg.wind_factor[0]:g}-{cfg.wind_factor[1]:g} times the NMHE's force bound; "
        "a mass change lasts to the end of the flight, a reference jump too; the inertia "
        "mismatch and the drag act over the whole flight. A recipe is not told of any fault.",
    ]
    for kind, row in table.items():
        for lab, a in row.items():
            if not a["runs"]:
                continue
            lost = a["runs"] - a["survived"]
            if lost:
                st = ", ".join(f"{s} {c}" for s, c in a["statuses"].items() if s != "ok")
                at = {k: v for k, v in a["lost_command_at_bound_fraction"].items() if v >= 0.05}
                why = (
                    "; in the lost runs the command sat at its bound after the onset for "
                    + ", ".join(f"{k} {100 * v:.0f} %" for k, v in at.items())
                    + " of the time"
                    if at
                    else "; in the lost runs no command sat at its logged bound"
                )
                notes.append(
                    f"{kind}: {lab} lost {lost} of {a['runs']} runs ({st}); max excursion "
                    f"{a['max_excursion_m'] or math.nan:.2f} m{why}."
                )
            if a.get("authority_n") is not None:
                notes.append(
                    f"{kind}: {lab}: {a['beyond_authority']} of {a['runs']} runs needed a "
                    f"horizontal force above m g tan({cfg.tilt_max_deg:g} deg) = "
                    f"{a['authority_n']:.2f} N (at most {a['required_horizontal_force_n_max']:.2f} "
                    f"N): beyond the authority of any controller with that tilt limit; lost "
                    f"{a['beyond_authority_lost']} of those, {a['within_authority_lost']} of the "
                    "others."
                )
            if a.get("runs_with_frozen_detection"):
                sides = ", ".join(f"{k} {v}" for k, v in a["frozen_detections"].items())
                notes.append(
                    f"{kind}: {lab} detected frozen measurements in "
                    f"{a['runs_with_frozen_detection']} of {a['runs']} runs (onsets: {sides})."
                )
            if a["exceptions"]:
                notes.append(
                    f"{kind}: {lab} raised in {a['exceptions']} runs: {a['exception_messages']}."
                )
            if a["non_finite_commands"]:
                notes.append(
                    f"{kind}: {lab} commanded non-finite values in {a['non_finite_commands']} steps."
                )
    na = [f"{k}/{lab}" for k, row in table.items() for lab, a in row.items() if not a["runs"]]
    if na:
        notes.append("Not applicable (no OCP solver to fail): " + ", ".join(na) + ".")
    return notes


@register
class FaultCampaign(Experiment):
    """``faults/campaign``."""

    name = "faults/campaign"
    # losses are what the campaign measures; only a raise or a non-finite command fails it
    failure_policy = FailurePolicy.NO_EXCEPTION_NO_NON_FINITE
    description = (
        "Fault campaign: randomized sensor, solver, actuator, plant, reference and model faults "
        "on every run label; runs survived, excursion, fallbacks and non-finite commands."
    )
    config_cls = FaultCampaignConfig

    def quick_config(self, cfg: FaultCampaignConfig) -> FaultCampaignConfig:
        return replace(
            cfg,
            labels=tuple(lab for lab in cfg.labels if lab != "gp-nmpc") or cfg.labels,
            kinds=tuple(
                k
                for k in cfg.kinds
                if k
                in (
                    "none",
                    "nan-measurement",
                    "frozen-sensor",
                    "solver-failure",
                    "actuator-saturation",
                )
            )
            or cfg.kinds[:3],
            runs=min(cfg.runs, 2),
            flight_time=min(cfg.flight_time, 6.0),
            settle_s=min(cfg.settle_s, 1.0),
            cascade_labels=(),
            delay_check_s=0.0,
        )

    def jobs(self, cfg: FaultCampaignConfig, ctx: RunContext) -> list[FaultJob]:
        """Every flight of the campaign, in table order."""
        vehicle = resolve(cfg.scenario).flight.load_vehicle()
        force_bound = LearningOptions().nmhe_force_bound(FlightSetting(vehicle))
        todo: list[tuple[str, tuple[str, ...]]] = [(k, cfg.labels) for k in cfg.kinds]
        todo += [(k, cfg.cascade_labels) for k in cfg.cascade_kinds if cfg.cascade_labels]
        jobs = []
        for kind_name, labels in todo:
            kind = FaultKind(kind_name)
            for i in range(cfg.runs):
                seed = derive_seed(ctx.seed, "fault", kind.value, "run", i)
                for lab in labels:
                    if lab == "gp-nmpc" and cfg.gp_runs is not None and i >= cfg.gp_runs:
                        continue
                    t_fl = cfg.flight_time
                    if lab in CASCADE_LABELS:
                        t_fl = cas.CascadeSquareConfig(laps=cfg.cascade_laps).reference().duration
                    fault = draw_fault(
                        kind, np.random.default_rng(seed), t_fl, cfg, force_bound, seed
                    )
                    jobs.append(
                        FaultJob(
                            lab,
                            fault,
                            derive_seed(seed, "flight"),
                            cfg.scenario,
                            t_fl,
                            cfg.cascade_laps,
                            cfg.gp_long_s,
                            cfg.settle_s,
                            tilt_max_deg=cfg.tilt_max_deg,
                            profile=cfg.profile,
                        )
                    )
        if cfg.delay_check_s > 0:
            d = cfg.delay_check_s
            for row, declared in zip(delay_rows(d), (0.0, d), strict=True):
                for i in range(cfg.runs):
                    seed = derive_seed(ctx.seed, "fault", "late-fixed", "run", i)
                    fault = Fault(FaultKind.LATE_MEASUREMENT, magnitude=d, seed=seed)
                    for lab in (lab for lab in cfg.delay_labels if lab in cfg.labels):
                        jobs.append(
                            FaultJob(
                                lab,
                                fault,
                                derive_seed(seed, "flight"),
                                cfg.scenario,
                                cfg.flight_time,
                                cfg.cascade_laps,
                                cfg.gp_long_s,
                                cfg.settle_s,
                                row=row,
                                profile=cfg.profile,
                                declared_delay_s=declared,
                                tilt_max_deg=cfg.tilt_max_deg,
                            )
                        )
        return jobs

    def run(self, cfg: FaultCampaignConfig, ctx: RunContext) -> ExperimentResult:
        jobs = self.jobs(cfg, ctx)
        # a solver failure on a controller without a solver is not applicable: not flown
        probe: dict[str, bool] = {}
        todo = []
        for j in jobs:
            if j.fault.kind is FaultKind.SOLVER_FAILURE:
                if j.label not in probe:
                    probe[j.label] = _has_solver(j)
                if not probe[j.label]:
                    continue
            todo.append(j)
        results = pmap(
            fly_faulted,
            todo,
            workers=ctx.workers,
            address=ctx.address,
            desc="faults",
            progress=ctx.progress,
            checkpoint_dir=ctx.checkpoint_dir,
        )
        grouped: dict[str, dict[str, list[dict[str, Any]]]] = {}
        for j in jobs:
            grouped.setdefault(j.row_name, {}).setdefault(j.label, [])
        per_run = []
        for j, r in zip(todo, results, strict=True):
            grouped[j.row_name][j.label].append(r)
            per_run.append(
                {
                    "fault": j.row_name,
                    "declared_delay_s": j.declared_delay_s,
                    "label": j.label,
                    "seed": j.seed,
                    "fault_spec": _fault_record(j.fault),
                    **r,
                }
            )
        table = {k: {lab: aggregate(rs) for lab, rs in row.items()} for k, row in grouped.items()}
        labels = [*cfg.labels, *cfg.cascade_labels]
        runs: dict[str, dict[str, Any]] = {}
        for k, row in table.items():
            for lab, a in row.items():
                runs[f"{k}/{lab}"] = {
                    "fault": k,
                    "label": lab,
                    **{
                        key: v for key, v in a.items() if key not in ("excursions_m", "wall_s_mean")
                    },
                }
        out_dir = Path(ctx.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_text(out_dir / "fault_runs.json", json.dumps(jsonable(per_run), indent=1) + "\n")
        figures = {"survival": survival_figure(table, labels)}
        if per_run:
            figures["excursion"] = excursion_figure(per_run)
        total = {
            "runs": len(todo),
            "exceptions": sum(a["exceptions"] for row in table.values() for a in row.values()),
            "non_finite_commands": sum(
                a["non_finite_commands"] for row in table.values() for a in row.values()
            ),
            "wall_s_total": float(sum(r["wall_s"] for r in results)),
        }
        return ExperimentResult(
            runs=runs,
            figures=figures,
            extra={
                "totals": total,
                "per_run_file": "fault_runs.json",
                "survival_table": survival_table(table, labels),
            },
            notes=_notes(table, cfg),
        )


def _fault_record(f: Fault) -> dict[str, Any]:
    return {
        "onset_s": f.onset_s,
        "duration_s": f.duration_s,
        "magnitude": f.magnitude,
        "sign": f.sign,
        "azimuth_rad": f.azimuth_rad,
        "rate": f.rate,
        "channels": list(f.channels),
    }


def _has_solver(job: FaultJob) -> bool:
    _, built, *_ = _build(job)
    return applies(FaultKind.SOLVER_FAILURE, built.controller, built.estimator)


__all__ = [
    "FaultCampaign",
    "FaultCampaignConfig",
    "FaultJob",
    "aggregate",
    "draw_fault",
    "fly_faulted",
    "run_summary",
    "runner_for",
    "survival_figure",
]
