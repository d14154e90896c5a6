"""``nmhe/wind-circle`` and ``nmhe/wind-hover``: NMPC vs NMPC-NMHE in the wind of two fans (thesis
cases 3a and 3b, Figs. 3.10 and 3.11)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from aerolearn.config import require
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, register, versus
from aerolearn.experiments.flight import FlightConfig, check_labels, fly_labels
from aerolearn.experiments.nmhe.tables import _improvement, _table_rows, fy_notes
from aerolearn.parallel import derive_seed
from aerolearn.recipes import LabelSettings, LearningOptions
from aerolearn.references import SinusoidalHover, SlantedCircle
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.wind import FanGust, WindLevel, thesis_fans


@dataclass(frozen=True)
class WindConfig:
    """Cases 3a/3b (Figs. 3.10, 3.11): two fans 2.5 m away blowing along +x and -y.

    Attributes
    ----------
    flight, controllers, learning : as in the other experiments
    level : fan speed level (1: 2.4-3.0, 2: 3.3-3.7, 3: 3.8-4.2 m/s)
    duration : flight time, s
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    learning: LearningOptions = field(default_factory=LearningOptions)
    level: WindLevel = WindLevel.LEVEL_2
    duration: float = 40.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(self.duration > 0, "duration", "must be positive (s)")


class _WindBase(Experiment):
    config_cls = WindConfig
    case = "3a"

    #: what the reference does, for the opening sentence
    path_phrase = "a slanted circle"
    #: the thesis's figure of this case
    figure = "Fig. 3.10"

    def quick_config(self, cfg: WindConfig) -> WindConfig:
        return replace(cfg, duration=min(cfg.duration, 8.0))

    def describe(self, cfg: WindConfig) -> str:
        """The flown labels, vehicle and fan level (the thesis case flew level 2)."""
        lo, hi = cfg.level.speed_range
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}, {self.path_phrase} for "
            f"{cfg.duration:g} s with two fans at level {cfg.level.value} ({lo:g}-{hi:g} m/s) "
            f"(thesis case {self.case}, {self.figure}: level 2)."
        )

    def reference(self, cfg: WindConfig) -> Any:
        """The reference trajectory of this case (overridden per case)."""
        raise NotImplementedError

    def scenario(self, cfg: WindConfig) -> Scenario:
        """The case's reference in the wind of the two ch.-3 fans."""
        return Scenario(
            name=(
                f"{self.path_phrase} with two fans at level {cfg.level.value} "
                f"(thesis case {self.case})"
            ),
            flight=cfg.flight,
            reference=self.reference(cfg),
            disturbances=(FanGust(fans=thesis_fans(2.5, chapter=3), level=cfg.level),),
            duration=cfg.duration,
        )

    def run(self, cfg: WindConfig, ctx: RunContext) -> ExperimentResult:
        logs, runs = fly_labels(
            self.name,
            self.scenario(cfg),
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            LabelSettings(learning=cfg.learning),
            ctx.progress,
        )
        return ExperimentResult(
            runs=runs,
            logs=logs,
            thesis=_table_rows(self.case, runs, z=False),
            extra={"euclidean_improvement_pct": _improvement(runs, "euclidean_error_mean_m")},
            notes=fy_notes(cfg.flight.load_vehicle()),
        )


@register
class WindCircleExperiment(_WindBase):
    """``nmhe/wind-circle``."""

    name = "nmhe/wind-circle"
    description = "NMPC vs NMPC-NMHE on a slanted circle with two fans at level 2 (thesis case 3a, Fig. 3.10)."
    case = "3a"
    scenario_file = "fans-slanted-circle-ch3"

    def reference(self, cfg: WindConfig) -> Any:
        return SlantedCircle(
            radius=1.0,
            speed=0.5,
            center=(0.0, 0.0, 1.0),
            tilt=0.3,
            duration=cfg.duration,
            ramp=start_ramp_s(0.5),
        )


@register
class WindHoverExperiment(_WindBase):
    """``nmhe/wind-hover``."""

    name = "nmhe/wind-hover"
    description = "NMPC vs NMPC-NMHE hovering with sinusoidal z, two fans at level 2 (thesis case 3b, Fig. 3.11)."
    case = "3b"
    scenario_file = "fans-hover-ch3"
    path_phrase = "hovering with sinusoidal z"
    figure = "Fig. 3.11"

    def reference(self, cfg: WindConfig) -> Any:
        return SinusoidalHover(
            point=(0.0, 0.0, 1.0), amplitude=0.5, period=10.0, duration=cfg.duration
        )
