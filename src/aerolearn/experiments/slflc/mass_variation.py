"""``slflc/mass-variation``: FLC vs SL-FLC on a figure-8 with payload drops (thesis §4.5.3 case I,
Fig. 4.5)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import cast

from aerolearn.config import require
from aerolearn.control.flc_aerial import AerialFlcConfig, ThesisCase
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
from aerolearn.experiments.slflc.aerial import (
    AerialBaseConfig,
    _adaptation_figure,
    _common_notes,
    _comparison_rows,
    _fly_all,
    _improvement,
    _zerror_figure,
)
from aerolearn.models import GRAVITY
from aerolearn.references import FigureEight, Reference
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.disturbances import PayloadDrop


@dataclass(frozen=True)
class MassVariationConfig(AerialBaseConfig):
    """``slflc/mass-variation`` (Fig. 4.5): figure-8 with a payload drop after every lap.

    Attributes
    ----------
    length, width : figure-8 extent along x and y, m (2.6, 1.3)
    z : height, m
    period : s per lap (not given by the thesis)
    laps : laps flown; the first with the full payload
    drops : payload blocks dropped at the end of laps 1, 2, ..., kg (86, 114, 114, 143 g)
    """

    length: float = 2.6
    width: float = 1.3
    z: float = 1.5
    period: float = 12.0
    laps: int = 5
    drops: tuple[float, ...] = (0.086, 0.114, 0.114, 0.143)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.laps >= 1 and self.period > 0, "laps", "needs laps >= 1 and period > 0")
        require(len(self.drops) < self.laps, "drops", f"at most laps - 1 = {self.laps - 1} drops")


@register
class MassVariationExperiment(Experiment):
    """``slflc/mass-variation``: FLC vs SL-FLC with sequential payload drops (thesis Fig. 4.5)."""

    name = "slflc/mass-variation"
    description = (
        "FLC vs SL-FLC on a figure-8 with payload drops 86 -> 114 -> 114 -> 143 g (thesis §4.5.3 "
        "case I, Fig. 4.5)"
    )
    config_cls = MassVariationConfig
    scenario_file = "mass-variation-figure8"

    def quick_config(self, cfg: MassVariationConfig) -> MassVariationConfig:
        """Three 8-s laps with two drops."""
        return replace(cfg, period=8.0, laps=3, drops=cfg.drops[:2])

    def describe(self, cfg: MassVariationConfig) -> str:
        """The flown labels, vehicle, figure-8 and drops (the thesis's beside them)."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}, figure-8 {cfg.length:g} x "
            f"{cfg.width:g} m at z = {cfg.z:g} m, {cfg.laps} laps of {cfg.period:g} s, "
            f"{drop_count(cfg.drops)} of {grams(cfg.drops)} (thesis §4.5.3 case I, Fig. 4.5: "
            f"{grams(MassVariationConfig.drops)})."
        )

    def scenario(self, cfg: MassVariationConfig) -> Scenario:
        """The figure-8 with a drop after every lap (``scenarios/mass-variation-figure8.toml``)."""
        peak_speed = 2 * math.pi / cfg.period * math.hypot(cfg.length / 2, cfg.width)
        ref = FigureEight(
            length=cfg.length,
            width=cfg.width,
            z=cfg.z,
            period=cfg.period,
            laps=float(cfg.laps),
            ramp=start_ramp_s(peak_speed),
        )
        # a drop at the end of every lap (the start-up ramp delays each lap by half its length)
        times = tuple(ref.ramp / 2 + cfg.period * (i + 1) for i in range(len(cfg.drops)))
        return Scenario(
            name="figure-8 with payload drops (thesis §4.5.3 case I)",
            flight=cfg.flight,
            reference=cast(Reference, ref),  # duration: resolved from laps at construction
            disturbances=(PayloadDrop(times=times, drops=cfg.drops),),
            x0=(0.0, 0.0, cfg.z),
        )

    def run(self, cfg: MassVariationConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case I."""
        scenario = self.scenario(cfg)
        times = scenario.disturbances[0].times
        logs, runs, d0 = _fly_all(self.name, cfg, ctx, ThesisCase.MASS_VARIATION, scenario)
        thesis = _comparison_rows(
            runs, {"euclidean_error_mean_m": (0.1573, 0.0923), "z_error_mean_m": (0.1103, 0.0220)}
        )
        figures = {"z_error": _zerror_figure(logs, "Case I: mass variation", marks=times)}
        if "sl-flc" in logs:
            figures["adaptation"] = _adaptation_figure(logs["sl-flc"], "SL-FLC adaptation", times)
        if not logs:  # every label raised: their error rows are the result
            return ExperimentResult(runs, thesis=thesis, notes=_common_notes(cfg, d0))
        mass_left = next(logs[lab] for lab in cfg.controllers if lab in logs).truth_of("m")[-1]
        k_z, m0 = AerialFlcConfig().z.k_des[0], cfg.flight.load_vehicle().mass
        extra = {
            "drop_times_s": list(times),
            "final_mass_kg": float(mass_left),
            "flc_predicted_final_z_offset_m": float(GRAVITY * (1 - mass_left / m0) / k_z),
            "d_hat0": list(d0),
        }
        imp = _improvement(runs, "z_error_mean_m")
        if imp is not None:
            extra["z_improvement_pct"] = imp[1]
            thesis.append(ThesisRow("z tracking improvement", "80.05 %", f"{imp[1]:.2f} %"))
        notes = [
            *_common_notes(cfg, d0),
            f"Lap period {cfg.period:g} s (not given by the thesis); drops at {times} s. With a "
            "fixed nominal mass m0 the FLC's steady z offset at mass m is g (1 - m/m0)/k_z "
            f"(above the reference; {extra['flc_predicted_final_z_offset_m']:.3f} m at the end).",
        ]
        return ExperimentResult(runs, logs, figures, extra, thesis, notes)
