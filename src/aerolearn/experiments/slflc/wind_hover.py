"""``slflc/wind-hover``: FLC vs SL-FLC hovering with sinusoidal z in the fans' wind (thesis §4.5.3
case III, Fig. 4.8)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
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
from aerolearn.references import SinusoidalHover
from aerolearn.scenarios import Scenario
from aerolearn.sim.wind import FanGust, WindLevel, thesis_fans


@dataclass(frozen=True)
class WindHoverConfig(AerialBaseConfig):
    """``slflc/wind-hover`` (Fig. 4.8): hover with sinusoidal z in the wind of two fans.

    Attributes
    ----------
    point : hover point, m
    amplitude, period : z oscillation, m and s
    duration : s
    fan_distance : fans' distance from the origin, m (ch. 4: 2.2; blowing along -x and +y)
    speed_range : fan wind speed range at the hover point, m/s (ch. 4: 4.2-4.8)
    sensitivity : ``slflc/wind-hover`` only: fly FLC and SL-FLC again at the other fan drag
        areas considered (:mod:`aerolearn.experiments.sensitivity`)
    """

    point: tuple[float, float, float] = (0.0, 0.0, 1.3)
    amplitude: float = 0.5
    period: float = 10.0
    duration: float = 30.0
    fan_distance: float = 2.2
    speed_range: tuple[float, float] = (4.2, 4.8)
    sensitivity: bool = True


def _fan_gust(cfg: WindHoverConfig, level: WindLevel | None = None) -> FanGust:
    fans = thesis_fans(cfg.fan_distance, chapter=4)
    if level is None:
        return FanGust(fans=fans, speed_range=cfg.speed_range, reference_distance=cfg.fan_distance)
    return FanGust(fans=fans, level=level, reference_distance=cfg.fan_distance)


def _wind_reference(cfg: WindHoverConfig) -> SinusoidalHover:
    return SinusoidalHover(
        point=cfg.point, amplitude=cfg.amplitude, period=cfg.period, duration=cfg.duration
    )


@register
class WindHoverExperiment(Experiment):
    """``slflc/wind-hover``: FLC vs SL-FLC in a fan wind gust (thesis Fig. 4.8)."""

    name = "slflc/wind-hover"
    description = (
        "FLC vs SL-FLC hovering with sinusoidal z in the wind of two fans (-x, +y; 4.2-4.8 m/s) "
        "(thesis §4.5.3 case III, Fig. 4.8)"
    )
    config_cls = WindHoverConfig
    scenario_file = "fans-hover-ch4"

    def quick_config(self, cfg: WindHoverConfig) -> WindHoverConfig:
        """10 s instead of 30 s."""
        return replace(cfg, duration=10.0)

    def describe(self, cfg: WindHoverConfig) -> str:
        """The flown labels, vehicle and fan wind (the thesis's beside them)."""
        lo, hi = cfg.speed_range
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle} hovering at "
            f"z = {cfg.point[2]:g} m with a {cfg.amplitude:g} m sinusoid in z for {cfg.duration:g} s "
            f"in the wind of two fans {cfg.fan_distance:g} m away (-x, +y; {lo:g}-{hi:g} m/s) "
            "(thesis §4.5.3 case III, Fig. 4.8: 4.2-4.8 m/s)."
        )

    def scenario(self, cfg: WindHoverConfig) -> Scenario:
        """Hover with sinusoidal z in the ch.-4 fans' wind (``scenarios/wind-hover-ch4.toml``)."""
        return Scenario(
            name="hover with sinusoidal z in the wind of two fans (thesis §4.5.3 case III)",
            flight=cfg.flight,
            reference=_wind_reference(cfg),
            disturbances=(_fan_gust(cfg),),
            x0=(cfg.point[0], cfg.point[1], cfg.point[2]),
        )

    def run(self, cfg: WindHoverConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case III."""
        logs, runs, d0 = _fly_all(self.name, cfg, ctx, ThesisCase.WIND_GUST, self.scenario(cfg))
        thesis = _comparison_rows(runs, {"euclidean_error_mean_m": (0.1713, 0.0725)})
        for lab, log in logs.items():
            runs[lab]["mean_offset_xy_m"] = [
                float(v) for v in np.mean(log.pos[:, :2] - log.ref_pos[:, :2], axis=0)
            ]
        imp = _improvement(runs, "euclidean_error_mean_m")
        extra: dict[str, Any] = {"d_hat0": list(d0)}
        if imp is not None:
            extra["euclidean_improvement_pct"] = imp[1]
            thesis.append(ThesisRow("Euclidean tracking improvement", "57.68 %", f"{imp[1]:.2f} %"))
        if not logs:  # every label raised: their error rows are the result
            return ExperimentResult(runs, thesis=thesis, notes=_common_notes(cfg, d0))
        f0 = next(logs[lab] for lab in cfg.controllers if lab in logs)
        extra["wind_force_mean_N"] = [float(v) for v in np.mean(f0.truth[:, 1:4], axis=0)]
        figures = {"z_error": _zerror_figure(logs, "Case III: wind gust")}
        if "sl-flc" in logs:
            figures["adaptation"] = _adaptation_figure(logs["sl-flc"], "SL-FLC adaptation")
        notes = [
            *_common_notes(cfg, d0),
            "Fans 2.2 m from the origin blowing along -x and +y at 4.2-4.8 m/s (ch. 4); drag "
            "calibrated by the simulator (aerolearn.sim.wind.FanGust). The FLC keeps an "
            "offset along -x/+y (the thesis's observation).",
        ]
        if cfg.sensitivity and {"flc", "sl-flc"} <= set(runs):
            extra["sensitivity"] = self._sensitivity(cfg, ctx, _wind_figures(runs))
            notes += sensitivity_notes(extra["sensitivity"])
        return ExperimentResult(runs, logs, figures, extra, thesis, notes)

    def _sensitivity(
        self, cfg: WindHoverConfig, ctx: RunContext, used: dict[str, float]
    ) -> dict[str, Any]:
        """The Euclidean improvement again at the other fan drag areas considered."""
        gust = _fan_gust(cfg)
        cda = Assumption(
            "cda",
            "fans' drag area C_d A",
            "m^2",
            gust.cda,
            "aerolearn's calibration (~1.5 N per fan at 3.5 m/s at the hover point, inside the "
            "NMHE's 4 N bounds); the thesis gives no drag",
            (0.3,) if ctx.quick else (0.1, 0.3),  # --quick: reduced to one alternative
        )

        def fly(a: Assumption, value: float) -> dict[str, float]:
            c = replace(cfg, controllers=("flc", "sl-flc"))
            scenario = replace(self.scenario(c), disturbances=(replace(gust, cda=value),))
            _, runs, _ = _fly_all(self.name, c, ctx, ThesisCase.WIND_GUST, scenario)
            return _wind_figures(runs)

        note = "--quick: a 10-s flight; C_d A flown at 0.3 m^2 only." if ctx.quick else None
        return sensitivity(
            "SL-FLC's Euclidean tracking improvement over FLC, %", used, (cda,), fly, note=note
        )


def _wind_figures(runs: dict[str, dict[str, Any]]) -> dict[str, float]:
    """The headline (Euclidean improvement, %) and each label's mean Euclidean error (m)."""
    imp = _improvement(runs, "euclidean_error_mean_m")
    out = {"headline": imp[1] if imp is not None else math.nan}
    for lab in ("flc", "sl-flc"):
        out[f"{lab}_euclidean_error_mean_m"] = _value(runs, lab, "euclidean_error_mean_m")
    return out
