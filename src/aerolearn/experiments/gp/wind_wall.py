"""``gp/wind-wall``: NMPC vs NMPC-NMHE vs GP-NMPC, the M100 surveying a chalk wall in the outdoor wind
(5.22) (thesis §5.5.1, Fig. 5.4)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from aerolearn.experiments import metrics
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, register, versus
from aerolearn.experiments.flight import FlightConfig, check_labels
from aerolearn.experiments.gp.figures import _thesis_rows, axis_errors_figure, disturbance_figure
from aerolearn.experiments.gp.wall import (
    DEFAULT_LABELS,
    GpLearningOptions,
    WallPath,
    WindConfig,
    _fly_set,
    gp_fit_sentence,
)
from aerolearn.parallel import derive_seed
from aerolearn.recipes import LabelSettings
from aerolearn.scenarios import Scenario


@dataclass(frozen=True)
class WindWallConfig:
    """``gp/wind-wall`` (Fig. 5.4a-e).

    Attributes
    ----------
    flight : vehicle (the M100), sensors, plant
    controllers : run labels
    learning : controller settings
    wind : the wind (5.22)
    path : the survey path
    thesis_nmhe : also fly NMHE-NMPC with the thesis's §5.5.1 u_r (``nmpc-nmhe_thesis-ur``)
    compare_kernels : also fly GP-NMPC with the pseudo-periodic kernel (``gp-nmpc_pp``)
    """

    flight: FlightConfig = field(default_factory=lambda: FlightConfig(vehicle="quad-m100"))
    controllers: tuple[str, ...] = DEFAULT_LABELS
    learning: GpLearningOptions = field(default_factory=GpLearningOptions)
    wind: WindConfig = field(default_factory=WindConfig)
    path: WallPath = field(default_factory=WallPath)
    thesis_nmhe: bool = True
    compare_kernels: bool = False

    def __post_init__(self) -> None:
        check_labels(self.controllers)


def _wall_specs(cfg: WindWallConfig) -> list[tuple[str, str, LabelSettings]]:
    m = cfg.flight.load_vehicle().mass
    specs = [(lab, lab, cfg.learning.settings(m)) for lab in cfg.controllers]
    if cfg.thesis_nmhe and "nmpc-nmhe" in cfg.controllers:
        specs.append(
            (
                "nmpc-nmhe_thesis-ur",
                "nmpc-nmhe",
                cfg.learning.settings(m, input_reference="thesis-nmhe"),
            )
        )
    if cfg.compare_kernels and "gp-nmpc" in cfg.controllers:
        specs.append(
            ("gp-nmpc_pp", "gp-nmpc", cfg.learning.settings(m, gp_kernel="pseudo-periodic"))
        )
    return specs


@register
class WindWallExperiment(Experiment):
    """``gp/wind-wall``."""

    name = "gp/wind-wall"
    description = (
        "NMPC vs NMPC-NMHE vs GP-NMPC, M100 surveying a chalk wall in the outdoor wind (5.22) "
        "(thesis §5.5.1, Fig. 5.4)."
    )
    config_cls = WindWallConfig
    scenario_file = "wind-wall-m100"

    def scenario(self, cfg: WindWallConfig) -> Scenario:
        """The M100's wall survey in the outdoor wind (``scenarios/wind-wall-m100.toml``)."""
        return Scenario(
            name="M100 wall survey in the outdoor wind (5.22) (thesis §5.5.1)",
            flight=cfg.flight,
            reference=cfg.path.reference(),
            disturbances=(cfg.wind.disturbance(),),
        )

    def describe(self, cfg: WindWallConfig) -> str:
        """The flown labels, vehicle, path and wind (the thesis's M100 and wind beside them)."""
        w = cfg.wind
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle} surveying a wall "
            f"({cfg.path.width:g} m passes at {cfg.path.speed:g} m/s) in the outdoor wind (5.22) "
            f"with f_m = {w.f_m:g} N, T = {w.period:g} s, sigma_w = {w.sigma_w:g} N (thesis "
            "§5.5.1, Fig. 5.4: the M100, f_m = 3 N, T = 10 s)."
        )

    def quick_config(self, cfg: WindWallConfig) -> WindWallConfig:
        return replace(
            cfg,
            path=replace(cfg.path, width=2.0, z_max=cfg.path.z_min),
            # the fit on 3 s of data takes a fraction of the 15 s fit's 9.3 s
            learning=replace(cfg.learning, gp_long_s=3.0, gp_fit_latency_s=1.0),
        )

    def run(self, cfg: WindWallConfig, ctx: RunContext) -> ExperimentResult:
        ref = cfg.path.reference()
        logs, runs = _fly_set(
            self.name,
            _wall_specs(cfg),
            cfg.flight,
            ref,
            cfg.wind,
            derive_seed(ctx.seed, "flight"),
            ctx.progress,
            t_from=cfg.learning.gp_from_s,
        )
        figures = {"disturbance": disturbance_figure(logs), "axis_errors": axis_errors_figure(logs)}
        notes = [
            f"Path: {ref.duration:.1f} s wall survey ({cfg.path.width} m passes at "
            f"z = {cfg.path.z_min}..{cfg.path.z_max} m, {cfg.path.speed} m/s, "
            f"{cfg.path.wall_distance} m from the wall); yaw = the constant wall-facing heading "
            "(the two distance sensors are not modelled).",
            f"All NMPC variants fly the same weights ({cfg.learning.nmpc_weights}); GP-NMPC "
            "uses bounds (5.21), NMPC/NMPC-NMHE (3.6)'s bounds scaled to the vehicle.",
            metrics.tilt_bound_sentence(logs),
            "GP-NMPC flies the nominal model until sub-GP1 is built (learning.gp_long_s s of "
            "data, then its hyperparameter fit's learning.gp_fit_latency_s s); the error means "
            "cover the whole flight.",
            "(5.18a)'s ||p_k||_Wp term is not used: p_k are data, the term is a constant. The GP "
            "variance backs the tilt/thrust bounds off instead (learning.gp_variance).",
        ]
        fit = gp_fit_sentence(logs, cfg.learning.gp_fit_latency_s)
        if fit:
            notes.append(fit)
        return ExperimentResult(
            runs=runs,
            logs=logs,
            figures=figures,
            extra={"duration_s": ref.duration},
            thesis=_thesis_rows(runs),
            notes=notes,
        )
