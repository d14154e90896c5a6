"""Baseline experiments with the cascaded PID controller (usable before any optimizer)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np

from aerolearn.config import require
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, register, versus
from aerolearn.experiments.flight import FlightConfig, check_labels, fly_labels
from aerolearn.parallel import derive_seed
from aerolearn.references import Circle, Reference
from aerolearn.scenarios import Scenario, start_ramp_s


@dataclass(frozen=True)
class PidCircleConfig:
    """Circle tracking (r = 1.5 m, 1 m/s, z = 1.5 m) with the PID baseline.

    Attributes
    ----------
    flight : vehicle, sensors, plant
    controllers : run labels to fly on the identical scenario and seed
    radius, speed, z : circle, m, m/s, m
    laps : number of laps flown
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("pid",)
    radius: float = 1.5
    speed: float = 1.0
    z: float = 1.5
    laps: float = 3.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(
            self.radius > 0 and self.speed > 0 and self.laps > 0,
            "laps",
            "circle values must be positive",
        )


@register
class PidCircle(Experiment):
    """``pid/circle``: the simulator, runner and report exercised with the PID baseline."""

    name = "pid/circle"
    description = "Cascaded PID on the 3D-printed tricopter tracking a 1.5 m circle at 1 m/s (no disturbance)."
    config_cls = PidCircleConfig
    scenario_file = "circle"

    def quick_config(self, cfg: PidCircleConfig) -> PidCircleConfig:
        return replace(cfg, laps=min(cfg.laps, 0.5))

    def describe(self, cfg: PidCircleConfig) -> str:
        """The flown labels, vehicle and circle."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle} tracking a {cfg.radius:g} m "
            f"circle at {cfg.speed:g} m/s, z = {cfg.z:g} m, {cfg.laps:g} laps (no disturbance)."
        )

    def scenario(self, cfg: PidCircleConfig) -> Scenario:
        """The undisturbed circle (``scenarios/circle.toml``)."""
        ref = Circle(
            radius=cfg.radius,
            speed=cfg.speed,
            z=cfg.z,
            laps=cfg.laps,
            center=(-cfg.radius, 0.0),
            # the start rule, at most half the motion (a fast short circle still flies)
            ramp=min(
                start_ramp_s(cfg.speed), 0.5 * cfg.laps * 2 * math.pi * cfg.radius / cfg.speed
            ),
        )
        # the circle's duration is resolved from its laps at construction
        return Scenario(
            name="circle without disturbances", flight=cfg.flight, reference=cast(Reference, ref)
        )

    def run(self, cfg: PidCircleConfig, ctx: RunContext) -> ExperimentResult:
        scenario = self.scenario(cfg)
        ref = scenario.reference
        logs, runs = fly_labels(
            self.name,
            scenario,
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            None,
            ctx.progress,
        )
        return ExperimentResult(
            runs=runs,
            logs=logs,
            extra={
                "reference_duration_s": ref.duration,
                "max_speed_m_s": max(
                    (float(np.max(np.linalg.norm(lg.ref_vel, axis=1))) for lg in logs.values()),
                    default=None,
                ),
            },
            notes=["No thesis counterpart: a baseline for the simulator and the report."],
        )
