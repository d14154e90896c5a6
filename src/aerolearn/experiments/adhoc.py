"""``scenario``: fly any scenario file with any run labels (``aerolearn run --scenario FILE``).

The experiment behind ``aerolearn run --scenario FILE.toml --controllers a,b,c``: it loads a
:class:`~aerolearn.scenarios.Scenario` (a shipped name such as ``payload-drop-circle`` or the path
of a user's file), flies every label on it with the same seed, and writes the standard report
(metrics table, trajectory and error figures, ``metrics.json``). There is no thesis table: the
scenario is the user's.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from aerolearn.config import require
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, register
from aerolearn.experiments.flight import check_labels, fly_labels
from aerolearn.parallel import derive_seed
from aerolearn.recipes import FlcOptions, LabelSettings, LearningOptions
from aerolearn.scenarios import resolve, with_profile
from aerolearn.sim.profile import PlantProfile


@dataclass(frozen=True)
class ScenarioRunConfig:
    """Settings of ``aerolearn run scenario`` (``--scenario`` fills ``scenario``).

    Attributes
    ----------
    scenario : a shipped scenario name (``aerolearn.scenarios.shipped_scenarios()``) or the path
        of a scenario TOML file
    controllers : run labels flown on the identical scenario and seed
    learning : overrides of the NMPC/NMHE recipes
    flc : overrides of the FLC recipes
    quick_seconds : flight time of a ``--quick`` run, s
    profile : the plant profile every flight flies in (:class:`~aerolearn.sim.profile.PlantProfile`;
        ``--profile``); None: the scenario file's own (``[flight] profile``, default ``flight``)
    """

    scenario: str = "circle"
    controllers: tuple[str, ...] = ("pid", "sl-flc", "nmpc-nmhe")
    learning: LearningOptions = field(default_factory=LearningOptions)
    flc: FlcOptions = field(default_factory=FlcOptions)
    quick_seconds: float = 8.0
    profile: PlantProfile | None = None

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(self.quick_seconds > 0, "quick_seconds", "must be positive (s)")


@register
class ScenarioExperiment(Experiment):
    """``scenario``: any scenario, any labels, the standard report."""

    name = "scenario"
    description = (
        "Fly a scenario file (--scenario FILE.toml or a shipped name) with any run labels."
    )
    config_cls = ScenarioRunConfig

    def run(self, cfg: ScenarioRunConfig, ctx: RunContext) -> ExperimentResult:
        """Fly every label on the scenario; standard metrics only."""
        scenario = resolve(cfg.scenario)
        if cfg.profile is not None:
            scenario = with_profile(scenario, cfg.profile)
        notes = [f"Scenario: {scenario.name} ({cfg.scenario})."]
        if ctx.quick:
            scenario = replace(scenario, duration=min(scenario.flight_time, cfg.quick_seconds))
            notes.append(f"Quick run: the first {scenario.flight_time:g} s of the scenario only.")
        logs, runs = fly_labels(
            self.name,
            scenario,
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            LabelSettings(learning=cfg.learning, flc=cfg.flc),
            ctx.progress,
        )
        extra = {"scenario": scenario.to_mapping(), "mass_range_kg": list(scenario.mass_range())}
        return ExperimentResult(runs=runs, logs=logs, extra=extra, notes=notes)
