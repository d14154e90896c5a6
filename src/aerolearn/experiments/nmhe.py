"""Thesis chapter 3: adaptive NMPC-NMHE position control (run labels ``nmpc`` and ``nmpc-nmhe``).

Each experiment flies the same seeded scenario with every run label in ``controllers`` (any of
``pid``, ``flc``, ``sl-flc``, ``nmpc``, ``nmpc-nmhe``) and reports the thesis's Table 3.2 beside
our numbers. The simulator is not the thesis's lab: the targets are the thesis's direction and
most of its size.

Deviation (documented): the thesis's NMHE bounds (3.7) allow 1.35 <= m <= 2.0 kg, but its own
payload-drop case ends at 1.442 - 0.457 = 0.985 kg, and in ground effect the apparent mass
(m over the thrust ratio, 1.075 at 0.15 m with the multirotor model) falls below 1.35 kg too;
aerolearn's payload and ground-effect experiments use 0.8 <= m <= 2.0 kg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np

from aerolearn.config import require
from aerolearn.experiments import metrics, plots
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
from aerolearn.experiments.flight import (
    FlightConfig,
    check_labels,
    fly_labels,
    improvement,
    section_errors,
)
from aerolearn.experiments.studies import LEVEL_STUDY_POLICY, StudyGroup, level_study
from aerolearn.models import GRAVITY, VehicleKind, VehicleParams, hover_trim
from aerolearn.parallel import derive_seed
from aerolearn.recipes import LabelSettings, LearningOptions
from aerolearn.references import (
    Circle,
    Reference,
    SinusoidalHover,
    SlantedCircle,
    TwoHeightCircle,
)
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.disturbances import (
    FanGust,
    GroundEffect,
    PayloadDrop,
    WindLevel,
    ground_effect_ratio,
    thesis_fans,
)

#: Table 3.2 (cm): case -> (Euclidean NMPC, Euclidean NMPC-NMHE, z NMPC, z NMPC-NMHE)
TABLE_3_2 = {
    "1": (17.72, 15.93, 5.61, 1.09),
    "2": (18.52, 13.80, 10.91, 4.59),
    "3a": (20.78, 15.15, None, None),
    "3b": (17.70, 10.47, None, None),
}
PAYLOAD_DROPS = (0.086, 0.114, 0.114, 0.143)


def _improvement(
    runs: dict[str, dict[str, Any]], key: str, a: str = "nmpc", b: str = "nmpc-nmhe"
) -> float | None:
    imp = improvement(runs, key, a, b)
    return None if imp is None else imp[1]


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f} %"


def _cm(runs: dict[str, dict[str, Any]], label: str, key: str) -> str:
    v = runs.get(label, {}).get(key)
    return "–" if v is None else f"{100 * v:.2f}"


def _table_rows(case: str, runs: dict[str, dict[str, Any]], z: bool = True) -> list[ThesisRow]:
    e0, e1, z0, z1 = TABLE_3_2[case]
    rows = [
        ThesisRow(
            f"case {case}: Euclidean error NMPC [cm]",
            f"{e0}",
            _cm(runs, "nmpc", "euclidean_error_mean_m"),
        ),
        ThesisRow(
            f"case {case}: Euclidean error NMPC-NMHE [cm]",
            f"{e1}",
            _cm(runs, "nmpc-nmhe", "euclidean_error_mean_m"),
        ),
        ThesisRow(
            f"case {case}: Euclidean improvement",
            _pct(metrics.improvement_pct(e0, e1)),
            _pct(_improvement(runs, "euclidean_error_mean_m")),
        ),
    ]
    if z and z0 is not None and z1 is not None:
        rows += [
            ThesisRow(
                f"case {case}: z error NMPC [cm]", f"{z0}", _cm(runs, "nmpc", "z_error_mean_m")
            ),
            ThesisRow(
                f"case {case}: z error NMPC-NMHE [cm]",
                f"{z1}",
                _cm(runs, "nmpc-nmhe", "z_error_mean_m"),
            ),
            ThesisRow(
                f"case {case}: z improvement",
                _pct(metrics.improvement_pct(z0, z1)),
                _pct(_improvement(runs, "z_error_mean_m")),
            ),
        ]
    learn = runs.get("nmpc-nmhe", {})
    if "solve_time_ms" in learn:
        rows.append(
            ThesisRow(
                "NMPC step, median [ms] (thesis: ACADO C code on a Raspberry Pi 3)",
                "4.3",
                f"{learn['solve_time_ms']['median']:.2f}",
            )
        )
    if "nmhe_solve_time_ms" in learn:
        rows.append(
            ThesisRow(
                "NMHE step, median [ms]", "6.2", f"{learn['nmhe_solve_time_ms']['median']:.2f}"
            )
        )
    return rows


def mass_bounds_note(learning: LearningOptions) -> str:
    """The NMHE mass bounds the run flew with (``learning.mass_bounds``), beside the thesis's."""
    if learning.mass_bounds is None:
        return "NMHE mass bounds: (3.7)'s rule, scaled to the vehicle (learning.mass_bounds unset)."
    lo, hi = learning.mass_bounds
    return (
        f"NMHE mass bounds are {lo:g}-{hi:g} kg here: the thesis's (3.7) 1.35 kg lower bound is "
        "above its own final mass of 0.985 kg."
    )


def fy_notes(vehicle: VehicleParams) -> list[str]:
    """The chapter-3 reports' note on the tricopter's side force, for the flown ``vehicle``.

    Empty for a quadrotor (no side force at hover); for a tricopter the force is measured from its
    hover trim, ``m g sin(phi_trim)`` (N).
    """
    if vehicle.kind is not VehicleKind.TRICOPTER:
        return []
    fy = vehicle.mass * GRAVITY * math.sin(hover_trim(vehicle).phi)
    return [
        "The 6-state model has no side force, but the tricopter's tilted tail rotor pushes "
        f"sideways (m g sin(phi_trim) = {fy:.2f} N at {vehicle.mass:g} kg): the NMHE's Fy estimate "
        "carries it, while the 'truth' columns hold only the external forces, so Fy's estimation "
        "error includes that bias."
    ]


# ----------------------------------------------------------------------------- payload drop
@dataclass(frozen=True)
class PayloadDropConfig:
    """Case 1 (§3.4.1.3, Fig. 3.8): circle r = 1.5 m at 1 m/s, one lap at 1.442 kg, then drops.

    Attributes
    ----------
    flight : vehicle, sensors, plant
    controllers : run labels
    learning : NMPC/NMHE settings
    radius, speed, z : the circle (m, m/s, m)
    drops : payload masses dropped, kg (thesis: 86, 114, 114, 143 g)
    first_drop_laps, laps_between_drops : drop schedule in laps
    laps_after : laps flown after the last drop
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    learning: LearningOptions = field(
        default_factory=lambda: LearningOptions(mass_bounds=(0.8, 2.0))
    )
    radius: float = 1.5
    speed: float = 1.0
    z: float = 1.5
    drops: tuple[float, ...] = PAYLOAD_DROPS
    first_drop_laps: float = 1.0
    laps_between_drops: float = 1.0
    laps_after: float = 1.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(all(d > 0 for d in self.drops), "drops", "must be positive (kg)")
        require(
            self.first_drop_laps > 0 and self.laps_between_drops > 0,
            "first_drop_laps",
            "must be positive",
        )

    def schedule(self) -> tuple[float, tuple[float, ...]]:
        """(duration, drop times) in s; the start-up ramp delays every lap by half its length."""
        lap = 2 * math.pi * self.radius / self.speed
        half_ramp = 0.5 * start_ramp_s(self.speed)
        times = tuple(
            half_ramp + lap * (self.first_drop_laps + i * self.laps_between_drops)
            for i in range(len(self.drops))
        )
        return times[-1] + lap * self.laps_after + half_ramp, times


@register
class PayloadDropExperiment(Experiment):
    """``nmhe/payload-drop``."""

    name = "nmhe/payload-drop"
    description = "NMPC vs NMPC-NMHE, circle with four payload drops (thesis §3.4.1.3 case 1, Fig. 3.8, Table 3.2)."
    config_cls = PayloadDropConfig
    scenario_file = "payload-drop-circle"

    def quick_config(self, cfg: PayloadDropConfig) -> PayloadDropConfig:
        return replace(cfg, drops=cfg.drops[:1], first_drop_laps=0.5, laps_after=0.5)

    def describe(self, cfg: PayloadDropConfig) -> str:
        """The flown labels, vehicle, circle and drops (the thesis's four drops beside them)."""
        return (
            f"{versus(cfg.controllers)} on the {cfg.flight.vehicle}, circle r = {cfg.radius:g} m "
            f"at {cfg.speed:g} m/s, z = {cfg.z:g} m, with {drop_count(cfg.drops)} of "
            f"{grams(cfg.drops)} (thesis §3.4.1.3 case 1, Fig. 3.8, Table 3.2: four drops of "
            f"{grams(PAYLOAD_DROPS)})."
        )

    def scenario(self, cfg: PayloadDropConfig) -> Scenario:
        """The circle with its drop schedule (shipped as ``scenarios/payload-drop-circle.toml``)."""
        duration, times = cfg.schedule()
        # the circle passes through the thesis's start x(0) = [0, 0, z]: centred at (-r, 0)
        ref = Circle(
            radius=cfg.radius,
            speed=cfg.speed,
            z=cfg.z,
            duration=duration,
            center=(-cfg.radius, 0.0),
            ramp=start_ramp_s(cfg.speed),
        )
        return Scenario(
            name=f"circle with {drop_count(cfg.drops)} (thesis §3.4.1.3 case 1)",
            flight=cfg.flight,
            reference=cast(Reference, ref),  # the circle's duration is given (laps derived)
            disturbances=(PayloadDrop(times=times, drops=cfg.drops),),
            duration=duration,
            x0=(0.0, 0.0, cfg.z),
        )

    def run(self, cfg: PayloadDropConfig, ctx: RunContext) -> ExperimentResult:
        _, times = cfg.schedule()
        logs, runs = fly_labels(
            self.name,
            self.scenario(cfg),
            cfg.controllers,
            derive_seed(ctx.seed, "flight"),
            LabelSettings(learning=cfg.learning),
            ctx.progress,
        )
        extra: dict[str, Any] = {"drop_times_s": list(times), "mass_after_drops_kg": []}
        m = cfg.flight.load_vehicle().mass
        for d in cfg.drops:
            m -= d
            extra["mass_after_drops_kg"].append(m)
        notes = [
            "The thesis's Table 3.2 and its text disagree for case 1 (text: 15.98 -> 9.62 cm Euclidean, "
            "11.13 -> 1.59 cm z; table: 17.72 -> 15.93, 5.61 -> 1.09); the table is quoted below.",
            mass_bounds_note(cfg.learning),
        ]
        for label, log in logs.items():
            if "m" in log.meta.get("estimate_names", []):
                checks = []
                for ti in (3.0, *[t + 3.0 for t in times]):
                    k = int(np.searchsorted(log.t, ti))
                    if k < len(log):
                        est, true = log.estimate_of("m")[k], log.truth_of("m")[k]
                        checks.append(
                            {
                                "t_s": float(log.t[k]),
                                "estimate_kg": float(est),
                                "true_kg": float(true),
                                "rel_error": float(abs(est - true) / true),
                            }
                        )
                runs[label]["mass_check_3s_after_drops"] = checks
                runs[label]["mass_rel_error_max_3s_after_drops"] = max(
                    (c["rel_error"] for c in checks), default=None
                )
        rows = _table_rows("1", runs)
        worst = runs.get("nmpc-nmhe", {}).get("mass_rel_error_max_3s_after_drops")
        if worst is not None:
            rows.append(
                ThesisRow(
                    "mass estimate error 3 s after each drop, worst", "–", f"{100 * worst:.2f} %"
                )
            )
        return ExperimentResult(
            runs=runs,
            logs=logs,
            extra=extra,
            thesis=rows,
            notes=[*notes, *fy_notes(cfg.flight.load_vehicle())],
        )


# ----------------------------------------------------------------------------- ground effect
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


# ----------------------------------------------------------------------------- wind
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


# ----------------------------------------------------------------------------- level studies
@dataclass(frozen=True)
class LevelStudyConfig:
    """A level study: ``repeats`` seeded flights per level and run label, as box plots.

    Attributes
    ----------
    flight, controllers, learning : as in the other experiments
    repeats : flights per level and label (thesis: 10)
    duration : flight time, s
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("nmpc", "nmpc-nmhe")
    learning: LearningOptions = field(
        default_factory=lambda: LearningOptions(mass_bounds=(0.8, 2.0))
    )
    repeats: int = 10
    duration: float = 20.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(self.repeats >= 1, "repeats", "must be >= 1")
        require(self.duration > 0, "duration", "must be positive (s)")


def _level_scenario(kind: str, level: int, cfg: LevelStudyConfig) -> tuple[Scenario, Any]:
    """Level ``level`` of the payload or wind study, and its evaluation window."""
    ref: Reference
    if kind == "payload":
        drop = sum(PAYLOAD_DROPS[: level + 1])
        circle = Circle(radius=1.5, speed=1.0, z=1.5, duration=cfg.duration, ramp=start_ramp_s(1.0))
        ref = cast(Reference, circle)  # its duration is given (the laps derived)
        dist: tuple = (PayloadDrop(times=(cfg.duration / 4,), drops=(drop,)),)
        window = (cfg.duration / 4, cfg.duration)
    else:
        ref = SinusoidalHover(
            point=(0.0, 0.0, 1.0), amplitude=0.5, period=10.0, duration=cfg.duration
        )
        dist = (FanGust(fans=thesis_fans(2.5, chapter=3), level=list(WindLevel)[level]),)
        window = None
    sc = Scenario(f"{kind} level {level + 1}", cfg.flight, ref, dist, duration=cfg.duration)
    return sc, window


class _LevelStudy(Experiment):
    failure_policy = LEVEL_STUDY_POLICY
    config_cls = LevelStudyConfig
    kind = "payload"
    levels: tuple[str, ...] = ()

    def quick_config(self, cfg: LevelStudyConfig) -> LevelStudyConfig:
        return replace(cfg, repeats=2, duration=min(cfg.duration, 6.0))

    def run(self, cfg: LevelStudyConfig, ctx: RunContext) -> ExperimentResult:
        groups = []
        for i, lv in enumerate(self.levels):
            sc, window = _level_scenario(self.kind, i, cfg)

            def scenario_of(seed: int, sc: Scenario = sc) -> Scenario:
                return sc

            groups.append(StudyGroup(lv, scenario_of, window))
        settings = LabelSettings(learning=cfg.learning)
        _, raw, statuses = level_study(
            self.name, groups, cfg.controllers, cfg.repeats, ctx, lambda label: settings
        )
        # a flight that did not end well counts as missing (NaN) in the box plots
        table = {
            lv: {
                lab: [
                    v if st == "ok" else float("nan")
                    for v, st in zip(
                        raw["euclidean_error_mean_m"][lv][lab], statuses[lv][lab], strict=True
                    )
                ]
                for lab in cfg.controllers
            }
            for lv in self.levels
        }
        runs: dict[str, dict[str, Any]] = {}
        slopes: dict[str, float] = {}
        for label in cfg.controllers:
            means = [float(np.nanmean(table[lv][label])) for lv in self.levels]
            runs[label] = {
                "euclidean_error_mean_m_per_level": dict(zip(self.levels, means, strict=True)),
                "euclidean_error_mean_m": float(np.nanmean(means)),
                "per_repeat": {lv: table[lv][label] for lv in self.levels},
                "failed_runs": int(sum(np.isnan(table[lv][label]).sum() for lv in self.levels)),
                "exit_status": "ok"
                if all(np.isfinite(table[lv][label]).all() for lv in self.levels)
                else "failures",
            }
            slopes[label] = float(np.polyfit(np.arange(len(means)), means, 1)[0])
            runs[label]["error_slope_m_per_level"] = slopes[label]
            raised = [e for lv in self.levels for e in raw["error"][lv][label] if e]
            if raised:  # a controller that raised: the first message, and how often
                runs[label]["error"] = f"{raised[0]} (in {len(raised)} flights)"
        fig = plots.boxplot(
            table, ylabel="mean Euclidean error [m]", xlabel="level", title=self.description
        )
        rows = [
            ThesisRow(
                f"error growth per level, {lab} [cm/level]",
                "NMPC grows, NMPC-NMHE far less",
                f"{100 * s:.2f}",
            )
            for lab, s in slopes.items()
        ]
        return ExperimentResult(
            runs=runs,
            figures={"levels_boxplot": fig},
            extra={"slopes_m_per_level": slopes},
            thesis=rows,
        )


@register
class PayloadDropLevels(_LevelStudy):
    """``nmhe/payload-drop-levels``."""

    name = "nmhe/payload-drop-levels"
    description = "Four payload-drop levels x repeats, NMPC vs NMPC-NMHE (thesis Fig. 3.8i)."
    kind = "payload"
    levels = ("86 g", "200 g", "314 g", "457 g")


@register
class WindLevels(_LevelStudy):
    """``nmhe/wind-levels``."""

    name = "nmhe/wind-levels"
    description = "Three fan levels x repeats, hover with sinusoidal z, NMPC vs NMPC-NMHE (thesis Fig. 3.11e)."
    kind = "wind"
    levels = ("level 1", "level 2", "level 3")
