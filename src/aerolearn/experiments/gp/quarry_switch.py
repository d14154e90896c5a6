"""``gp/quarry-switch``: NMPC collects data for 42 s, then GP-NMPC takes over in the same wind
(thesis §5.5.2, Fig. 5.5), against NMPC throughout."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from aerolearn.config import require
from aerolearn.experiments import metrics
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.flight import FlightConfig
from aerolearn.experiments.gp.figures import _cm, _fmt_pct, disturbance_figure
from aerolearn.experiments.gp.wall import (
    GpLearningOptions,
    WallPath,
    WindConfig,
    _fly_set,
    gp_fit_sentence,
)
from aerolearn.parallel import derive_seed


@dataclass(frozen=True)
class QuarrySwitchConfig:
    """``gp/quarry-switch`` (§5.5.2): NMPC for ``switch_s`` s, then GP-NMPC in the same wind.

    Attributes
    ----------
    flight, learning, wind : as in ``gp/wind-wall``
    path : the survey path (long enough to fly well past the switch)
    switch_s : when GP-NMPC takes over, s (thesis: 42)
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    wind: WindConfig = field(default_factory=WindConfig)
    path: WallPath = field(default_factory=lambda: WallPath(width=12.0))
    switch_s: float = 42.0

    def __post_init__(self) -> None:
        require(self.switch_s >= 0, "switch_s", "must be >= 0 (s)")


@register
class QuarrySwitchExperiment(Experiment):
    """``gp/quarry-switch``."""

    name = "gp/quarry-switch"
    description = (
        "NMPC collects data for 42 s, then GP-NMPC takes over in the same wind (thesis §5.5.2, "
        "Fig. 5.5), against NMPC throughout."
    )
    config_cls = QuarrySwitchConfig

    def describe(self, cfg: QuarrySwitchConfig) -> str:
        """The switch time, vehicle and wind (the thesis's 42 s beside them)."""
        w = cfg.wind
        return (
            f"NMPC on the {cfg.flight.vehicle} collects data for {cfg.switch_s:g} s, then GP-NMPC "
            f"takes over in the same wind (f_m = {w.f_m:g} N, T = {w.period:g} s), against NMPC "
            "throughout (thesis §5.5.2, Fig. 5.5: 42 s)."
        )

    def quick_config(self, cfg: QuarrySwitchConfig) -> QuarrySwitchConfig:
        return replace(
            cfg,
            path=replace(cfg.path, width=6.0, z_max=cfg.path.z_min),
            switch_s=5.0,
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: QuarrySwitchConfig, ctx: RunContext) -> ExperimentResult:
        ref = cfg.path.reference()
        require(ref.duration > cfg.switch_s + 5, "switch_s", "the path ends too soon after it")
        m = cfg.flight.load_vehicle().mass
        specs = [
            ("nmpc", "nmpc", cfg.learning.settings(m)),
            ("gp-nmpc", "gp-nmpc", cfg.learning.settings(m, gp_switch_time=cfg.switch_s)),
        ]
        seed = derive_seed(ctx.seed, "flight")
        logs, runs = _fly_set(
            self.name, specs, cfg.flight, ref, cfg.wind, seed, ctx.progress, t_from=cfg.switch_s
        )
        after = {}
        for key, log in logs.items():
            s = metrics.summary(log, window=(cfg.switch_s, math.inf), reference=ref)
            b = metrics.summary(log, window=(0.0, cfg.switch_s), reference=ref)
            runs[key]["after_switch"] = {
                "euclidean_error_mean_m": s.euclidean_error_mean_m,
                "abs_error_mean_m": s.abs_error_mean_m,
            }
            runs[key]["before_switch"] = {
                "euclidean_error_mean_m": b.euclidean_error_mean_m,
                "abs_error_mean_m": b.abs_error_mean_m,
            }
            after[key] = s.euclidean_error_mean_m
        rows = [
            ThesisRow("NMPC Euclidean mean error [cm]", "50.24", _cm(runs, "nmpc")),
            ThesisRow(
                "GP-NMPC Euclidean mean error after the switch [cm] (NMPC same window)",
                "39.10",
                f"{100 * after['gp-nmpc']:.2f} (NMPC {100 * after['nmpc']:.2f})",
            ),
            ThesisRow(
                "improvement after the switch",
                "22.2 % (real flight, calmer day)",
                _fmt_pct(metrics.improvement_pct(after["nmpc"], after["gp-nmpc"])),
            ),
        ]
        notes = [
            "The thesis's numbers are from its real flight (a calmer day than (5.22)'s f_m = 3 N); "
            "ours are simulated in (5.22). Both runs fly the same seeded wind.",
            f"Before {cfg.switch_s} s both runs are the same NMPC (GP-NMPC collects data only).",
        ]
        fit = gp_fit_sentence(logs, cfg.learning.gp_fit_latency_s)
        if fit:
            notes.append(fit)
        return ExperimentResult(
            runs=runs,
            logs=logs,
            figures={"disturbance": disturbance_figure(logs)},
            extra={"switch_s": cfg.switch_s, "duration_s": ref.duration},
            thesis=rows,
            notes=notes,
        )
