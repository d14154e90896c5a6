"""``nmhe/payload-drop``: NMPC vs NMPC-NMHE on a circle with four payload drops (thesis §3.4.1.3
case 1, Fig. 3.8, Table 3.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np

from aerolearn.config import require
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    drop_count,
    grams,
    register,
    versus,
)
from aerolearn.experiments.flight import FlightConfig, check_labels, fly_labels
from aerolearn.experiments.nmhe.tables import PAYLOAD_DROPS, _table_rows, fy_notes, mass_bounds_note
from aerolearn.parallel import derive_seed
from aerolearn.recipes import LabelSettings, LearningOptions
from aerolearn.references import Circle, Reference
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.disturbances import PayloadDrop


@dataclass(frozen=True)
class PayloadDropConfig:
    """Case 1 (§3.4.1.3, Fig. 3.8): circle r = 1.5 m at 1 m/s, one lap at 1.442 kg, then drops.

    Attributes
    ----------
    flight : vehicle, sensors, plant
    controllers : run labels
    learning : NMPC/NMHE settings
    radius, speed, z : the circle (m, m/s, m)
    drops : payload masses dropped, kg (thesis: 86, 114, 114, 143 g)
    first_drop_laps, laps_between_drops : drop schedule in laps
    laps_after : laps flown after the last drop
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    learning: LearningOptions = field(
        default_factory=lambda: LearningOptions(mass_bounds=(0.8, 2.0))
    )
    radius: float = 1.5
    speed: float = 1.0
    z: float = 1.5
    drops: tuple[float, ...] = PAYLOAD_DROPS
    first_drop_laps: float = 1.0
    laps_between_drops: float = 1.0
    laps_after: float = 1.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(all(d > 0 for d in self.drops), "drops", "must be positive (kg)")
        require(
            self.first_drop_laps > 0 and self.laps_between_drops > 0,
            "first_drop_laps",
            "must be positive",
        )

    def schedule(self) -> tuple[float, tuple[float, ...]]:
        """(duration, drop times) in s; the start-up ramp delays every lap by half its length."""
        lap = 2 * math.pi * self.radius / self.speed
        half_ramp = 0.5 * start_ramp_s(self.speed)
        times = tuple(
            half_ramp + lap * (self.first_drop_laps + i * self.laps_between_drops)
            for i in range(len(self.drops))
        )
        return times[-1] + lap * self.laps_after + half_ramp, times


@register
class PayloadDropExperiment(Experiment):
    """``nmhe/payload-drop``."""

    name = "nmhe/payload-drop"
    description = "NMPC vs NMPC-NMHE, circle with four payload drops (thesis §3.4.1.3 case 1, Fig. 3.8, Table 3.2)."
    config_cls = PayloadDropConfig
    scenario_file = "payload-drop-circle"

    def quick_config(self, cfg: PayloadDropConfig) -> PayloadDropConfig:
        return replace(cfg, drops=cfg.drops[:1], first_drop_laps=0.5, laps_after=0.5)

    def describe(self, cfg: PayloadDropConfig) -> str:
        """The flown labels, vehicle, circle and drops (the thesis's four drops beside them)."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}, circle r = {cfg.radius:g} m "
            f"at {cfg.speed:g} m/s, z = {cfg.z:g} m, with {drop_count(cfg.drops)} of "
            f"{grams(cfg.drops)} (thesis §3.4.1.3 case 1, Fig. 3.8, Table 3.2: four drops of "
            f"{grams(PAYLOAD_DROPS)})."
        )

    def scenario(self, cfg: PayloadDropConfig) -> Scenario:
        """The circle with its drop schedule (shipped as ``scenarios/payload-drop-circle.toml``)."""
        duration, times = cfg.schedule()
        # the circle passes through the thesis's start x(0) = [0, 0, z]: centred at (-r, 0)
        ref = Circle(
            radius=cfg.radius,
            speed=cfg.speed,
            z=cfg.z,
            duration=duration,
            center=(-cfg.radius, 0.0),
            ramp=start_ramp_s(cfg.speed),
        )
        return Scenario(
            name=f"circle with {drop_count(cfg.drops)} (thesis §3.4.1.3 case 1)",
            flight=cfg.flight,
            reference=cast(Reference, ref),  # the circle's duration is given (laps derived)
            disturbances=(PayloadDrop(times=times, drops=cfg.drops),),
            duration=duration,
            x0=(0.0, 0.0, cfg.z),
        )

    def run(self, cfg: PayloadDropConfig, ctx: RunContext) -> ExperimentResult:
        _, times = cfg.schedule()
        logs, runs = fly_labels(
            self.name,
            self.scenario(cfg),
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            LabelSettings(learning=cfg.learning),
            ctx.progress,
        )
        extra: dict[str, Any] = {"drop_times_s": list(times), "mass_after_drops_kg": []}
        m = cfg.flight.load_vehicle().mass
        for d in cfg.drops:
            m -= d
            extra["mass_after_drops_kg"].append(m)
        notes = [
            "The thesis's Table 3.2 and its text disagree for case 1 (text: 15.98 -> 9.62 cm Euclidean, "
            "11.13 -> 1.59 cm z; table: 17.72 -> 15.93, 5.61 -> 1.09); the table is quoted below.",
            mass_bounds_note(cfg.learning),
        ]
        for label, log in logs.items():
            if "m" in log.meta.get("estimate_names", []):
                checks = []
                for ti in (3.0, *[t + 3.0 for t in times]):
                    k = int(np.searchsorted(log.t, ti))
                    if k < len(log):
                        est, true = log.estimate_of("m")[k], log.truth_of("m")[k]
                        checks.append(
                            {
                                "t_s": float(log.t[k]),
                                "estimate_kg": float(est),
                                "true_kg": float(true),
                                "rel_error": float(abs(est - true) / true),
                            }
                        )
                runs[label]["mass_check_3s_after_drops"] = checks
                runs[label]["mass_rel_error_max_3s_after_drops"] = max(
                    (c["rel_error"] for c in checks), default=None
                )
        rows = _table_rows("1", runs)
        worst = runs.get("nmpc-nmhe", {}).get("mass_rel_error_max_3s_after_drops")
        if worst is not None:
            rows.append(
                ThesisRow(
                    "mass estimate error 3 s after each drop, worst", "–", f"{100 * worst:.2f} %"
                )
            )
        return ExperimentResult(
            runs=runs,
            logs=logs,
            extra=extra,
            thesis=rows,
            notes=[*notes, *fy_notes(cfg.flight.load_vehicle())],
        )
