"""``slflc/ground-effect``: FLC vs SL-FLC on a two-height circle in ground effect (thesis §4.5.3
case II, Fig. 4.7)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from aerolearn.control.flc_aerial import ThesisCase
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
    versus,
)
from aerolearn.experiments.flight import FlightConfig, section_errors
from aerolearn.experiments.sensitivity import Assumption, sensitivity
from aerolearn.experiments.sensitivity import notes as sensitivity_notes
from aerolearn.experiments.slflc.aerial import (
    AerialBaseConfig,
    _adaptation_figure,
    _common_notes,
    _comparison_rows,
    _fly_all,
    _improvement,
    _value,
    _zerror_figure,
)
from aerolearn.log import Log
from aerolearn.references import TwoHeightCircle
from aerolearn.scenarios import Scenario
from aerolearn.sim.disturbances import GroundEffect, ground_effect_ratio


@dataclass(frozen=True)
class GroundEffectConfig(AerialBaseConfig):
    """``slflc/ground-effect`` (Fig. 4.7): circle r = 1 m alternating 0.8 m and 0.125 m.

    Attributes
    ----------
    radius : m
    speed : m/s
    z_high, z_low : heights, m
    n_low : low sections (areas II and IV)
    transition : duration of each height change, s
    sensitivity : fly FLC and SL-FLC again at the alternatives of the values the headline rests
        on (the speed; the body factor K_b), see :mod:`aerolearn.experiments.sensitivity`

    The thesis flew this case at 1.410 kg (foam removed): ``flight.mass`` defaults to it.
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(mass=1.41))
    radius: float = 1.0
    speed: float = TwoHeightCircle.speed  # the 15-s lap read off Fig. 3.9
    z_high: float = 0.8
    z_low: float = 0.125
    n_low: int = 2
    transition: float = 2.0
    sensitivity: bool = True


@register
class GroundEffectExperiment(Experiment):
    """``slflc/ground-effect``: FLC vs SL-FLC close to the ground (thesis Fig. 4.7)."""

    name = "slflc/ground-effect"
    description = (
        "FLC vs SL-FLC on a two-height circle (0.8 m <-> 0.125 m) in ground effect (thesis "
        "§4.5.3 case II, Fig. 4.7)"
    )
    config_cls = GroundEffectConfig
    scenario_file = "ground-effect-ch4"

    def quick_config(self, cfg: GroundEffectConfig) -> GroundEffectConfig:
        """One low section at 1 m/s."""
        return replace(cfg, speed=1.0, n_low=1, transition=1.5)

    def describe(self, cfg: GroundEffectConfig) -> str:
        """The flown labels, vehicle and the two heights (the thesis's beside them)."""
        mass = "" if cfg.flight.mass is None else f" at {cfg.flight.mass:g} kg"
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}{mass}, circle r = "
            f"{cfg.radius:g} m at {cfg.speed:.2f} m/s between z = {cfg.z_high:g} m and "
            f"{cfg.z_low:g} m in ground effect (thesis §4.5.3 case II, Fig. 4.7: 0.8 m and "
            "0.125 m, 1.41 kg)."
        )

    def scenario(self, cfg: GroundEffectConfig) -> Scenario:
        """The two-height circle 0.8 m <-> 0.125 m (``scenarios/ground-effect-ch4.toml``)."""
        ref = TwoHeightCircle(
            radius=cfg.radius,
            speed=cfg.speed,
            center=(-cfg.radius, 0.0),
            z_high=cfg.z_high,
            z_low=cfg.z_low,
            n_low=cfg.n_low,
            transition=cfg.transition,
        )
        return Scenario(
            name="two-height circle in ground effect (thesis §4.5.3 case II)",
            flight=cfg.flight,
            reference=ref,
            disturbances=(GroundEffect(),),
            x0=(0.0, 0.0, cfg.z_high),
        )

    def run(self, cfg: GroundEffectConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case II (also inside the low sections)."""
        scenario = self.scenario(cfg)
        logs, runs, d0 = _fly_all(self.name, cfg, ctx, ThesisCase.GROUND_EFFECT, scenario)
        ref = scenario.reference
        assert isinstance(ref, TwoHeightCircle)  # self.scenario flies a two-height circle
        low = ref.low_sections()
        for lab, log in logs.items():
            runs[lab] |= section_errors(log, low)
        thesis = _comparison_rows(
            runs, {"euclidean_error_mean_m": (0.0803, 0.0783), "z_error_mean_m": (0.0369, 0.0213)}
        )
        ours = " / ".join(
            f"{lab} {100 * runs[lab]['z_error_max_low_m']:.2f} cm"
            for lab in ("flc", "sl-flc")
            if lab in logs  # flown (a label that raised has its error row only)
        )
        thesis.append(
            ThesisRow("max |z error| in ground effect", "FLC ~7 cm / SL-FLC < 2.5 cm", ours)
        )
        imp = _improvement(runs, "z_error_mean_m")
        if imp is not None:
            thesis.append(ThesisRow("z tracking improvement", "42.27 %", f"{imp[1]:.2f} %"))
        vehicle = cfg.flight.load_vehicle()
        ge = GroundEffect()
        extra: dict[str, Any] = {
            "low_sections_s": [list(s) for s in low],
            "ground_effect_model": ge.model.value,
            "thrust_ratio_z_0.15": float(ge.ratio(0.15, vehicle)),
            f"thrust_ratio_z_{cfg.z_low:g}": float(ge.ratio(cfg.z_low, vehicle)),
            "thrust_ratio_z_0.15_cheeseman_bennett": float(
                ground_effect_ratio(0.15, vehicle.rotor_radius)
            ),
            "d_hat0": list(d0),
        }
        if imp is not None:
            extra["z_improvement_pct"] = imp[1]
        spans = [tuple(s) for s in low]
        figures = {"z_error": _zerror_figure(logs, "Case II: ground effect", spans=spans)}
        if "sl-flc" in logs:
            figures["adaptation"] = _adaptation_figure(logs["sl-flc"], "SL-FLC adaptation")
        notes = [
            *_common_notes(cfg, d0),
            f"Ground effect: {ge.model.value} model (rotor radius {vehicle.rotor_radius} m); "
            f"thrust ratio {extra['thrust_ratio_z_0.15']:.4f} at z = 0.15 m "
            f"(Cheeseman-Bennett alone: {extra['thrust_ratio_z_0.15_cheeseman_bennett']:.4f}). "
            f"Take-off mass {vehicle.mass} kg.",
        ]
        if cfg.sensitivity and {"flc", "sl-flc"} <= set(runs):
            extra["sensitivity"] = self._sensitivity(cfg, ctx, _ground_figures(logs, runs, low))
            notes += sensitivity_notes(extra["sensitivity"])
        return ExperimentResult(runs, logs, figures, extra, thesis, notes)

    def _sensitivity(
        self, cfg: GroundEffectConfig, ctx: RunContext, used: dict[str, float]
    ) -> dict[str, Any]:
        """The z improvement again at the other speed and body factors considered."""
        vehicle = cfg.flight.load_vehicle()
        speed = Assumption(
            "speed",
            "circle speed",
            "m/s",
            cfg.speed,
            (
                f"--quick's (the full flight's {GroundEffectConfig.speed} m/s is "
                if ctx.quick
                else ""
            )
            + "the 15-s lap of the thesis's Fig. 3.9, climbs at ~15 s and 30 s; ch. 4 states none; "
            + "0.5 m/s was flown before"
            + (")" if ctx.quick else ""),
            (0.5,),
        )
        kb = Assumption(
            "K_b",
            "ground-effect body factor K_b",
            "",
            vehicle.ground_effect_body_factor,
            f"{vehicle.name}'s ground_effect_body_factor, calibrated on the thesis's FLC (~7 cm "
            "above the 0.125 m circle); the published quadrotor fit is 2",
            (0.0, 0.2),
        )
        skipped = {}
        if ctx.quick:
            skipped["speed"] = "--quick flies 1 m/s; the speeds belong to the full flight"
            kb = replace(kb, alternatives=(0.2,))  # reduced: one alternative

        def fly(a: Assumption, value: float) -> dict[str, float]:
            c = replace(cfg, controllers=("flc", "sl-flc"))
            if a.key == "speed":
                c = replace(c, speed=value)
            scenario = self.scenario(c)
            if a.key == "K_b":
                scenario = replace(scenario, disturbances=(GroundEffect(body_factor=value),))
            logs, runs, _ = _fly_all(self.name, c, ctx, ThesisCase.GROUND_EFFECT, scenario)
            ref = scenario.reference
            assert isinstance(ref, TwoHeightCircle)  # self.scenario flies a two-height circle
            return _ground_figures(logs, runs, ref.low_sections())

        note = (
            "--quick: a shortened flight at 1 m/s; K_b flown at 0.2 only, the speeds not at all."
            if ctx.quick
            else None
        )
        return sensitivity(
            "SL-FLC's z tracking improvement over FLC, %", used, (speed, kb), fly, skipped, note
        )


def _ground_figures(
    logs: dict[str, Log], runs: dict[str, dict[str, Any]], low: Sequence[tuple[float, float]]
) -> dict[str, float]:
    """The headline (z improvement, %) and what it is made of (m): each label's mean |z error|,
    and inside the low sections its mean |z error| and mean signed z offset (+: above)."""
    imp = _improvement(runs, "z_error_mean_m")
    out = {"headline": imp[1] if imp is not None else math.nan}
    for lab in ("flc", "sl-flc"):
        if lab not in logs:  # not flown, or raised (flight.error_run)
            for k in ("z_error_mean_m", "z_error_mean_low_m", "z_offset_low_m"):
                out[f"{lab}_{k}"] = math.nan
            continue
        log = logs[lab]
        sec = section_errors(log, low)
        inside = np.zeros(len(log.t), dtype=bool)
        for t0, t1 in low:
            inside |= (log.t >= t0) & (log.t < t1)  # as section_errors
        out[f"{lab}_z_error_mean_m"] = _value(runs, lab, "z_error_mean_m")
        out[f"{lab}_z_error_mean_low_m"] = float(sec["z_error_mean_low_m"])
        out[f"{lab}_z_offset_low_m"] = float(np.mean(log.pos[inside, 2] - log.ref_pos[inside, 2]))
    return out
