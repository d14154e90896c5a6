"""SL-FLC experiments of thesis ch. 4: the second-order study (§4.4) and the aerial cases (§4.5.3).

``slflc/second-order`` controls ``x1' = x2``, ``x2' = x2^3 + u + Delta(x) + omega`` (4.1), (4.32)
with ``Delta = x1^2`` and ``omega = 5`` from ``x0 = [5, 0]`` to ``r = 0`` for 5 s. The controller
samples every 0.01 s (zero-order hold); the plant is integrated with RK4 sub-steps. Runs:

* ``ncp`` — the FLC on the plant *without* ``Delta`` and ``omega`` (the nominal control
  performance, the target of SL-FLC);
* ``flc`` — FLC (4.2)-(4.6) with ``k = k_des``; (4.6) predicts the offset ``e1 = -d/k1``;
* ``flc-i`` — FLC with integral action (4.8);
* ``sl-flc`` — the simple-learning FLC (4.10)-(4.19).

Metrics per run (plain floats): ``final_abs_e1``, ``final_e1`` (signed), ``final_abs_e2``,
``final_d_hat`` (the disturbance the controller cancels: ``d_hat`` for SL-FLC, 0 for FLC/NCP,
``-k_int int(e1)`` for FLC-I), ``overshoot`` (largest excursion of ``x1`` past the reference,
opposite to the initial error; units of x1) and ``overshoot_pct`` (of ``|e1(0)|``),
``settling_time_s`` (2 % band of ``|x1(0) - x1(T)|`` around the run's final value), ``iae``
(integral of ``|e1|``), ``max_abs_u``, ``final_k1``, ``final_k2``.

Aerial experiments (tricopter-3dp on the plant simulator, run labels ``flc`` and ``sl-flc`` by
default, any label of :mod:`aerolearn.experiments.flight` allowed):

* ``slflc/mass-variation`` — figure-8 with payload drops (case I, Fig. 4.5);
* ``slflc/ground-effect`` — two-height circle 0.8 m <-> 0.125 m (case II, Fig. 4.7);
* ``slflc/wind-hover`` — hover with sinusoidal z in the fans' wind (case III, Fig. 4.8);
* ``slflc/mass-levels`` — one drop of four sizes x repeats (Fig. 4.6);
* ``slflc/wind-levels`` — three fan speed levels x repeats (Fig. 4.9).

``d_hat(0)`` of the aerial loops defaults to the simulated vehicle's hover trim
(:func:`hover_trim`), the counterpart of the thesis's values that made the real FLC hover
offset-free.
"""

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
from aerolearn.control.flc import (
    AxisGains,
    DeadZone,
    FlcMode,
    SecondOrderFlc,
    SecondOrderFlcConfig,
    sl_stability_margin,
)
from aerolearn.control.flc_aerial import AerialFlcConfig, ThesisCase
from aerolearn.experiments import metrics, plots
from aerolearn.experiments.base import (
    Experiment,
    ExperimentResult,
    RunContext,
    ThesisRow,
    register,
)
from aerolearn.experiments.flight import FlightConfig, check_labels, fly
from aerolearn.models import GRAVITY
from aerolearn.parallel import derive_seed, pmap
from aerolearn.references import FigureEight, Hover, SinusoidalHover, TwoHeightCircle
from aerolearn.sim.disturbances import (
    FanGust,
    GroundEffect,
    PayloadDrop,
    WindLevel,
    ground_effect_ratio,
    thesis_fans,
)
from aerolearn.sim.log import Log
from aerolearn.sim.runner import initial_state

__all__ = [
    "SecondOrderConfig",
    "SecondOrderExperiment",
    "SecondOrderRun",
    "flc_offset_prediction",
    "simulate_second_order",
]

LABELS = ("ncp", "flc", "flc-i", "sl-flc")
_MODES = {"ncp": FlcMode.FLC, "flc": FlcMode.FLC, "flc-i": FlcMode.FLC_I, "sl-flc": FlcMode.SL_FLC}


@dataclass(frozen=True)
class SecondOrderConfig:
    """Configuration of ``slflc/second-order`` (defaults: thesis §4.4).

    Attributes
    ----------
    duration : run length, s
    dt : controller sample time, s
    substeps : RK4 steps of the plant per controller sample
    x0 : initial state ``[x1, x2]``
    reference : constant reference ``r1`` (``r2 = 0``)
    omega : constant external disturbance ``omega`` of (4.1b)
    gains : ``k_des`` (FLC's gains, desired dynamics), ``k0``, ``alpha``, ``alpha_d``, ``d_hat0``;
        ``k_int`` is FLC-I's integral gain (not given by the thesis; 40 is stable since
        ``k1 k2 = 250 > 40`` and shows the overshoot of Remark 17)
    dead_zone : Remark 21 thresholds (none in the simulation study)
    convergence_duration : length of the extra SL-FLC run used for the d_hat convergence time, s
    convergence_tol : relative band around the true steady disturbance (``omega``) for that time
    settling_band : relative band of the settling time
    """

    duration: float = 5.0
    dt: float = 0.01
    substeps: int = 10
    x0: tuple[float, float] = (5.0, 0.0)
    reference: float = 0.0
    omega: float = 5.0
    gains: AxisGains = field(
        default_factory=lambda: AxisGains(
            k_des=(25.0, 10.0),
            k0=(9.0, 3.0),
            alpha=(0.75, 0.75),
            alpha_d=3.0,
            d_hat0=0.0,
            k_int=40.0,
        )
    )
    dead_zone: DeadZone = field(default_factory=DeadZone)
    convergence_duration: float = 15.0
    convergence_tol: float = 0.01
    settling_band: float = 0.02


@dataclass(frozen=True)
class SecondOrderRun:
    """Time series of one run (``n + 1`` samples at the controller's sample times).

    Attributes
    ----------
    t : (n+1,) s
    x : (n+1, 2) states
    u : (n+1,) control applied from each sample on (last entry repeats the previous)
    k : (n+1, 2) gains ``[k1, k2]``
    d_hat : (n+1,) compensated disturbance (see the module docstring)
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    k: np.ndarray
    d_hat: np.ndarray


def _beta(x1: float, x2: float, v: float) -> float:
    # inverse of the nominal f = x2^3 + u (4.32): f(x, beta) = v
    return v - x2 * x2 * x2


def simulate_second_order(
    cfg: SecondOrderConfig, label: str, duration: float | None = None
) -> SecondOrderRun:
    """Fly one run of the §4.4 study.

    Parameters
    ----------
    cfg : configuration
    label : ``"ncp"``, ``"flc"``, ``"flc-i"`` or ``"sl-flc"``
    duration : s (default ``cfg.duration``)
    """
    require(label in _MODES, "label", f"must be one of {', '.join(LABELS)}, got {label!r}")
    T = cfg.duration if duration is None else duration
    require(cfg.dt > 0 and T > 0, "duration/dt", f"must be > 0, got {T}, {cfg.dt}")
    require(cfg.substeps >= 1, "substeps", f"must be >= 1, got {cfg.substeps}")
    ctl = SecondOrderFlc(
        SecondOrderFlcConfig(
            mode=_MODES[label], gains=cfg.gains, dt=cfg.dt, dead_zone=cfg.dead_zone
        ),
        beta=_beta,
    )
    uncertain = label != "ncp"
    omega = float(cfg.omega) if uncertain else 0.0
    n = round(T / cfg.dt)
    h = cfg.dt / cfg.substeps
    x1, x2 = float(cfg.x0[0]), float(cfg.x0[1])
    r1 = float(cfg.reference)
    xs = np.empty((n + 1, 2))
    us = np.empty(n + 1)
    ks = np.empty((n + 1, 2))
    ds = np.empty(n + 1)

    def acc(a: float, b: float, u: float) -> float:
        return b * b * b + u + ((a * a + omega) if uncertain else 0.0)

    for i in range(n + 1):
        xs[i] = (x1, x2)
        if i == n:
            us[i] = us[i - 1] if n else 0.0
            ks[i] = ctl.gains
            ds[i] = ctl.compensated_disturbance
            break
        u = ctl.step(x1, x2, r1, 0.0, 0.0)
        us[i] = u
        ks[i] = ctl.gains
        ds[i] = ctl.compensated_disturbance
        for _ in range(cfg.substeps):  # RK4 with zero-order-hold u
            a1, b1 = x2, acc(x1, x2, u)
            a2, b2 = x2 + h / 2 * b1, acc(x1 + h / 2 * a1, x2 + h / 2 * b1, u)
            a3, b3 = x2 + h / 2 * b2, acc(x1 + h / 2 * a2, x2 + h / 2 * b2, u)
            a4, b4 = x2 + h * b3, acc(x1 + h * a3, x2 + h * b3, u)
            x1 += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            x2 += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        if not (math.isfinite(x1) and math.isfinite(x2)):
            xs[i + 1 :] = np.nan
            us[i + 1 :], ks[i + 1 :], ds[i + 1 :] = np.nan, np.nan, np.nan
            break
    t = cfg.dt * np.arange(n + 1)
    return SecondOrderRun(t=t, x=xs, u=us, k=ks, d_hat=ds)


def flc_offset_prediction(k1: float, omega: float) -> tuple[float, float]:
    """Steady FLC error predicted by (4.6) with ``d = Delta + omega``, ``Delta = x1^2``, ``r = 0``.

    Returns
    -------
    ``(linear, fixed_point)``: ``-omega/k1`` (the steady ``d`` taken as ``omega``, the thesis's
    "d(t) = 5 after the states converge"), and the exact steady state ``e1 = -x1`` of
    ``k1 x1 = x1^2 + omega``, i.e. ``x1 = (k1 - sqrt(k1^2 - 4 omega))/2``.
    """
    disc = k1 * k1 - 4.0 * omega
    fixed = -(k1 - math.sqrt(disc)) / 2.0 if disc >= 0 else math.nan
    return -omega / k1, fixed


def _settling_time(t: np.ndarray, y: np.ndarray, band: float) -> float:
    final = y[-1]
    tol = band * max(abs(y[0] - final), 1e-12)
    out = np.nonzero(np.abs(y - final) > tol)[0]
    if len(out) == 0:
        return 0.0
    return float(t[min(out[-1] + 1, len(t) - 1)])


def _metrics(run: SecondOrderRun, cfg: SecondOrderConfig) -> dict[str, float]:
    e1 = cfg.reference - run.x[:, 0]
    e2 = -run.x[:, 1]
    s0 = math.copysign(1.0, e1[0]) if e1[0] != 0 else 1.0
    over = float(max(0.0, np.max(-s0 * e1)))
    out = {
        "final_abs_e1": float(abs(e1[-1])),
        "final_e1": float(e1[-1]),
        "final_abs_e2": float(abs(e2[-1])),
        "final_d_hat": float(run.d_hat[-1]),
        "overshoot": over,
        "overshoot_pct": 100.0 * over / max(abs(e1[0]), 1e-12),
        "settling_time_s": _settling_time(run.t, run.x[:, 0], cfg.settling_band),
        "iae": float(np.sum(np.abs(e1[:-1])) * cfg.dt),
        "max_abs_u": float(np.max(np.abs(run.u))),
        "final_k1": float(run.k[-1, 0]),
        "final_k2": float(run.k[-1, 1]),
    }
    return {k: float(v) for k, v in out.items()}


def _convergence_time(run: SecondOrderRun, target: float, tol: float) -> tuple[float, bool]:
    """First time after which ``|d_hat - target| <= tol |target|`` holds to the end (s), and
    whether it does at all (if not, the time is the run's length)."""
    bad = np.nonzero(~(np.abs(run.d_hat - target) <= tol * abs(target)))[0]
    if len(bad) == 0:
        return 0.0, True
    if bad[-1] == len(run.t) - 1:
        return float(run.t[-1]), False
    return float(run.t[bad[-1] + 1]), True


_COLORS = {"ncp": "k", "flc": "tab:red", "flc-i": "tab:green", "sl-flc": "tab:blue"}
_STYLES = {"ncp": "--", "flc": "-", "flc-i": "-", "sl-flc": "-"}


def _figure(runs: dict[str, SecondOrderRun], cfg: SecondOrderConfig) -> Figure:
    """Fig. 4.1: states, |errors|, phase portrait, SL gains and d_hat, control inputs."""
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    ax = fig.subplots(2, 3)
    for lab, r in runs.items():
        kw = {"color": _COLORS[lab], "ls": _STYLES[lab], "label": lab, "lw": 1.3}
        ax[0, 0].plot(r.t, r.x[:, 0], **kw)
        ax[0, 1].plot(r.t, r.x[:, 1], **kw)
        ax[0, 2].semilogy(r.t, np.abs(cfg.reference - r.x[:, 0]) + 1e-12, **kw)
        ax[0, 2].semilogy(r.t, np.abs(r.x[:, 1]) + 1e-12, color=_COLORS[lab], ls=":", lw=0.9)
        ax[1, 0].plot(r.x[:, 0], r.x[:, 1], **kw)
        ax[1, 2].plot(r.t, r.u, **kw)
    sl = runs["sl-flc"]
    ax[1, 1].plot(sl.t, sl.k[:, 0], label="$k_1$")
    ax[1, 1].plot(sl.t, sl.k[:, 1], label="$k_2$")
    ax[1, 1].plot(sl.t, sl.d_hat, label=r"$\hat d$")
    ax[1, 1].axhline(cfg.omega, color="grey", ls=":", lw=1, label=f"d = {cfg.omega:g}")
    titles = [
        ("(a) $x_1$", "t [s]"),
        ("(b) $x_2$", "t [s]"),
        ("(c) $|e_1|$ (solid), $|e_2|$ (dotted)", "t [s]"),
        ("(d) phase portrait $x_1$-$x_2$", "$x_1$"),
        (r"(e) SL-FLC gains and $\hat d$", "t [s]"),
        ("(f) control input $u$", "t [s]"),
    ]
    for a, (title, xl) in zip(ax.flat, titles, strict=True):
        a.set_title(title)
        a.set_xlabel(xl)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    ax[1, 2].set_yscale("symlog", linthresh=10.0)
    ax[0, 2].set_ylim(bottom=1e-9)
    fig.suptitle("SL-FLC second-order study (thesis Fig. 4.1)")
    return fig


def _second_order_report(
    cfg: SecondOrderConfig, runs: dict[str, dict[str, float]], extra: dict[str, float]
) -> tuple[list[ThesisRow], list[str]]:
    """Thesis rows and notes of ``slflc/second-order``."""
    sl, fi = runs["sl-flc"], runs["flc-i"]
    lin = extra["flc_offset_predicted_linear"]
    fixed = extra["flc_offset_predicted_fixed_point"]
    measured = extra["flc_offset_measured"]
    t_conv, t_long = extra["d_hat_convergence_time_s"], cfg.convergence_duration
    g = cfg.gains
    thesis = [
        ThesisRow(
            "SL-FLC d_hat at steady state",
            "-> 5 (true d)",
            f"{sl['final_d_hat']:.4f} at {cfg.duration:g} s",
        ),
        ThesisRow(
            "SL-FLC d_hat within 1 % of 5",
            "reached (Fig. 4.1e)",
            f"after {t_conv:.2f} s (d_hat = {extra['d_hat_final_long_run']:.5f} at {t_long:g} s)",
        ),
        ThesisRow("SL-FLC |e1| at the end", "-> 0, matches NCP", f"{sl['final_abs_e1']:.2e}"),
        ThesisRow(
            "max |x1(SL-FLC) - x1(NCP)|",
            "small (phase portraits coincide)",
            f"{extra['max_gap_slflc_ncp_x1']:.3f}",
        ),
        ThesisRow(
            "FLC steady e1",
            f"offset (Remark 16); (4.6): -d/k1 = {lin:.4f} ({fixed:.4f} with Delta = x1^2)",
            f"{measured:.4f}",
        ),
        ThesisRow(
            "FLC-I steady |e1|, overshoot, settling",
            "-> 0, with overshoot and large settling time (Remark 17)",
            f"{fi['final_abs_e1']:.2e}, {fi['overshoot_pct']:.1f} % "
            f"(SL-FLC {sl['overshoot_pct']:.1f} %), {fi['settling_time_s']:.2f} s "
            f"(SL-FLC {sl['settling_time_s']:.2f} s)",
        ),
        ThesisRow(
            "SL-FLC gains at the end",
            "converge to constants",
            f"k1 = {sl['final_k1']:.3f}, k2 = {sl['final_k2']:.3f} (k(0) = {g.k0})",
        ),
    ]
    notes = [
        f"The controller samples every {cfg.dt:g} s with zero-order hold; the plant is integrated "
        f"with {cfg.substeps} RK4 sub-steps per sample. The acceleration error e2' of the update "
        "laws is the backward difference of e2.",
        f"FLC-I's integral gain is not given by the thesis; k_int = {g.k_int:g} is used "
        f"(stable: k1 k2 = {g.k_des[0] * g.k_des[1]:g} > k_int).",
        "The FLC offset of (4.6) is -d/k1 with d = Delta + omega at the steady state: "
        f"-omega/k1 = {lin:.4f} ignores Delta = x1^2; the fixed point of k1 x1 = x1^2 + omega "
        f"gives {fixed:.5f}; the measured offset is {measured:.5f}.",
        f"Stability condition (4.29) for k(0) = {g.k0}: margin "
        f"{extra['stability_margin_4_29']:.3g} > 0.",
        "final_d_hat is the disturbance the controller cancels: d_hat for SL-FLC, 0 for NCP and "
        "FLC, -k_int * int(e1) for FLC-I.",
    ]
    return thesis, notes


@register
class SecondOrderExperiment(Experiment):
    """``slflc/second-order``: NCP, FLC, FLC-I and SL-FLC on (4.32) (thesis §4.4, Fig. 4.1)."""

    name = "slflc/second-order"
    description = (
        "SL-FLC vs FLC vs FLC-I on the uncertain second-order system (thesis §4.4, Fig. 4.1)"
    )
    config_cls = SecondOrderConfig

    def run(self, cfg: SecondOrderConfig, ctx: RunContext) -> ExperimentResult:
        """Fly the four runs and the long SL-FLC run; compute metrics, figure and thesis rows."""
        series = {lab: simulate_second_order(cfg, lab) for lab in LABELS}
        runs = {lab: _metrics(r, cfg) for lab, r in series.items()}
        long_run = simulate_second_order(cfg, "sl-flc", cfg.convergence_duration)
        t_conv, converged = _convergence_time(long_run, cfg.omega, cfg.convergence_tol)
        gap = np.abs(series["sl-flc"].x - series["ncp"].x)
        k1 = cfg.gains.k_des[0]
        lin, fixed = flc_offset_prediction(k1, cfg.omega)
        measured = runs["flc"]["final_e1"]
        margin = sl_stability_margin(cfg.gains.k0, cfg.gains.k_des, cfg.gains.alpha_d)
        extra = {
            "d_hat_convergence_time_s": t_conv,
            "d_hat_converged": float(converged),
            "d_hat_convergence_run_s": float(cfg.convergence_duration),
            "d_hat_final_long_run": float(long_run.d_hat[-1]),
            "max_gap_slflc_ncp_x1": float(np.nanmax(gap[:, 0])),
            "max_gap_slflc_ncp_x2": float(np.nanmax(gap[:, 1])),
            "flc_offset_predicted_linear": lin,
            "flc_offset_predicted_fixed_point": fixed,
            "flc_offset_measured": measured,
            "flc_offset_rel_error_vs_fixed_point": abs(measured - fixed) / abs(fixed),
            "flc_offset_rel_error_vs_linear": abs(measured - lin) / abs(lin),
            "stability_margin_4_29": margin,
        }
        thesis, notes = _second_order_report(cfg, runs, extra)
        return ExperimentResult(
            runs=runs,
            logs={},
            figures={"fig4-1": _figure(series, cfg)},
            extra=extra,
            thesis=thesis,
            notes=notes,
        )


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


def _aerial_labels() -> tuple[str, ...]:
    from aerolearn.experiments.flight import KNOWN_LABELS

    return KNOWN_LABELS


@dataclass(frozen=True)
class AerialBaseConfig:
    """Settings every SL-FLC aerial experiment shares.

    Attributes
    ----------
    flight : vehicle, sensors, plant (:class:`~aerolearn.experiments.flight.FlightConfig`)
    controllers : run labels flown on the identical scenario and seed
    initial_disturbance : choice of ``d_hat(0)`` (see :class:`InitialDisturbance`)
    trim_seconds : length of the calibration hover for ``TRIM``, s (see :func:`hover_trim`)
    """

    flight: FlightConfig = field(default_factory=FlightConfig)
    controllers: tuple[str, ...] = ("flc", "sl-flc")
    initial_disturbance: InitialDisturbance = InitialDisturbance.TRIM
    trim_seconds: float = 15.0

    def __post_init__(self) -> None:
        check_labels(self.controllers, _aerial_labels())
        require(
            self.trim_seconds >= 4.0, "trim_seconds", f"must be >= 4 s, got {self.trim_seconds}"
        )


@functools.lru_cache(maxsize=16)
def hover_trim(flight: FlightConfig, seconds: float = 15.0) -> tuple[float, float, float]:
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
        options={"config": cfg},
    )
    tail = log.t >= 0.75 * seconds
    return tuple(float(np.mean(log.ctrl[k][tail])) for k in ("d_hat_u", "d_hat_v", "d_hat_w"))


def _d_hat0(cfg: AerialBaseConfig) -> tuple[float, float, float]:
    if cfg.initial_disturbance is InitialDisturbance.TRIM:
        return hover_trim(cfg.flight, cfg.trim_seconds)
    if cfg.initial_disturbance is InitialDisturbance.THESIS:
        return (0.15, -0.02, -0.3)
    return (0.0, 0.0, 0.0)


def _options(label: str, case: ThesisCase, d0: tuple[float, float, float]) -> dict[str, Any]:
    if label in ("flc", "sl-flc"):
        return {"case": case.value, "d_hat0": d0}
    return {}


@dataclass(frozen=True)
class _Job:
    """One flight of a statistics study (picklable, for :func:`aerolearn.parallel.pmap`)."""

    experiment: str
    label: str
    flight: FlightConfig
    reference: Any
    duration: float
    disturbances: tuple[Any, ...]
    seed: int
    x0: tuple[float, ...]
    options: tuple[tuple[str, Any], ...]
    steady_from: float


def _fly_job(job: _Job) -> dict[str, Any]:
    log = fly(
        job.label,
        job.flight,
        job.reference,
        job.duration,
        job.disturbances,
        job.seed,
        x0=np.asarray(job.x0),
        options=dict(job.options),
        meta={"experiment": job.experiment},
    )
    return {
        "euclidean_error_mean_m": metrics.euclidean_error_mean_m(log),
        "euclidean_error_steady_m": metrics.euclidean_error_mean_m(
            log, (job.steady_from, job.duration + 1.0)
        ),
        "z_error_mean_m": metrics.z_error_mean_m(log),
        "exit_status": str(log.meta["exit_status"]),
    }


def _improvement(runs: dict[str, dict[str, Any]], key: str) -> tuple[float, float] | None:
    """``(FLC - SL-FLC, 100 (FLC - SL-FLC)/FLC)`` of metric ``key`` if both ran."""
    if "flc" not in runs or "sl-flc" not in runs:
        return None
    a, b = float(runs["flc"][key]), float(runs["sl-flc"][key])
    return a - b, (100.0 * (a - b) / a if a else math.nan)


def _comparison_rows(
    runs: dict[str, dict[str, Any]], thesis: dict[str, tuple[float, float]]
) -> list[ThesisRow]:
    """Rows ``metric (FLC / SL-FLC)`` with the thesis's values (m) and the improvement."""
    rows = []
    for key, (t_flc, t_sl) in thesis.items():
        ours = " / ".join(
            f"{lab} {float(runs[lab][key]):.4f}" for lab in ("flc", "sl-flc") if lab in runs
        )
        imp = _improvement(runs, key)
        if imp is not None:
            ours += f" (improvement {100 * imp[0]:.2f} cm, {imp[1]:.1f} %)"
        t_imp = 100.0 * (t_flc - t_sl) / t_flc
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
    name: str,
    cfg: AerialBaseConfig,
    ctx: RunContext,
    case: ThesisCase,
    reference: Any,
    duration: float,
    disturbances: tuple[Any, ...],
    x0: Sequence[float],
) -> tuple[dict[str, Log], dict[str, dict[str, Any]], tuple[float, float, float]]:
    """Fly every label on the identical scenario and seed; logs, standard summaries, d_hat(0)."""
    d0 = _d_hat0(cfg)
    seed = derive_seed(ctx.seed, "flight")
    logs: dict[str, Log] = {}
    runs: dict[str, dict[str, Any]] = {}
    for label in cfg.controllers:
        log = fly(
            label,
            cfg.flight,
            reference,
            duration,
            disturbances,
            seed,
            x0=initial_state(x0),
            options=_options(label, case, d0),
            meta={"experiment": name},
            progress=ctx.progress,
        )
        logs[label] = log
        runs[label] = metrics.summary(log, reference=reference)
        runs[label]["z_error_max_m"] = float(np.max(np.abs(log.pos[:, 2] - log.ref_pos[:, 2])))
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

    def quick_config(self, cfg: MassVariationConfig) -> MassVariationConfig:
        """Three 8-s laps with two drops."""
        return replace(cfg, period=8.0, laps=3, drops=cfg.drops[:2])

    def run(self, cfg: MassVariationConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case I."""
        ref = FigureEight(
            length=cfg.length, width=cfg.width, z=cfg.z, period=cfg.period, laps=float(cfg.laps)
        )
        times = tuple(cfg.period * (i + 1) for i in range(len(cfg.drops)))
        dist = (PayloadDrop(times=times, drops=cfg.drops),)
        x0 = (0.0, 0.0, cfg.z)
        logs, runs, d0 = _fly_all(
            self.name, cfg, ctx, ThesisCase.MASS_VARIATION, ref, ref.duration, dist, x0
        )
        thesis = _comparison_rows(
            runs, {"euclidean_error_mean_m": (0.1573, 0.0923), "z_error_mean_m": (0.1103, 0.0220)}
        )
        figures = {"z_error": _zerror_figure(logs, "Case I: mass variation", marks=times)}
        if "sl-flc" in logs:
            figures["adaptation"] = _adaptation_figure(logs["sl-flc"], "SL-FLC adaptation", times)
        mass_left = logs[cfg.controllers[0]].truth_of("m")[-1]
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
    """

    radius: float = 1.0
    speed: float = 0.5
    z_high: float = 0.8
    z_low: float = 0.125
    n_low: int = 2
    transition: float = 2.0


@register
class GroundEffectExperiment(Experiment):
    """``slflc/ground-effect``: FLC vs SL-FLC close to the ground (thesis Fig. 4.7)."""

    name = "slflc/ground-effect"
    description = (
        "FLC vs SL-FLC on a two-height circle (0.8 m <-> 0.125 m) in ground effect (thesis "
        "§4.5.3 case II, Fig. 4.7)"
    )
    config_cls = GroundEffectConfig

    def quick_config(self, cfg: GroundEffectConfig) -> GroundEffectConfig:
        """One low section at 1 m/s."""
        return replace(cfg, speed=1.0, n_low=1, transition=1.5)

    def run(self, cfg: GroundEffectConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case II (also inside the low sections)."""
        ref = TwoHeightCircle(
            radius=cfg.radius,
            speed=cfg.speed,
            center=(-cfg.radius, 0.0),
            z_high=cfg.z_high,
            z_low=cfg.z_low,
            n_low=cfg.n_low,
            transition=cfg.transition,
        )
        x0 = (0.0, 0.0, cfg.z_high)
        logs, runs, d0 = _fly_all(
            self.name, cfg, ctx, ThesisCase.GROUND_EFFECT, ref, ref.duration, (GroundEffect(),), x0
        )
        low = ref.low_sections()
        for lab, log in logs.items():
            inside = np.zeros(len(log.t), dtype=bool)
            for t0, t1 in low:
                inside |= (log.t >= t0) & (log.t < t1)
            ez = np.abs(log.pos[inside, 2] - log.ref_pos[inside, 2])
            runs[lab]["z_error_max_low_m"] = float(np.max(ez)) if ez.size else math.nan
            runs[lab]["z_error_mean_low_m"] = float(np.mean(ez)) if ez.size else math.nan
        thesis = _comparison_rows(
            runs, {"euclidean_error_mean_m": (0.0803, 0.0783), "z_error_mean_m": (0.0369, 0.0213)}
        )
        ours = " / ".join(
            f"{lab} {100 * runs[lab]['z_error_max_low_m']:.2f} cm"
            for lab in ("flc", "sl-flc")
            if lab in runs
        )
        thesis.append(
            ThesisRow("max |z error| in ground effect", "FLC ~7 cm / SL-FLC < 2.5 cm", ours)
        )
        imp = _improvement(runs, "z_error_mean_m")
        if imp is not None:
            thesis.append(ThesisRow("z tracking improvement", "42.27 %", f"{imp[1]:.2f} %"))
        radius = cfg.flight.load_vehicle().rotor_radius
        extra = {
            "low_sections_s": [list(s) for s in low],
            "thrust_ratio_z_0.15": float(ground_effect_ratio(0.15, radius)),
            f"thrust_ratio_z_{cfg.z_low:g}": float(ground_effect_ratio(cfg.z_low, radius)),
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
            f"Ground effect: Cheeseman-Bennett with rotor radius {radius} m; thrust ratio "
            f"{extra['thrust_ratio_z_0.15']:.4f} at z = 0.15 m. The thesis flew 1.410 kg (foam "
            "removed); the simulated vehicle keeps its mass.",
        ]
        return ExperimentResult(runs, logs, figures, extra, thesis, notes)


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
    """

    point: tuple[float, float, float] = (0.0, 0.0, 1.3)
    amplitude: float = 0.5
    period: float = 10.0
    duration: float = 30.0
    fan_distance: float = 2.2
    speed_range: tuple[float, float] = (4.2, 4.8)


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

    def quick_config(self, cfg: WindHoverConfig) -> WindHoverConfig:
        """10 s instead of 30 s."""
        return replace(cfg, duration=10.0)

    def run(self, cfg: WindHoverConfig, ctx: RunContext) -> ExperimentResult:
        """Fly each label, then compare with §4.5.3 case III."""
        ref = _wind_reference(cfg)
        logs, runs, d0 = _fly_all(
            self.name,
            cfg,
            ctx,
            ThesisCase.WIND_GUST,
            ref,
            ref.duration,
            (_fan_gust(cfg),),
            cfg.point,
        )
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
        f0 = logs[cfg.controllers[0]]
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
        return ExperimentResult(runs, logs, figures, extra, thesis, notes)


def _level_study(
    name: str,
    cfg: AerialBaseConfig,
    ctx: RunContext,
    groups: list[tuple[str, Any, float, tuple[Any, ...], float]],
    repeats: int,
    case: ThesisCase,
    x0: Sequence[float],
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """Fly ``repeats`` seeded flights per group and label in parallel.

    ``groups`` are ``(group name, reference, duration, disturbances of repeat j (callable j ->
    tuple), steady_from)``. Returns ``runs`` (``"label@group"`` -> aggregated metrics), the raw
    per-repeat values ``{metric: {group: {label: [...]}}}`` and the exit statuses in the same
    layout.
    """
    d0 = _d_hat0(cfg)
    jobs = []
    keys = []
    for i, (gname, ref, duration, dist_of, steady_from) in enumerate(groups):
        for j in range(repeats):
            seed = derive_seed(ctx.seed, "level", i, "repeat", j)
            for label in cfg.controllers:
                jobs.append(
                    _Job(
                        name,
                        label,
                        cfg.flight,
                        ref,
                        duration,
                        dist_of(seed),
                        seed,
                        tuple(initial_state(x0)),
                        tuple(_options(label, case, d0).items()),
                        steady_from,
                    )
                )
                keys.append((gname, label))
    results = pmap(
        _fly_job, jobs, workers=ctx.workers, address=ctx.address, desc=name, progress=ctx.progress
    )
    raw: dict[str, dict[str, dict[str, list[Any]]]] = {}
    for (gname, label), res in zip(keys, results, strict=True):
        for k, v in res.items():
            raw.setdefault(k, {}).setdefault(gname, {}).setdefault(label, []).append(v)
    runs: dict[str, dict[str, Any]] = {}
    for gname, *_ in groups:
        for label in cfg.controllers:
            per = [{k: raw[k][gname][label][j] for k in raw} for j in range(repeats)]
            runs[f"{label}@{gname}"] = metrics.aggregate(per)
    statuses = raw.pop("exit_status")
    return runs, raw, statuses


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
    """

    levels: tuple[int, ...] = (1, 2, 3)
    repeats: int = 10

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.repeats >= 1, "repeats", f"must be >= 1, got {self.repeats}")
        for lv in self.levels:
            require(lv in (1, 2, 3), "levels", f"levels are 1, 2, 3; got {lv!r}")


@register
class WindLevelsExperiment(Experiment):
    """``slflc/wind-levels``: statistics over three fan speed levels x repeats (Fig. 4.9)."""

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
            "Fan speed levels of SPEC §2 (2.4-3.0, 3.3-3.7, 3.8-4.2 m/s at the hover point); the "
            "thesis's ch. 4 levels are not given. Each repeat draws its own fan speeds and "
            "turbulence from its seed.",
        ]
        extra = {"values": raw, "exit_status": statuses, "d_hat0": list(d0)}
        return ExperimentResult(runs, {}, figures, extra, thesis, notes)
