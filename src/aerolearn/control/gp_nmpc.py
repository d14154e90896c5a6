"""GP-NMPC of thesis §5.4 ((5.18)–(5.21)): the position NMPC with learned per-stage wind forces.

:class:`GpNmpc` composes :class:`aerolearn.control.nmpc.PositionNmpc` with one
:class:`aerolearn.learning.mixture.DisturbanceMixture` (three GPs, x/y/z). At every control step:

1. the target of the last interval is formed from the measured state and the nominal 6-state
   model (:func:`aerolearn.models.translational_ode`, the single source of truth):
   ``xi_k = m (v_k - f_d(x_{k-1}, u_{k-1})_v) / dt`` per world axis, in N — the thesis's
   ``xi_k = z_k - f_d(x, u)`` (5.1)–(5.2) along the velocity, scaled to a force. ``u_{k-1}`` is
   the measured attitude (mean of the two ends of the interval) with the commanded thrust;
2. the sample enters the LSTM mixture (§5.4.1) and the mixture predicts the next
   ``ceil(N Ts / dt) + 1`` intervals (deterministic first step, moment matching after);
3. the predictions become the NMPC's *per-stage* parameters ``p_k = [F_x, F_y, F_z]_k``
   (5.18c), and the feed-forward input reference (5.20) is formed per stage from them
   (:attr:`aerolearn.control.nmpc.InputReference.FEEDFORWARD`: the attitude and thrust that
   produce the reference acceleration against the predicted force — the exact inversion of the
   thrust direction rather than (5.20)'s small-angle ``asin(1.7 F / F_z)`` with hand-tuned gains);
4. (5.18a)'s ``||p_k||^2_{W_p}`` is *not* added: ``p_k`` are data, not decision variables, so the
   term is a constant that does not move the minimizer. The predicted variance is used where it
   has an effect instead (:class:`VarianceUse`): ``TIGHTEN`` backs the tilt and thrust bounds off
   by ``confidence`` standard deviations of the stage-0 force (a constraint back-off, active only
   when a bound is approached), ``NONE`` ignores it.

Until the mixture is ready (the first ``long_s`` seconds plus the background hyperparameter fit's
``mixture.fit_latency_s``, or at once with a prior learned from a log: ``prior``,
:mod:`aerolearn.learning.from_log`) and before ``switch_time`` the NMPC flies
the nominal model (zero disturbance), collecting data all the while (the thesis's real flight,
§5.5.2, flew 42 s of plain NMPC first). A mixture axis that fails numerically falls back to zero
(the nominal model) with a warning and a counter (``gp_fallback_count`` in the log): the NMPC never
sees a NaN.

The hyperparameter fit runs off the loop, in a child process (:mod:`aerolearn.learning.mixture`); the info
record's ``gp_fit_started_s`` and ``gp_fit_arrived_s`` (s, NaN until then) say when it started and
when its result was used, and ``offloop_wait_ms`` the ms this step was blocked joining it (the
runner does not count it as the step's computation; ``gp_time_ms`` excludes it too). In the
runner's ``REALTIME`` timing (:meth:`GpNmpc.use_compute_timing`) the fit's latency is its
measured wall time, else its declared ``fit_latency_s``.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from aerolearn.config import from_mapping, load_toml, require
from aerolearn.control.nmpc import InputReference, PositionNmpc, PositionNmpcConfig
from aerolearn.interfaces import (
    OFFLOOP_WAIT_KEY,
    ComputeTiming,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.learning.gp import MixtureConfig
from aerolearn.learning.mixture import DisturbanceMixture
from aerolearn.learning.prior import GpPrior, residual_force
from aerolearn.models import GRAVITY, rk4, to_translational, translational_ode
from aerolearn.models.layout import ATT
from aerolearn.ocp.solver import ClosesSolvers

#: thesis ch.5 weights (§5.4.2); W_N = 1.5 W_x
W_X_CH5 = (25.0, 25.0, 30.0, 1.5, 1.5, 1.3)
W_U_CH5 = (35.0, 35.0, 80.0, 0.015)
W_N_CH5 = tuple(1.5 * w for w in W_X_CH5)


def chapter5_nmpc(mass: float, **overrides) -> PositionNmpcConfig:
    """The §5.4.2 NMPC for a vehicle of ``mass`` kg: ch.5 weights, W_N = 1.5 W_x, bounds (5.21).

    (5.21): ``0.3 m g <= F_z <= 2 m g`` and ``|phi|, |theta| <= 40 deg``; the input reference is
    the per-stage feed-forward (module docstring). ``overrides`` replace any field.
    """
    cfg = PositionNmpcConfig(
        W_x=W_X_CH5,
        W_u=W_U_CH5,
        W_N=W_N_CH5,
        mass=mass,
        bound_mass=mass,
        fz_min=0.3,
        fz_max=2.0,
        tilt_max_deg=40.0,
        mass_range=(min(0.3, mass), max(5.0, 2 * mass)),
        input_reference=InputReference.FEEDFORWARD,
    )
    return replace(cfg, **overrides)


class BufferedFunction:
    """A numeric CasADi function called through its evaluation buffer (``Function.buffer``).

    The same evaluation as ``fun(*args)`` (the same numbers to the last bit) without the
    conversions of CasADi's Python call: ~5 us instead of ~230 us for the GP target's RK4 step on
    the 2-core machine. Inputs are dense vectors; the call returns a copy of the first output.
    """

    def __init__(self, fun: ca.Function) -> None:
        self.fun = fun
        self._ins = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self._out = np.zeros(fun.nnz_out(0))
        self._buf, self._eval = fun.buffer()
        # CasADi's stubs name a size argument and a Buffer type that its SWIG wrapper does not need
        for i, a in enumerate(self._ins):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        self._buf.set_res(0, memoryview(self._out))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: np.ndarray) -> np.ndarray:
        """``fun(*args)``'s first output as a flat array."""
        for a, v in zip(self._ins, args, strict=True):
            a[:] = np.ravel(v)
        self._eval()
        return self._out.copy()


class VarianceUse(enum.Enum):
    """How the GP's predicted variance enters the NMPC."""

    #: ignored
    NONE = "none"
    #: tilt and thrust bounds backed off by ``confidence`` standard deviations of the force
    TIGHTEN = "tighten"


@dataclass(frozen=True)
class GpNmpcConfig:
    """Configuration of :class:`GpNmpc` (TOML-loadable).

    Attributes
    ----------
    nmpc : the position NMPC (default: :func:`chapter5_nmpc` at 1.442 kg)
    mixture : the LSTM GP mixture (thesis §5.4.1)
    moment_matching : propagate the input uncertainty over the horizon (5.14) (else naive (5.11))
    variance_use : :class:`VarianceUse`
    confidence : standard deviations of the bound back-off (1.96: 95 %)
    max_backoff : largest back-off, as a fraction of each bound's range
    force_limit : predicted forces are clipped to ``+-force_limit``, N (a safety net)
    switch_time : the NMPC uses the GP only from this time on, s (data is collected before)
    rate_hz : control (and GP sample) rate, Hz (None: ``1 / nmpc.Ts``)
    prior : a GP prior file (``aerolearn learn-gp``, :class:`aerolearn.learning.prior.GpPrior`):
        sub-GP1 starts with its logged data and hyperparameters, so the GP is ready from the
        first sample ("" = none: sub-GP1 collects ``mixture.long_s`` seconds first)
    """

    nmpc: PositionNmpcConfig = field(default_factory=lambda: chapter5_nmpc(1.442))
    mixture: MixtureConfig = field(default_factory=MixtureConfig)
    moment_matching: bool = True
    variance_use: VarianceUse = VarianceUse.TIGHTEN
    confidence: float = 1.96
    max_backoff: float = 0.25
    force_limit: float = 20.0
    switch_time: float = 0.0
    rate_hz: float | None = None
    prior: str = ""

    def __post_init__(self) -> None:
        require(self.rate_hz is None or self.rate_hz > 0, "rate_hz", "must be positive (Hz)")
        require(self.confidence >= 0, "confidence", "must be >= 0")
        require(0 <= self.max_backoff < 0.5, "max_backoff", "must be in [0, 0.5)")
        require(self.force_limit > 0, "force_limit", "must be positive (N)")
        require(self.switch_time >= 0, "switch_time", "must be >= 0 (s)")

    @classmethod
    def from_toml(cls, path: str | Path) -> GpNmpcConfig:
        """Load from a TOML file (unknown keys raise :class:`~aerolearn.errors.ConfigError`)."""
        return from_mapping(cls, load_toml(path), where=str(path))


class GpNmpc(ClosesSolvers):
    """GP-NMPC (thesis §5.4) implementing :class:`aerolearn.interfaces.Controller`.

    Parameters
    ----------
    config : :class:`GpNmpcConfig`
    name : run label
    mixture : an existing mixture to use (e.g. a zero GP in tests); default a fresh one
    """

    _solver_attrs = ("nmpc",)

    #: info keys added to the NMPC's
    GP_KEYS = (
        "gp_ready",
        "gp_active",
        "gp_Fx",
        "gp_Fy",
        "gp_Fz",
        "gp_std_x",
        "gp_std_y",
        "gp_std_z",
        "gp_Fx_end",
        "gp_Fy_end",
        "gp_Fz_end",
        "gp_xi_x",
        "gp_xi_y",
        "gp_xi_z",
        "gp_fallback_count",
        "gp_jitter_count",
        "gp_time_ms",
        "gp_fit_started_s",
        "gp_fit_arrived_s",
        OFFLOOP_WAIT_KEY,
    )

    def __init__(
        self,
        config: GpNmpcConfig | None = None,
        name: str = "gp-nmpc",
        mixture: DisturbanceMixture | None = None,
    ) -> None:
        self.config = c = config or GpNmpcConfig()
        self.name = name
        self.nmpc = PositionNmpc(c.nmpc, name=name)
        self.rate_hz = float(c.rate_hz or self.nmpc.rate_hz)
        self._mixture_given = mixture
        self._prior = None
        if c.prior and mixture is None:
            self._prior = GpPrior.load(c.prior)
        self._ode = translational_ode()
        self._steppers: dict[float, object] = {}
        self._base_lbu = self.nmpc.lbu.copy()
        self._base_ubu = self.nmpc.ubu.copy()
        self._fit_realtime = False
        self.reset()

    @property
    def mass(self) -> float:
        """Model mass, kg."""
        return self.config.nmpc.mass

    def reset(self) -> None:
        """Forget the NMPC's memory and all GP data."""
        self.nmpc.reset()
        self.nmpc.rate_hz = self.rate_hz
        dt = 1.0 / self.rate_hz
        if self._mixture_given is not None:
            self.mixture = self._mixture_given
        elif self._prior is not None:
            self.mixture = self._prior.mixture(self.config.mixture, dt)
        else:
            self.mixture = DisturbanceMixture(self.config.mixture, n_axes=3, dt=dt)
        self.mixture.fit_realtime = self._fit_realtime
        c = self.config.nmpc
        #: the steps of the mixture's horizon prediction that are the NMPC's stages
        self._stage_idx = np.floor(np.arange(c.N + 1) * c.Ts / self.mixture.dt + 1e-9).astype(int)
        self._prev: tuple[float, np.ndarray, np.ndarray, float] | None = None
        # undo a previous flight's bound back-off
        self.nmpc.lbu, self.nmpc.ubu = self._base_lbu.copy(), self._base_ubu.copy()
        self.nmpc.solver.set_bounds(lbu=self.nmpc.lbu, ubu=self.nmpc.ubu)
        self._backed_off = (0.0, 0.0)  # the tilt (rad) and thrust (N) back-off of the bounds

    def use_compute_timing(self, mode: ComputeTiming) -> None:
        """The runner's computation timing of this flight: in ``REALTIME`` the background fit's
        latency is its measured wall time, in ``DECLARED`` ``mixture.fit_latency_s``."""
        self._fit_realtime = mode is ComputeTiming.REALTIME
        self.mixture.fit_realtime = self._fit_realtime

    def resume(self) -> None:
        """Start again after a measurement outage (a frozen sensor): the NMPC's warm start goes
        (:meth:`PositionNmpc.resume`) and so does the last sample (no residual across the gap);
        the GP keeps what it learned before."""
        self.nmpc.resume()
        self._prev = None

    def _stepper(self, dt: float):
        key = round(dt, 6)
        if key not in self._steppers:
            self._steppers[key] = BufferedFunction(rk4(self._ode, key, 2))
        return self._steppers[key]

    def target(self, t: float, x6: np.ndarray, att: np.ndarray) -> np.ndarray | None:
        """The target ``xi`` (3,) of the interval ending at ``t`` (N), or None without a past."""
        if self._prev is None:
            return None
        t0, x0, att0, fz0 = self._prev
        dt = t - t0
        if not dt > 1e-6:
            return None
        return residual_force(self._stepper(dt), self.mass, dt, x0, att0, fz0, x6, att)

    def stage_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-stage forces (N+1, 3) from the mixture's horizon prediction, and their variance."""
        idx = self._stage_idx
        mean, var = self.mixture.predict_horizon(
            int(idx[-1]) + 1, moment_matching=self.config.moment_matching
        )
        lim = self.config.force_limit
        return np.minimum(np.maximum(mean[idx], -lim), lim), var[idx]

    def _backoff(self, std: np.ndarray) -> None:
        cfg = self.config
        d_tilt = d_f = 0.0
        base_lb, base_ub = self._base_lbu, self._base_ubu
        if cfg.variance_use is VarianceUse.TIGHTEN and cfg.confidence > 0:
            mg = self.mass * GRAVITY
            tilt = float(base_ub[0])
            d_tilt = math.atan(cfg.confidence * float(max(std[0], std[1])) / mg)
            d_tilt = min(d_tilt, cfg.max_backoff * tilt)
            d_f = min(
                cfg.confidence * float(std[2]),
                cfg.max_backoff * float(base_ub[3] - base_lb[3]),
            )
        if (d_tilt, d_f) == self._backed_off:
            return  # the bounds the solver has
        lb, ub = base_lb.copy(), base_ub.copy()
        lb[0:2] += d_tilt
        ub[0:2] -= d_tilt
        lb[3] += d_f
        ub[3] -= d_f
        self.nmpc.solver.set_bounds(lbu=lb, ubu=ub)
        self._backed_off = (d_tilt, d_f)
        self.nmpc.lbu, self.nmpc.ubu = lb, ub

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """One control step (module docstring); ``estimate`` is ignored (the GP replaces it)."""
        meas = state_measurement(measurement, "measurement")
        c = self.config
        t_gp = time.perf_counter()
        info_gp = dict.fromkeys(self.GP_KEYS, 0.0)
        xi = None
        wait_ms = 0.0  # ms blocked joining the background fit (not computation)
        finite = all(map(math.isfinite, meas.tolist()))
        if finite:
            x6 = to_translational(meas)
            att = meas[ATT].copy()
            xi = self.target(t, x6, att)
            if xi is not None and np.all(np.isfinite(xi)):
                self.mixture.add(t, xi)
                wait_ms = float(self.mixture.last_wait_ms)
                info_gp.update(gp_xi_x=xi[0], gp_xi_y=xi[1], gp_xi_z=xi[2])
        active = self.mixture.ready and t >= c.switch_time - 1e-9
        if active:
            forces, var = self.stage_forces()
            std = np.sqrt(np.maximum(var[0], 0.0))
            self.nmpc.set_stage_forces(forces)
            self._backoff(std)
            info_gp.update(
                gp_Fx=forces[0, 0],
                gp_Fy=forces[0, 1],
                gp_Fz=forces[0, 2],
                gp_std_x=std[0],
                gp_std_y=std[1],
                gp_std_z=std[2],
                gp_Fx_end=forces[-1, 0],
                gp_Fy_end=forces[-1, 1],
                gp_Fz_end=forces[-1, 2],
            )
        elif self.nmpc.stage_forces is not None:
            self.nmpc.set_stage_forces(None)
        info_gp["gp_ready"] = 1.0 if self.mixture.ready else 0.0
        info_gp["gp_active"] = 1.0 if active else 0.0
        info_gp["gp_fallback_count"] = float(self.mixture.fallback_count)
        info_gp["gp_jitter_count"] = float(self.mixture.jitter_count)
        mix = self.mixture
        info_gp[OFFLOOP_WAIT_KEY] = wait_ms
        info_gp["gp_fit_started_s"] = math.nan if mix.fit_started_s is None else mix.fit_started_s
        info_gp["gp_fit_arrived_s"] = math.nan if mix.fit_arrived_s is None else mix.fit_arrived_s
        info_gp["gp_time_ms"] = max(0.0, (time.perf_counter() - t_gp) * 1e3 - wait_ms)
        out = self.nmpc.step(t, meas, reference, None)
        if finite:
            self._prev = (t, x6, att, float(out.command[3]))
        else:
            self._prev = None
        return ControlOutput(command=out.command, kind=out.kind, info={**out.info, **info_gp})
