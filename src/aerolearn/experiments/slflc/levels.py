"""``slflc/mass-levels`` and ``slflc/wind-levels``: chapter 4's level studies (thesis Figs. 4.6 and
4.9)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.control.flc_aerial import ThesisCase
from aerolearn.experiments import plots
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register
from aerolearn.experiments.slflc.aerial import AerialBaseConfig, _common_notes, _d_hat0, _options
from aerolearn.experiments.slflc.wind_hover import WindHoverConfig, _fan_gust, _wind_reference
from aerolearn.experiments.studies import LEVEL_STUDY_POLICY, StudyGroup, level_study
from aerolearn.references import Hover
from aerolearn.scenarios import Scenario
from aerolearn.sim.disturbances import PayloadDrop
from aerolearn.sim.wind import WindLevel


def _level_study(
    name: str,
    cfg: AerialBaseConfig,
    ctx: RunContext,
    groups: list[tuple[str, Any, float, Any, float]],
    repeats: int,
    case: ThesisCase,
    x0: Sequence[float],
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """:func:`aerolearn.experiments.studies.level_study` over ``groups``.

    ``groups`` are ``(group name, reference, duration, disturbances of repeat j (callable j ->
    tuple), steady_from)``.
    """
    d0 = _d_hat0(cfg)

    def scenario_of(ref: Any, duration: float, dist_of: Any) -> Any:
        def make(seed: int) -> Scenario:
            return Scenario(
                name=name,
                flight=cfg.flight,
                reference=ref,
                disturbances=dist_of(seed),
                duration=duration,
                x0=(float(x0[0]), float(x0[1]), float(x0[2])),
            )

        return make

    study = [
        StudyGroup(g, scenario_of(ref, duration, dist_of), None, steady)
        for g, ref, duration, dist_of, steady in groups
    ]
    return level_study(
        name, study, cfg.controllers, repeats, ctx, lambda label: _options(label, case, d0)
    )


def _level_rows(raw: dict, key: str, thesis: str) -> list[ThesisRow]:
    means = {
        g: {lab: float(np.mean(v)) for lab, v in inner.items()} for g, inner in raw[key].items()
    }
    ours = "; ".join(
        f"{g}: " + ", ".join(f"{lab} {100 * m:.2f}" for lab, m in inner.items())
        for g, inner in means.items()
    )
    return [ThesisRow(f"mean {key} per level [cm]", thesis, ours)]


@dataclass(frozen=True)
class MassLevelsConfig(AerialBaseConfig):
    """``slflc/mass-levels`` (Fig. 4.6): hover at (0, 0, 1.5) m, one drop per flight, 4 levels.

    Attributes
    ----------
    levels : drop per level, kg (the thesis's blocks cumulated: 86, 200, 314, 457 g)
    repeats : flights per level and controller (thesis: 10)
    drop_time : nominal drop time, s
    drop_jitter : the drop time of each repeat is drawn uniformly in ``drop_time +- drop_jitter``
    duration : s
    steady_s : the last ``steady_s`` seconds are the steady-state window (Fig. 4.6b)
    """

    levels: tuple[float, ...] = (0.086, 0.200, 0.314, 0.457)
    repeats: int = 10
    drop_time: float = 10.0
    drop_jitter: float = 1.0
    duration: float = 30.0
    steady_s: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.repeats >= 1, "repeats", f"must be >= 1, got {self.repeats}")
        require(len(self.levels) >= 1, "levels", "needs at least one level")
        require(
            0 <= self.drop_jitter < self.drop_time < self.duration - self.steady_s,
            "drop_time",
            "needs 0 <= drop_jitter < drop_time < duration - steady_s",
        )


@register
class MassLevelsExperiment(Experiment):
    """``slflc/mass-levels``: statistics over four drop levels x repeats (thesis Fig. 4.6)."""

    failure_policy = LEVEL_STUDY_POLICY
    name = "slflc/mass-levels"
    description = (
        "FLC vs SL-FLC hovering through one payload drop of four sizes, repeated (thesis Fig. 4.6)"
    )
    config_cls = MassLevelsConfig

    def quick_config(self, cfg: MassLevelsConfig) -> MassLevelsConfig:
        """Two levels, two repeats, 12-s flights."""
        return replace(
            cfg,
            levels=(cfg.levels[0], cfg.levels[-1]),
            repeats=2,
            drop_time=4.0,
            drop_jitter=0.5,
            duration=12.0,
            steady_s=4.0,
        )

    def run(self, cfg: MassLevelsConfig, ctx: RunContext) -> ExperimentResult:
        """Fly the study; box plots of the mean Euclidean error (whole flight, steady state)."""
        ref = Hover(point=(0.0, 0.0, 1.5), duration=cfg.duration)
        groups = []
        for drop in cfg.levels:

            def dist_of(seed: int, drop: float = drop) -> tuple[Any, ...]:
                jitter = np.random.default_rng(seed).uniform(-cfg.drop_jitter, cfg.drop_jitter)
                return (PayloadDrop(times=(cfg.drop_time + float(jitter),), drops=(drop,)),)

            groups.append(
                (f"{1000 * drop:.0f} g", ref, cfg.duration, dist_of, cfg.duration - cfg.steady_s)
            )
        runs, raw, statuses = _level_study(
            self.name, cfg, ctx, groups, cfg.repeats, ThesisCase.MASS_VARIATION, (0.0, 0.0, 1.5)
        )
        figures = {
            "fig4-6a": plots.boxplot(
                raw["euclidean_error_mean_m"], "mean Euclidean error [m]", "Whole flight", "drop"
            ),
            "fig4-6b": plots.boxplot(
                raw["euclidean_error_steady_m"], "mean Euclidean error [m]", "Steady state", "drop"
            ),
        }
        thesis = _level_rows(
            raw, "euclidean_error_mean_m", "FLC grows with the drop; SL-FLC barely (Fig. 4.6a)"
        )
        thesis += _level_rows(
            raw, "euclidean_error_steady_m", "SL-FLC ~ constant at steady state (Fig. 4.6b)"
        )
        d0 = _d_hat0(cfg)
        notes = [
            *_common_notes(cfg, d0),
            "Level = one drop of the given mass per flight (the thesis's blocks cumulated, so "
            "that each level is larger than the previous); the drop time is jittered per repeat.",
        ]
        extra = {"values": raw, "exit_status": statuses, "d_hat0": list(d0)}
        return ExperimentResult(runs, {}, figures, extra, thesis, notes)


@dataclass(frozen=True)
class WindLevelsConfig(WindHoverConfig):
    """``slflc/wind-levels`` (Fig. 4.9): ``slflc/wind-hover`` at three fan levels x repeats.

    Attributes
    ----------
    levels : :class:`~aerolearn.sim.wind.WindLevel` values (1, 2, 3)
    repeats : flights per level and controller (thesis: 10)
    sensitivity : must stay false: the level study flies no sensitivity flights (the drag
        area's effect on the headline is shown by ``slflc/wind-hover``)
    """

    levels: tuple[int, ...] = (1, 2, 3)
    repeats: int = 10
    sensitivity: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            not self.sensitivity,
            "sensitivity",
            "slflc/wind-levels flies none; slflc/wind-hover shows the fan drag's effect",
        )
        require(self.repeats >= 1, "repeats", f"must be >= 1, got {self.repeats}")
        for lv in self.levels:
            require(lv in (1, 2, 3), "levels", f"levels are 1, 2, 3; got {lv!r}")


@register
class WindLevelsExperiment(Experiment):
    """``slflc/wind-levels``: statistics over three fan speed levels x repeats (Fig. 4.9)."""

    failure_policy = LEVEL_STUDY_POLICY
    name = "slflc/wind-levels"
    description = "FLC vs SL-FLC in fan wind of three speed levels, repeated (thesis Fig. 4.9)"
    config_cls = WindLevelsConfig

    def quick_config(self, cfg: WindLevelsConfig) -> WindLevelsConfig:
        """Levels 1 and 3, two repeats, 8-s flights."""
        return replace(cfg, levels=(1, 3), repeats=2, duration=8.0)

    def run(self, cfg: WindLevelsConfig, ctx: RunContext) -> ExperimentResult:
        """Fly the study; box plot of the mean Euclidean error per level."""
        ref = _wind_reference(cfg)
        groups = []
        for lv in cfg.levels:
            level = WindLevel(lv)
            lo, hi = level.speed_range
            gust = _fan_gust(cfg, level)
            groups.append(
                (
                    f"{lo:g}-{hi:g} m/s",
                    ref,
                    cfg.duration,
                    lambda seed, g=gust: (g,),
                    cfg.duration / 2,
                )
            )
        runs, raw, statuses = _level_study(
            self.name, cfg, ctx, groups, cfg.repeats, ThesisCase.WIND_GUST, cfg.point
        )
        figures = {
            "fig4-9": plots.boxplot(
                raw["euclidean_error_mean_m"],
                "mean Euclidean error [m]",
                "Wind levels",
                "fan speed",
            )
        }
        thesis = _level_rows(
            raw,
            "euclidean_error_mean_m",
            "both grow with the fan speed, SL-FLC negligibly (Fig. 4.9)",
        )
        d0 = _d_hat0(cfg)
        notes = [
            *_common_notes(cfg, d0),
            "Fan speed levels of the thesis's ch. 3 (2.4-3.0, 3.3-3.7, 3.8-4.2 m/s at the hover point); the "
            "thesis's ch. 4 levels are not given. Each repeat draws its own fan speeds and "
            "turbulence from its seed.",
        ]
        extra = {"values": raw, "exit_status": statuses, "d_hat0": list(d0)}
        return ExperimentResult(runs, {}, figures, extra, thesis, notes)
