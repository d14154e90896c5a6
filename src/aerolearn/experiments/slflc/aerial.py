"""Pieces shared by the SL-FLC aerial experiments of thesis §4.5.3 (3D-printed tricopter, 100 Hz
SL-FLC, P-PID low level): the common config, ``d_hat(0)`` from the hover trim, the thesis rows
and figures."""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from aerolearn.config import require
from aerolearn.control.flc import DeadZone, FlcMode
from aerolearn.control.flc_aerial import AerialFlcConfig, ThesisCase
from aerolearn.experiments import metrics
from aerolearn.experiments.base import RunContext, ThesisRow
from aerolearn.experiments.flight import FlightConfig, check_labels, fly, fly_labels, improvement
from aerolearn.log import Log
from aerolearn.parallel import derive_seed
from aerolearn.recipes import FlcOptions, LabelSettings
from aerolearn.references import Hover
from aerolearn.scenarios import Scenario
from aerolearn.sim.runner import initial_state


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
