"""Level studies: seeded flights over a grid of levels x run labels x repeats, on Ray.

Both chapters' statistics (payload-drop and wind levels) fly the same grid: repeat ``r`` of level
``i`` gets the seed ``derive_seed(base, "level", i, "repeat", r)`` for every run label, so each
label meets the identical disturbance realisation, and results do not depend on the number of
workers. Finished flights are checkpointed (``ctx.checkpoint_dir``), so an interrupted study resumes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from aerolearn.experiments import aggregation, metrics
from aerolearn.experiments.base import FailurePolicy, RunContext
from aerolearn.experiments.flight import ERROR_STATUS, fly_scenario, guarded
from aerolearn.parallel import derive_seed, pmap
from aerolearn.recipes import LabelSettings
from aerolearn.scenarios import Scenario

#: the failure policy every level study declares (``Experiment.failure_policy``): every run must
#: end ``ok``. Unlike the fault campaign, whose faults are drawn beyond the controllers' envelope on
#: purpose and whose losses are its result, a level study measures the thesis's tracking errors at
#: levels inside that envelope (drops inside the NMHE's mass bounds, fans inside its force bounds,
#: which the thesis flew); a diverged repeat's error is not that quantity but a regression or a
#: level set beyond the envelope, which a script must see (exit status 3; ``--allow-failures``
#: keeps 0 for a study that pushes its levels there on purpose).
LEVEL_STUDY_POLICY = FailurePolicy.EVERY_RUN_OK


def level_grid(
    fn: Callable[[Any], Any],
    n_levels: int,
    labels: Sequence[str],
    repeats: int,
    ctx: RunContext,
    make_item: Callable[[int, str, int], Any],
    desc: str,
) -> list[dict[str, list[Any]]]:
    """``fn(make_item(level, label, seed))`` over the grid; returns ``[level][label] -> [repeat]``.

    ``fn`` must be a module-level function (it may run as a Ray task) and ``make_item`` builds the
    picklable job of one flight.
    """
    keys, items = [], []
    for i in range(n_levels):
        for r in range(repeats):
            seed = derive_seed(ctx.seed, "level", i, "repeat", r)
            for label in labels:
                keys.append((i, label))
                items.append(make_item(i, label, seed))
    results = pmap(
        fn,
        items,
        workers=ctx.workers,
        address=ctx.address,
        desc=desc,
        progress=ctx.progress,
        checkpoint_dir=ctx.checkpoint_dir,
    )
    table: list[dict[str, list[Any]]] = [{label: [] for label in labels} for _ in range(n_levels)]
    for (i, label), res in zip(keys, results, strict=True):
        table[i][label].append(res)
    return table


@dataclass(frozen=True)
class StudyFlight:
    """One flight of a level study (picklable: it may run as a Ray task).

    Attributes
    ----------
    experiment : experiment name recorded in the log's meta
    label : run label
    scenario : the flight
    seed : the flight's seed (shared by every label of a repeat)
    settings : the recipes' overrides
    window : (t0, t1) window of ``euclidean_error_mean_m``, s (None: the whole flight)
    steady_from : start of the steady-state window of ``euclidean_error_steady_m``, s
    """

    experiment: str
    label: str
    scenario: Scenario
    seed: int
    settings: LabelSettings
    window: tuple[float, float] | None = None
    steady_from: float = 0.0


def fly_study_flight(job: StudyFlight) -> dict[str, Any]:
    """Fly ``job``; its Euclidean (window, steady state) and z errors (m), its exit status and
    ``error`` (None; for a controller that raised, its message, NaN errors and the status
    ``error``)."""
    log, error = guarded(
        functools.partial(
            fly_scenario,
            job.label,
            job.scenario,
            job.seed,
            job.settings,
            meta={"experiment": job.experiment},
        )
    )
    if log is None:  # a controller that raised ends this flight, not the study
        return {
            "euclidean_error_mean_m": math.nan,
            "euclidean_error_steady_m": math.nan,
            "z_error_mean_m": math.nan,
            "exit_status": ERROR_STATUS,
            "error": (error or {}).get("error"),
        }
    return {
        "error": None,
        "euclidean_error_mean_m": metrics.euclidean_error_mean_m(log, job.window),
        "euclidean_error_steady_m": metrics.euclidean_error_mean_m(
            log, (job.steady_from, job.scenario.flight_time + 1.0)
        ),
        "z_error_mean_m": metrics.z_error_mean_m(log),
        "exit_status": str(log.meta["exit_status"]),
    }


@dataclass(frozen=True)
class StudyGroup:
    """One level of a study.

    Attributes
    ----------
    name : the level's name in tables and box plots
    scenario_of : the level's scenario for a repeat's seed (draws per-repeat choices from it)
    window : window of ``euclidean_error_mean_m``, s (None: the whole flight)
    steady_from : start of the steady-state window, s
    """

    name: str
    scenario_of: Callable[[int], Scenario]
    window: tuple[float, float] | None = None
    steady_from: float = 0.0


def level_study(
    experiment: str,
    groups: Sequence[StudyGroup],
    labels: Sequence[str],
    repeats: int,
    ctx: RunContext,
    settings_of: Callable[[str], LabelSettings],
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """Fly ``repeats`` seeded flights per level and label (see :func:`level_grid`).

    Returns ``runs`` (``"label@level"`` -> aggregated metrics), the raw per-repeat values
    ``{metric: {level: {label: [...]}}}`` and the exit statuses in the same layout.
    """

    def make_job(i: int, label: str, seed: int) -> StudyFlight:
        g = groups[i]
        return StudyFlight(
            experiment,
            label,
            g.scenario_of(seed),
            seed,
            settings_of(label),
            g.window,
            g.steady_from,
        )

    grid = level_grid(fly_study_flight, len(groups), labels, repeats, ctx, make_job, experiment)
    raw: dict[str, dict[str, dict[str, list[Any]]]] = {}
    for g, per_label in zip(groups, grid, strict=True):
        for label, results in per_label.items():
            for res in results:
                for k, v in res.items():
                    raw.setdefault(k, {}).setdefault(g.name, {}).setdefault(label, []).append(v)
    runs: dict[str, dict[str, Any]] = {}
    for g in groups:
        for label in labels:
            per = [{k: raw[k][g.name][label][j] for k in raw} for j in range(repeats)]
            runs[f"{label}@{g.name}"] = aggregation.aggregate(per)
    statuses = raw.pop("exit_status")
    return runs, raw, statuses
