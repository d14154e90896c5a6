"""A GP-NMPC prior from a flight log: disturbance data and hyperparameters learned offline.

The GP-NMPC (:mod:`aerolearn.control.gp_nmpc`, thesis §5.4) learns a world disturbance force
online: per control interval the target is ``xi = m (v_{k+1} - f_d(x_k, u_k)_v) / dt`` (N), the
measured velocity minus the nominal model's prediction from the commands (the one CasADi model,
:func:`aerolearn.models.translational_ode`), and its sub-GP1 (§5.4.1) waits ``long_s`` seconds
for data before it fits the hyperparameters by evidence maximization (5.9). :func:`learn_gp_prior`
does that step on a *logged* flight instead:

1. the log (simulator, or PX4 ULog / CSV / Parquet via :mod:`aerolearn.io`) becomes gap-free
   segments at the controller's rate with ``[phi, theta, psi, F_z]`` commands in N
   (:func:`aerolearn.io.learning.learning_segments`; a normalized thrust is scaled with
   :class:`~aerolearn.io.learning.ThrustModel`);
2. the targets ``xi`` are formed per interval exactly as the controller forms them
   (:func:`aerolearn.learning.prior.residual_force`), and the mixture's inputs (the lagged
   targets and their differences, :meth:`aerolearn.learning.mixture.DisturbanceMixture.features`);
3. sub-GP1's data (as many samples as ``long_s`` seconds at ``long_stride`` would give, evenly
   spaced over the whole log) and the per-axis hyperparameters (:func:`fit_hyperparameters`).

The result, a :class:`GpPrior`, is saved as ``.npz`` and loaded by the GP-NMPC
(``GpNmpcConfig.prior``, recipe option ``gp.prior``): its mixture is *ready from the first
sample* with the logged long-term data and hyperparameters, the sliding window filling with the new
flight's data as usual. ``aerolearn learn-gp LOG`` is the command-line path.

A recorded flight has no force sensor: ``xi`` holds everything the nominal model misses (wind,
drag, a thrust-scale error, a mass error: a wrong ``T_h`` or mass shows as a vertical force).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.errors import LogFormatError
from aerolearn.io.learning import ThrustModel, learning_segments
from aerolearn.learning.gp import MixtureConfig, fit_hyperparameters
from aerolearn.learning.mixture import DisturbanceMixture
from aerolearn.learning.prior import GpPrior, residual_force
from aerolearn.log import Log
from aerolearn.models import rk4, to_translational, translational_ode
from aerolearn.models.layout import ATT

AXES = ("x", "y", "z")


@dataclass
class DisturbanceData:
    """Per-interval GP targets of a log.

    Attributes
    ----------
    t : (n,) end time of each interval, s
    xi : (n, 3) world residual force of each interval, N
    segment : (n,) index of the log segment each interval belongs to
    rate_hz : sample rate, Hz
    notes : how the data was made
    """

    t: np.ndarray
    xi: np.ndarray
    segment: np.ndarray
    rate_hz: float
    notes: list[str] = field(default_factory=list)


def disturbance_targets(
    log: Log,
    mass_kg: float,
    rate_hz: float = 50.0,
    thrust: Any = None,
    use_meas: bool = True,
    airborne: bool | None = None,
) -> DisturbanceData:
    """The GP-NMPC's targets ``xi`` (N) over a log (module docstring, step 2).

    Parameters
    ----------
    log : any aerolearn log with attitude-thrust commands
    mass_kg : the model mass of the nominal model, kg (the GP-NMPC's ``nmpc.mass``)
    rate_hz : sample rate, Hz (the GP-NMPC's control rate: its mixture's features are per sample)
    thrust : :class:`~aerolearn.io.learning.ThrustModel` for normalized thrust (default: the
        vehicle of ``mass_kg`` with the log's hover thrust)
    use_meas : the measured state (what the controller sees) rather than the true state
    airborne : keep only the airborne part (None: when the log has a land detector column)
    """
    require(mass_kg > 0, "mass_kg", "must be positive (kg)")
    thrust = thrust or ThrustModel(mass_kg=mass_kg)
    data = learning_segments(log, rate_hz, thrust, airborne=airborne, use_meas=use_meas)
    dt = 1.0 / rate_hz
    step = rk4(translational_ode(), dt, 2)
    ts, xs, segs = [], [], []
    for i, seg in enumerate(data.segments):
        x6 = np.array([to_translational(s) for s in seg.state])
        att = seg.state[:, ATT]
        for k in range(len(seg.t) - 1):
            xs.append(
                residual_force(
                    step, mass_kg, dt, x6[k], att[k], seg.command[k, 3], x6[k + 1], att[k + 1]
                )
            )
            ts.append(seg.t[k + 1])
            segs.append(i)
    return DisturbanceData(
        np.asarray(ts), np.asarray(xs).reshape(-1, 3), np.asarray(segs), rate_hz, data.notes
    )


def learn_gp_prior(
    log: Log,
    mass_kg: float,
    rate_hz: float = 50.0,
    mixture: MixtureConfig | None = None,
    thrust: Any = None,
    use_meas: bool = True,
    airborne: bool | None = None,
    source: str = "",
) -> GpPrior:
    """Disturbance data of ``log`` and the GP hyperparameters fitted on it (module docstring).

    Parameters
    ----------
    log, mass_kg, rate_hz, thrust, use_meas, airborne : see :func:`disturbance_targets`
    mixture : the GP-NMPC's mixture settings (lags, kernel, ``long_s``, ``long_stride``,
        ``fit_samples``); sub-GP1 gets ``round(long_s rate_hz / long_stride)`` samples

    Raises
    ------
    LogFormatError
        when the log has fewer usable intervals than the mixture needs (``lags + 11``).
    """
    cfg = mixture or MixtureConfig()
    data = disturbance_targets(log, mass_kg, rate_hz, thrust, use_meas, airborne)
    L = cfg.lags
    probe = DisturbanceMixture(cfg, n_axes=3, dt=1.0 / rate_hz)
    rows_a, rows_y, rows_t = [], [], []
    for s in np.unique(data.segment):
        xi, t = data.xi[data.segment == s], data.t[data.segment == s]
        for j in range(L + 1, len(xi)):
            a = probe.features(xi[j - L - 1 : j])
            assert a is not None  # the slice holds L + 1 samples
            rows_a.append(a)
            rows_y.append(xi[j])
            rows_t.append(t[j])
    if len(rows_y) < 10:
        raise LogFormatError(
            f"only {len(rows_y)} GP samples in the log: the mixture's {L} lags need {L + 1} "
            "intervals of history per segment, and the fit at least 10 samples"
        )
    A_all = np.stack(rows_a, axis=1)  # (3, m, D)
    Y_all = np.asarray(rows_y).T  # (3, m)
    T = np.asarray(rows_t)
    n1 = min(len(T), max(10, round(cfg.long_s * rate_hz / cfg.long_stride)))
    idx = np.unique(np.linspace(0, len(T) - 1, n1).round().astype(int))
    A, Y, T = A_all[:, idx], Y_all[:, idx], T[idx]
    T = T - T[-1] - 1.0 / rate_hz
    hypers = [
        fit_hyperparameters(A[i], Y[i], cfg.kernel, T, max_samples=cfg.fit_samples)
        for i in range(3)
    ]
    prior = GpPrior(hypers, A, Y, T, float(rate_hz), L, cfg.kernel.value, float(mass_kg))
    prior.source = source
    m: dict[str, float] = {"samples": float(len(rows_y)), "long_term_samples": float(len(T))}
    pred = prior.predict(A_all)
    for i, ax in enumerate(AXES):
        m[f"force_mean_{ax}_N"] = float(np.mean(data.xi[:, i]))
        m[f"force_std_{ax}_N"] = float(np.std(data.xi[:, i]))
        m[f"gp_force_mean_{ax}_N"] = float(np.mean(pred[:, i]))
        m[f"gp_residual_rms_{ax}_N"] = float(np.sqrt(np.mean((pred[:, i] - Y_all[i]) ** 2)))
        h = hypers[i]
        m[f"signal_var_{ax}"] = h.signal_var
        m[f"noise_var_{ax}"] = h.noise_var
        m[f"lengthscale_min_{ax}"] = float(min(h.lengthscales))
        m[f"lengthscale_max_{ax}"] = float(max(h.lengthscales))
    prior.metrics = m
    return prior
