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

The aerial experiments of §4.5.3 are the other modules of :mod:`aerolearn.experiments.slflc`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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
from aerolearn.experiments.base import Experiment, ExperimentResult, RunContext, ThesisRow, register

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
