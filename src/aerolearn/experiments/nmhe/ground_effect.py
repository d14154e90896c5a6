"""``nmhe/ground-effect``: NMPC vs NMPC-NMHE on a circle dipping into ground effect (thesis case 2,
Fig. 3.9)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from aerolearn.config import require
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
    versus,
)
from aerolearn.experiments.flight import FlightConfig, check_labels, fly_labels, section_errors
from aerolearn.experiments.nmhe.tables import _improvement, _pct, _table_rows, fy_notes
from aerolearn.parallel import derive_seed
from aerolearn.recipes import LabelSettings, LearningOptions
from aerolearn.references import TwoHeightCircle
from aerolearn.scenarios import Scenario
from aerolearn.sim.disturbances import GroundEffect, ground_effect_ratio


@dataclass(frozen=True)
class GroundEffectConfig:
    """Case 2 (Fig. 3.9): circle r = 1 m alternating between z = 0.7 m and z = 0.15 m.

    Attributes
    ----------
    flight, controllers, learning : as in the other experiments
    radius, speed : circle, m and m/s
    z_high, z_low : heights, m
    n_low : number of low sections (thesis: areas II and IV)
    transition : duration of each height change, s
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    # in ground effect the apparent mass falls to m / 1.075 = 1.34 kg at 0.15 m: below (3.7)'s
    # 1.35 kg lower bound
    learning: LearningOptions = field(
        default_factory=lambda: LearningOptions(mass_bounds=(0.8, 2.0))
    )
    radius: float = 1.0
    speed: float = TwoHeightCircle.speed  # the 15-s lap read off Fig. 3.9
    z_high: float = 0.7
    z_low: float = 0.15
    n_low: int = 2
    transition: float = 2.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(0 < self.z_low < self.z_high, "z_low", "need 0 < z_low < z_high (m)")


@register
class GroundEffectExperiment(Experiment):
    """``nmhe/ground-effect``."""

    name = "nmhe/ground-effect"
    description = "NMPC vs NMPC-NMHE on a circle dipping to 0.15 m in ground effect (thesis case 2, Fig. 3.9)."
    config_cls = GroundEffectConfig
    scenario_file = "ground-effect-ch3"

    def quick_config(self, cfg: GroundEffectConfig) -> GroundEffectConfig:
        return replace(cfg, n_low=1, speed=1.0, transition=1.0)

    def describe(self, cfg: GroundEffectConfig) -> str:
        """The flown labels, vehicle and the two heights (the thesis's beside them)."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}, circle r = {cfg.radius:g} m "
            f"at {cfg.speed:.2f} m/s between z = {cfg.z_high:g} m and {cfg.z_low:g} m in ground "
            f"effect, {cfg.n_low} low section{'' if cfg.n_low == 1 else 's'} (thesis case 2, Fig. 3.9: 0.7 m and 0.15 m)."
        )

    def scenario(self, cfg: GroundEffectConfig) -> Scenario:
        """The two-height circle over the ground (``scenarios/ground-effect-ch3.toml``)."""
        ref = TwoHeightCircle(
            radius=cfg.radius,
            speed=cfg.speed,
            z_high=cfg.z_high,
            z_low=cfg.z_low,
            n_low=cfg.n_low,
            transition=cfg.transition,
        )
        return Scenario(
            name="two-height circle in ground effect (thesis §3.4.1.3 case 2)",
            flight=cfg.flight,
            reference=ref,
            disturbances=(GroundEffect(),),
        )

    def run(self, cfg: GroundEffectConfig, ctx: RunContext) -> ExperimentResult:
        scenario = self.scenario(cfg)
        logs, runs = fly_labels(
            self.name,
            scenario,
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            LabelSettings(learning=cfg.learning),
            ctx.progress,
        )
        ref = scenario.reference
        assert isinstance(ref, TwoHeightCircle)  # self.scenario flies a two-height circle
        sections = ref.low_sections()
        for label, log in logs.items():
            runs[label] |= section_errors(log, sections)
        vehicle = cfg.flight.load_vehicle()
        ratio = float(GroundEffect().ratio(0.15, vehicle))
        ratio_cb = float(ground_effect_ratio(0.15, vehicle.rotor_radius))
        low = _improvement(runs, "z_error_mean_low_m")
        rows = [
            *_table_rows("2", runs),
            ThesisRow(
                "case 2: z improvement inside the low sections (areas II, IV)", "–", _pct(low)
            ),
            ThesisRow(
                "thrust ratio T_IGE/T_OGE at z = 0.15 m (multirotor model; Cheeseman–Bennett)",
                "–",
                f"{ratio:.3f}; {ratio_cb:.3f}",
            ),
        ]
        extra = {
            "low_sections_s": [list(s) for s in sections],
            "thrust_ratio_at_0_15_m": ratio,
            "thrust_ratio_at_0_15_m_cheeseman_bennett": ratio_cb,
            "z_improvement_low_sections_pct": low,
            "z_improvement_whole_flight_pct": _improvement(runs, "z_error_mean_m"),
        }
        return ExperimentResult(
            runs=runs,
            logs=logs,
            extra=extra,
            thesis=rows,
            notes=fy_notes(cfg.flight.load_vehicle()),
        )
