"""SL-FLC aerial experiments of thesis §4.5.3 (3D-printed tricopter, 100 Hz SL-FLC, P-PID low level).

Run labels ``flc`` and ``sl-flc`` by default (any label of :mod:`aerolearn.experiments.flight`
is allowed, so SL-FLC and NMPC-NMHE can be compared on the same seeded scenario):

* ``slflc/mass-variation`` — figure-8 with payload drops (case I, Fig. 4.5);
* ``slflc/ground-effect`` — two-height circle 0.8 m <-> 0.125 m (case II, Fig. 4.7);
* ``slflc/wind-hover`` — hover with sinusoidal z in the fans' wind (case III, Fig. 4.8);
* ``slflc/mass-levels`` — one drop of four sizes x repeats (Fig. 4.6);
* ``slflc/wind-levels`` — three fan speed levels x repeats (Fig. 4.9).

``d_hat(0)`` of the aerial loops defaults to the simulated vehicle's hover trim
(:func:`flc_trim_disturbance`), the counterpart of the thesis's values that made the real FLC hover
offset-free.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, cast

import numpy as np
from matplotlib.figure import Figure

from aerolearn.config import require
from aerolearn.control.flc import (
    DeadZone,
    FlcMode,
)
from aerolearn.control.flc_aerial import AerialFlcConfig, ThesisCase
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
    fly,
    fly_labels,
    improvement,
    section_errors,
)
from aerolearn.experiments.sensitivity import Assumption, sensitivity
from aerolearn.experiments.sensitivity import notes as sensitivity_notes
from aerolearn.experiments.studies import LEVEL_STUDY_POLICY, StudyGroup, level_study
from aerolearn.log import Log
from aerolearn.models import GRAVITY
from aerolearn.parallel import derive_seed
from aerolearn.recipes import FlcOptions, LabelSettings
from aerolearn.references import FigureEight, Hover, Reference, SinusoidalHover, TwoHeightCircle
from aerolearn.scenarios import Scenario, start_ramp_s
from aerolearn.sim.disturbances import (
    FanGust,
    GroundEffect,
    PayloadDrop,
    WindLevel,
    ground_effect_ratio,
    thesis_fans,
)
from aerolearn.sim.runner import initial_state

# ================================================================================================
# Aerial experiments of §4.5.3 (3D-printed tricopter, 100 Hz SL-FLC, P-PID low level)
# ================================================================================================


class InitialDisturbance(enum.Enum):
    """How ``d_hat(0)`` (FLC: the fixed offset) of the aerial loops is chosen."""

    #: the simulator's hover trim, learned by a calibration hover flight of SL-FLC without
    #: disturbances (the analogue of the thesis's values, which made the real FLC hover offset-free)
    TRIM = "trim"
    #: the thesis's ``(0.15, -0.02, -0.3)`` m/s^2 (the real tricopter's trim)
    THESIS = "thesis"
    #: zeros
    ZERO = "zero"


@dataclass(frozen=True)
class AerialBaseConfig:
    """Settings every SL-FLC aerial experiment shares.

    Attributes
    ----------
    flight : vehicle, sensors, plant (:class:`~aerolearn.experiments.flight.FlightConfig`)
    controllers : run labels flown on the identical scenario and seed
    initial_disturbance : choice of ``d_hat(0)`` (see :class:`InitialDisturbance`)
    trim_seconds : length of the calibration hover for ``TRIM``, s (see :func:`flc_trim_disturbance`)
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("flc", "sl-flc")
    initial_disturbance: InitialDisturbance = InitialDisturbance.TRIM
    trim_seconds: float = 15.0

    def __post_init__(self) -> None:
        check_labels(self.controllers)
        require(
            self.trim_seconds >= 4.0, "trim_seconds", f"must be >= 4 s, got {self.trim_seconds}"
        )


@functools.lru_cache(maxsize=16)
def flc_trim_disturbance(flight: FlightConfig, seconds: float = 15.0) -> tuple[float, float, float]:
    """The disturbance (m/s^2) an FLC must cancel to hover offset-free on ``flight``'s vehicle.

    A noise-free SL-FLC hover at (0, 0, 1.5) m without disturbances, dead-zone or gain learning and
    with ``alpha_d = 2`` learns it (the tricopter's tilted tail rotor, for one, pushes sideways);
    the mean ``d_hat`` over the last quarter of the flight is returned.
    """
    quiet = replace(flight, noise_std=(0.0,) * 12, dropout=0.0)
    base = AerialFlcConfig(mode=FlcMode.SL_FLC, mass=flight.load_vehicle().mass)
    axes = {
        a: replace(getattr(base, a), alpha=(0.0, 0.0), alpha_d=2.0, d_hat0=0.0)
        for a in ("x", "y", "z")
    }
    cfg = replace(base, dead_zone=DeadZone(), **axes)
    ref = Hover(point=(0.0, 0.0, 1.5), duration=seconds)
    log = fly(
        "sl-flc",
        quiet,
        ref,
        seconds,
        (),
        seed=0,
        x0=initial_state((0.0, 0.0, 1.5)),
        settings=LabelSettings(flc=FlcOptions(config=cfg)),
    )
    tail = log.t >= 0.75 * seconds
    d_u, d_v, d_w = (float(np.mean(log.ctrl[k][tail])) for k in ("d_hat_u", "d_hat_v", "d_hat_w"))
    return d_u, d_v, d_w


def _d_hat0(cfg: AerialBaseConfig) -> tuple[float, float, float]:
    if cfg.initial_disturbance is InitialDisturbance.TRIM:
        return flc_trim_disturbance(cfg.flight, cfg.trim_seconds)
    if cfg.initial_disturbance is InitialDisturbance.THESIS:
        return (0.15, -0.02, -0.3)
    return (0.0, 0.0, 0.0)


def _options(label: str, case: ThesisCase, d0: tuple[float, float, float]) -> LabelSettings:
    if label in ("flc", "sl-flc"):
        return LabelSettings(flc=FlcOptions(case=case, d_hat0=d0))
    return LabelSettings()


def _improvement(runs: dict[str, dict[str, Any]], key: str) -> tuple[float, float] | None:
    """``(FLC - SL-FLC, 100 (FLC - SL-FLC)/FLC)`` of metric ``key`` if both ran."""
    return improvement(runs, key, "flc", "sl-flc")


def _value(runs: dict[str, dict[str, Any]], label: str, key: str) -> float:
    """Metric ``key`` of ``label`` (m), NaN where the label did not fly or raised."""
    v = runs.get(label, {}).get(key)
    return math.nan if v is None else float(v)


def _comparison_rows(
    runs: dict[str, dict[str, Any]], thesis: dict[str, tuple[float, float]]
) -> list[ThesisRow]:
    """Rows ``metric (FLC / SL-FLC)`` with the thesis's values (m) and the improvement."""
    rows = []
    for key, (t_flc, t_sl) in thesis.items():
        ours = " / ".join(
            f"{lab} {float(runs[lab][key]):.4f}"
            for lab in ("flc", "sl-flc")
            if runs.get(lab, {}).get(key) is not None  # absent, or raised (flight.error_run)
        )
        imp = _improvement(runs, key)
        if imp is not None:
            ours += f" (improvement {100 * imp[0]:.2f} cm, {imp[1]:.1f} %)"
        t_imp = metrics.improvement_pct(t_flc, t_sl)
        rows.append(
            ThesisRow(
                f"{key} [m] FLC / SL-FLC",
                f"{t_flc:.4f} / {t_sl:.4f} ({100 * (t_flc - t_sl):.2f} cm, {t_imp:.2f} %)",
                ours,
            )
        )
    return rows


def _adaptation_figure(log: Log, title: str, marks: Sequence[float] = ()) -> Figure:
    """Figs. 4.5g-i: SL-FLC position gains, velocity gains and disturbance estimates."""
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    groups = (
        (("k_x", "k_y", "k_z"), "position gains [1/s^2]"),
        (("k_u", "k_v", "k_w"), "velocity gains [1/s]"),
        (("d_hat_u", "d_hat_v", "d_hat_w"), r"$\hat d$ [m/s$^2$]"),
    )
    for ax, (keys, ylabel) in zip(axes, groups, strict=True):
        for k in keys:
            ax.plot(log.t, log.ctrl[k], lw=1.1, label=k)
        for m in marks:
            ax.axvline(m, color="m", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _zerror_figure(
    logs: dict[str, Log], title: str, marks: Sequence[float] = (), spans: Sequence[tuple] = ()
) -> Figure:
    """Euclidean and |z| error of each run (Figs. 4.5c, 4.7c, 4.8c)."""
    fig = Figure(figsize=(11, 5), layout="constrained")
    ax_e, ax_z = fig.subplots(2, 1, sharex=True)
    for lab, log in logs.items():
        err = log.pos - log.ref_pos
        ax_e.plot(log.t, np.linalg.norm(err, axis=1), lw=1.1, label=lab)
        ax_z.plot(log.t, np.abs(err[:, 2]), lw=1.1, label=lab)
    for ax in (ax_e, ax_z):
        for m in marks:
            ax.axvline(m, color="m", lw=0.8)
        for t0, t1 in spans:
            ax.axvspan(t0, t1, color="grey", alpha=0.15)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    ax_e.set_ylabel("Euclidean error [m]")
    ax_z.set(ylabel="|z error| [m]", xlabel="t [s]")
    fig.suptitle(title)
    return fig


def _fly_all(
    name: str, cfg: AerialBaseConfig, ctx: RunContext, case: ThesisCase, scenario: Scenario
) -> tuple[dict[str, Log], dict[str, dict[str, Any]], tuple[float, float, float]]:
    """Fly every label on the identical scenario and seed; logs, standard summaries, d_hat(0)."""
    d0 = _d_hat0(cfg)
    logs, runs = fly_labels(
        name,
        scenario,
        cfg.controllers,
        derive_seed(ctx.seed, "flight"),
        lambda label: _options(label, case, d0),
        ctx.progress,
    )
    return logs, runs, d0


def _common_notes(cfg: AerialBaseConfig, d0: tuple[float, float, float]) -> list[str]:
    return [
        f"d_hat(0) ({cfg.initial_disturbance.value}) = ({d0[0]:.4f}, {d0[1]:.4f}, {d0[2]:.4f}) "
        "m/s^2 for both FLC (fixed) and SL-FLC (initial value). The thesis's (0.15, -0.02, -0.3) "
        "made the real FLC hover offset-free; 'trim' is the same choice for the simulated vehicle "
        "(the tricopter's tilted tail rotor pushes sideways).",
        "Errors are formed per world axis with the world-frame velocity (R_EB [u, v, w]) and the "
        "desired acceleration is inverted exactly for [phi, theta, F_z]; see "
        "aerolearn.control.flc_aerial. The controller's mass is the vehicle's (take-off) mass.",
    ]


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
            "calibrated by the simulator (aerolearn.sim.disturbances.FanGust). The FLC keeps an "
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
    levels : :class:`~aerolearn.sim.disturbances.WindLevel` values (1, 2, 3)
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
