"""``nmhe/payload-drop-levels`` and ``nmhe/wind-levels``: chapter 3's level studies (thesis
Figs. 3.8i and 3.11e)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np

from aerolearn.config import require
from aerolearn.experiments import plots
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.flight import FlightConfig, check_labels
from aerolearn.experiments.nmhe.tables import PAYLOAD_DROPS
from aerolearn.experiments.studies import LEVEL_STUDY_POLICY, StudyGroup, level_study
from aerolearn.recipes import LabelSettings, LearningOptions
from aerolearn.references import Circle, Reference, SinusoidalHover
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.disturbances import PayloadDrop
from aerolearn.sim.wind import FanGust, WindLevel, thesis_fans


@dataclass(frozen=True)
class LevelStudyConfig:
    """A level study: ``repeats`` seeded flights per level and run label, as box plots.

    Attributes
    ----------
    flight, controllers, learning : as in the other experiments
    repeats : flights per level and label (thesis: 10)
    duration : flight time, s
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    learning: LearningOptions = field(
        default_factory=lambda: LearningOptions(mass_bounds=(0.8, 2.0))
    )
    repeats: int = 10
    duration: float = 20.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(self.repeats >= 1, "repeats", "must be >= 1")
        require(self.duration > 0, "duration", "must be positive (s)")


def _level_scenario(kind: str, level: int, cfg: LevelStudyConfig) -> tuple[Scenario, Any]:
    """Level ``level`` of the payload or wind study, and its evaluation window."""
    ref: Reference
    if kind == "payload":
        drop = sum(PAYLOAD_DROPS[: level + 1])
        circle = Circle(radius=1.5, speed=1.0, z=1.5, duration=cfg.duration, ramp=start_ramp_s(1.0))
        ref = cast(Reference, circle)  # its duration is given (the laps derived)
        dist: tuple = (PayloadDrop(times=(cfg.duration / 4,), drops=(drop,)),)
        window = (cfg.duration / 4, cfg.duration)
    else:
        ref = SinusoidalHover(
            point=(0.0, 0.0, 1.0), amplitude=0.5, period=10.0, duration=cfg.duration
        )
        dist = (FanGust(fans=thesis_fans(2.5, chapter=3), level=list(WindLevel)[level]),)
        window = None
    sc = Scenario(f"{kind} level {level + 1}", cfg.flight, ref, dist, duration=cfg.duration)
    return sc, window


class _LevelStudy(Experiment):
    failure_policy = LEVEL_STUDY_POLICY
    config_cls = LevelStudyConfig
    kind = "payload"
    levels: tuple[str, ...] = ()

    def quick_config(self, cfg: LevelStudyConfig) -> LevelStudyConfig:
        return replace(cfg, repeats=2, duration=min(cfg.duration, 6.0))

    def run(self, cfg: LevelStudyConfig, ctx: RunContext) -> ExperimentResult:
        groups = []
        for i, lv in enumerate(self.levels):
            sc, window = _level_scenario(self.kind, i, cfg)

            def scenario_of(seed: int, sc: Scenario = sc) -> Scenario:
                return sc

            groups.append(StudyGroup(lv, scenario_of, window))
        settings = LabelSettings(learning=cfg.learning)
        _, raw, statuses = level_study(
            self.name, groups, cfg.controllers, cfg.repeats, ctx, lambda label: settings
        )
        # a flight that did not end well counts as missing (NaN) in the box plots
        table = {
            lv: {
                lab: [
                    v if st == "ok" else float("nan")
                    for v, st in zip(
                        raw["euclidean_error_mean_m"][lv][lab], statuses[lv][lab], strict=True
                    )
                ]
                for lab in cfg.controllers
            }
            for lv in self.levels
        }
        runs: dict[str, dict[str, Any]] = {}
        slopes: dict[str, float] = {}
        for label in cfg.controllers:
            means = [float(np.nanmean(table[lv][label])) for lv in self.levels]
            runs[label] = {
                "euclidean_error_mean_m_per_level": dict(zip(self.levels, means, strict=True)),
                "euclidean_error_mean_m": float(np.nanmean(means)),
                "per_repeat": {lv: table[lv][label] for lv in self.levels},
                "failed_runs": int(sum(np.isnan(table[lv][label]).sum() for lv in self.levels)),
                "exit_status": "ok"
                if all(np.isfinite(table[lv][label]).all() for lv in self.levels)
                else "failures",
            }
            slopes[label] = float(np.polyfit(np.arange(len(means)), means, 1)[0])
            runs[label]["error_slope_m_per_level"] = slopes[label]
            raised = [e for lv in self.levels for e in raw["error"][lv][label] if e]
            if raised:  # a controller that raised: the first message, and how often
                runs[label]["error"] = f"{raised[0]} (in {len(raised)} flights)"
        fig = plots.boxplot(
            table, ylabel="mean Euclidean error [m]", xlabel="level", title=self.description
        )
        rows = [
            ThesisRow(
                f"error growth per level, {lab} [cm/level]",
                "NMPC grows, NMPC-NMHE far less",
                f"{100 * s:.2f}",
            )
            for lab, s in slopes.items()
        ]
        return ExperimentResult(
            runs=runs,
            figures={"levels_boxplot": fig},
            extra={"slopes_m_per_level": slopes},
            thesis=rows,
        )


@register
class PayloadDropLevels(_LevelStudy):
    """``nmhe/payload-drop-levels``."""

    name = "nmhe/payload-drop-levels"
    description = "Four payload-drop levels x repeats, NMPC vs NMPC-NMHE (thesis Fig. 3.8i)."
    kind = "payload"
    levels = ("86 g", "200 g", "314 g", "457 g")


@register
class WindLevels(_LevelStudy):
    """``nmhe/wind-levels``."""

    name = "nmhe/wind-levels"
    description = "Three fan levels x repeats, hover with sinusoidal z, NMPC vs NMPC-NMHE (thesis Fig. 3.11e)."
    kind = "wind"
    levels = ("level 1", "level 2", "level 3")
