"""Pieces shared by the aerial experiments: flight settings and one seeded flight of a run label.

Every aerial experiment accepts a list of run labels (``controllers`` in its config, or
``--controllers`` on the command line) so that any controller can be compared with any other on the
identical scenario and seed. The labels are the typed recipes of :mod:`aerolearn.recipes`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from aerolearn.errors import ConfigError
from aerolearn.experiments import estimation_stats, metrics
from aerolearn.interfaces import Reference
from aerolearn.log import Log
from aerolearn.models.params import VehicleParams
from aerolearn.recipes import KNOWN_LABELS, Built, FlightSetting, LabelSettings, build, check_labels
from aerolearn.scenarios import FlightConfig, Scenario, mass_range
from aerolearn.sim.disturbances import Disturbance
from aerolearn.sim.runner import simulate
from aerolearn.sim.settings import RunnerConfig

T = TypeVar("T")


def fly_built(
    built: Built,
    vehicle: VehicleParams,
    reference: Reference,
    duration: float,
    disturbances: Sequence[Disturbance],
    seed: int,
    *,
    label: str,
    x0: np.ndarray | None = None,
    config: RunnerConfig | None = None,
    meta: dict[str, Any] | None = None,
    initial_command: Sequence[float] | None = None,
    progress: bool = False,
) -> Log:
    """One seeded flight of an already built controller (and estimator) on ``vehicle``'s plant.

    ``vehicle`` is the plant's (the true) vehicle; the controller may have been built for another
    (a model mismatch). The built bounds and notes go into the log's meta, and so does the built
    computation latency (``compute_latency_s``, flown with the runner's ``DECLARED`` timing) and
    its source (``meta["compute_latency_source"]``).
    """
    return simulate(
        vehicle,
        built.controller,
        reference,
        duration,
        x0=x0,
        estimator=built.estimator,
        disturbances=disturbances,
        config=config,
        seed=seed,
        command_bounds=built.command_bounds,
        estimate_bounds=built.estimate_bounds,
        meta={
            "label": label,
            "recipe_notes": list(built.notes),
            "backend": built.backend,
            "compute_latency_source": built.compute_latency_source,
            **(meta or {}),
        },
        initial_command=initial_command,
        progress=progress,
        compute_latency_s=built.compute_latency_s,
    )


def fly(
    label: str,
    flight: FlightConfig,
    reference: Reference,
    duration: float,
    disturbances: Sequence[Disturbance],
    seed: int,
    x0: np.ndarray | None = None,
    settings: LabelSettings | None = None,
    meta: dict[str, Any] | None = None,
    progress: bool = False,
) -> Log:
    """One seeded flight of run label ``label`` (fresh controller and disturbance realisation).

    The flight flies in ``flight``'s plant profile (:mod:`aerolearn.sim.profile`): its
    mismatches are added to ``disturbances`` (the recipes are built from the scenario's own
    disturbances, as a user who knows the scenario but not the mismatches would), its measurement
    model replaces the sensor settings, and the log's meta gets ``plant`` (profile, mismatches).
    ``settings`` are the experiment's typed overrides of the recipes
    (:class:`aerolearn.recipes.LabelSettings`).
    """
    vehicle = flight.load_vehicle()
    setting = FlightSetting(
        vehicle,
        mass_range(vehicle, disturbances, reference, duration),
        measurement_delay_s=flight.declared_delay_s,
    )
    built = build(label, setting, settings)
    world = flight.resolve_world(vehicle)
    return fly_built(
        built,
        vehicle,
        reference,
        duration,
        (*disturbances, *world.disturbances),
        seed,
        label=label,
        x0=x0,
        config=flight.runner_config(world=world),
        meta={"plant": world.meta(), **(meta or {})},
        progress=progress,
    )


def fly_scenario(
    label: str,
    scenario: Scenario,
    seed: int,
    settings: LabelSettings | None = None,
    meta: dict[str, Any] | None = None,
    progress: bool = False,
) -> Log:
    """One seeded flight of run label ``label`` through ``scenario`` (see :func:`fly`)."""
    return fly(
        label,
        scenario.flight,
        scenario.reference,
        scenario.flight_time,
        scenario.disturbances,
        seed,
        x0=scenario.initial_state(),
        settings=settings,
        meta=meta,
        progress=progress,
    )


def learning_metrics(log: Log, transient_s: float = 3.0) -> dict[str, Any]:
    """Estimation summary and estimator solve times of ``log`` (empty without an estimator)."""
    out: dict[str, Any] = {}
    if log.estimate.shape[1]:
        out["estimation"] = estimation_stats.estimation_summary(log, None, transient_s)
    if "solve_time_ms" in log.est:
        st = log.est["solve_time_ms"][np.isfinite(log.est["solve_time_ms"])]
        if st.size:
            out["nmhe_solve_time_ms"] = {
                "median": float(np.median(st)),
                "p99": float(np.percentile(st, 99)),
                "max": float(np.max(st)),
            }
    return out


#: the ``exit_status`` of a run label whose controller, estimator or recipe raised
ERROR_STATUS = "error"


def error_run(exc: BaseException) -> dict[str, Any]:
    """The metrics row of a label that raised: ``exit_status`` ``error``, the exception's type and
    message under ``error``, and None for the tracking errors (m) it never flew to the end."""
    return {
        "exit_status": ERROR_STATUS,
        "error": f"{type(exc).__name__}: {exc}"[:300],
        "euclidean_error_mean_m": None,
        "path_error_mean_m": None,
        "z_error_mean_m": None,
    }


def guarded(flight: Callable[[], T]) -> tuple[T | None, dict[str, Any] | None]:
    """``(flight(), None)``, or ``(None, error_run(exc))`` when ``flight`` raised ``exc``.

    The one place where a run label's flight may raise without ending the experiment: every
    experiment that flies labels (:func:`fly_labels`, the level studies, the GP sets) calls its
    flight through it, so that a raising controller, estimator or recipe ends only its own row.
    A :class:`~aerolearn.errors.ConfigError` is raised as it is (a configuration mistake is the
    user's to fix: one line, exit status 2).
    """
    try:
        return flight(), None
    except ConfigError:
        raise
    except Exception as exc:  # a controller, estimator or recipe that raises ends its label
        return None, error_run(exc)


def fly_labels(
    experiment: str,
    scenario: Scenario,
    labels: Sequence[str],
    seed: int,
    settings: LabelSettings | Callable[[str], LabelSettings] | None = None,
    progress: bool = False,
    window: tuple[float, float] | None = None,
    transient_s: float = 3.0,
) -> tuple[dict[str, Log], dict[str, dict[str, Any]]]:
    """Fly every label through the identical ``scenario`` and seed; logs and standard metrics.

    Parameters
    ----------
    experiment : experiment name recorded in each log's meta
    scenario : the flight
    labels : run labels (:mod:`aerolearn.recipes`)
    seed : the flight seed shared by every label
    settings : the recipes' overrides, or a function of the label returning them
    progress : show a progress bar per flight
    window : (t0, t1) evaluation window of the tracking metrics, s (None: whole flight)
    transient_s : seconds skipped by the estimation summary

    Returns
    -------
    logs, runs : label -> log, and label -> :func:`aerolearn.experiments.metrics.summary`'s row plus
        the estimation summary and ``z_error_max_m`` (m). A label whose flight raised (a user's
        controller, say) has no log and the row of :func:`error_run`; the others still fly. A
        :class:`~aerolearn.errors.ConfigError` is raised as it is.
    """
    logs: dict[str, Log] = {}
    runs: dict[str, dict[str, Any]] = {}
    for label in labels:
        opts = settings(label) if callable(settings) else settings
        log, error = guarded(
            functools.partial(
                fly_scenario,
                label,
                scenario,
                seed,
                opts,
                meta={"experiment": experiment},
                progress=progress,
            )
        )
        if log is None:
            runs[label] = error or {}
            continue
        logs[label] = log
        run = metrics.summary(log, window=window, reference=scenario.reference).to_json()
        run |= learning_metrics(log, transient_s)
        run["z_error_max_m"] = float(np.max(np.abs(log.pos[:, 2] - log.ref_pos[:, 2])))
        if log.meta.get("recipe_notes"):
            run["recipe_notes"] = list(log.meta["recipe_notes"])
        if log.meta.get("backend"):
            run["backend"] = log.meta["backend"]
        runs[label] = run
    return logs, runs


def improvement(
    runs: Mapping[str, Mapping[str, Any]], key: str, base: str, learned: str
) -> tuple[float, float] | None:
    """``(base - learned, 100 (base - learned) / base)`` of metric ``key`` (units of the metric, %;
    :func:`~aerolearn.experiments.metrics.improvement_pct`).

    None unless both labels ran and the base value is positive.
    """
    if base not in runs or learned not in runs or not runs[base].get(key):
        return None
    if runs[learned].get(key) is None:  # the learned label raised (see error_run)
        return None
    a, b = float(runs[base][key]), float(runs[learned][key])
    pct = metrics.improvement_pct(a, b)
    return None if pct is None else (a - b, pct)


def section_errors(log: Log, sections: Sequence[tuple[float, float]]) -> dict[str, float]:
    """Mean and max |z error| (m) inside time ``sections`` (s), e.g. the ground-effect sections."""
    inside = np.zeros(len(log.t), dtype=bool)
    for t0, t1 in sections:
        inside |= (log.t >= t0) & (log.t < t1)
    ez = np.abs(log.pos[inside, 2] - log.ref_pos[inside, 2])
    return {
        "z_error_mean_low_m": float(np.mean(ez)) if ez.size else math.nan,
        "z_error_max_low_m": float(np.max(ez)) if ez.size else math.nan,
    }


__all__ = [
    "ERROR_STATUS",
    "KNOWN_LABELS",
    "Built",
    "FlightConfig",
    "check_labels",
    "error_run",
    "fly",
    "fly_built",
    "fly_labels",
    "fly_scenario",
    "guarded",
    "improvement",
    "learning_metrics",
    "section_errors",
]
