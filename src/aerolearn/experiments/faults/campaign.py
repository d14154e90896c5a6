"""``faults/campaign``: the experiment that flies every fault type on every run label."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import jsonable, write_text
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    FailurePolicy,
    RunContext,
    register,
)
from aerolearn.experiments.faults.config import NAME, FaultCampaignConfig, delay_rows
from aerolearn.experiments.faults.flights import FaultJob, _build, draw_fault, fly_faulted
from aerolearn.experiments.faults.tables import (
    _notes,
    aggregate,
    excursion_figure,
    survival_figure,
    survival_table,
)
from aerolearn.experiments.nmhe import cascade_square as cas
from aerolearn.parallel import derive_seed, pmap
from aerolearn.recipes import CASCADE_LABELS, FlightSetting, LearningOptions
from aerolearn.scenarios import resolve
from aerolearn.sim.faults import Fault, FaultKind, applies


@register
class FaultCampaign(Experiment):
    """``faults/campaign``."""

    name = NAME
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
