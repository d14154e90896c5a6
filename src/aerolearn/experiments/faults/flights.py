"""One faulted flight of the campaign: its fault drawn from the seed, its runner settings, the
flight and its summary (survival, excursion, fallbacks, detections)."""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from aerolearn.experiments import estimation_stats, metrics
from aerolearn.experiments.faults.config import CHANNEL_GROUPS, EXCEPTION, NAME, FaultCampaignConfig
from aerolearn.experiments.flight import fly_built
from aerolearn.experiments.nmhe import cascade_square as cas
from aerolearn.log import Log
from aerolearn.models import GRAVITY
from aerolearn.ocp import Backend, acados_available
from aerolearn.recipes import (
    CASCADE_LABELS,
    FlightSetting,
    GpOptions,
    LabelSettings,
    build,
    build_cascade,
    declared_delays,
)
from aerolearn.scenarios import mass_range, resolve
from aerolearn.sim.faults import Fault, FaultKind, inject, low_level_scale
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.settings import RunnerConfig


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
        estimation_stats.estimate_at_bound_fraction(log, n)
        for n in log.meta.get("estimate_names") or []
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
                    "experiment": NAME,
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
