"""The GP-NMPC's learned prior and its target, shared by the controller and the log learner.

:func:`residual_force` is the GP target of one interval (the world force the nominal model misses,
thesis §5.4) and :class:`GpPrior` the long-term sub-GP1 data learned from a log
(:func:`aerolearn.learning.from_log.learn_gp_prior`, ``aerolearn learn-gp``) that
:class:`aerolearn.control.gp_nmpc.GpNmpc` loads. Both live here, below the controller and the
log reader, so that neither imports the other.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.errors import ConfigError, LogFormatError
from aerolearn.learning.gp import (
    GaussianProcess,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
)
from aerolearn.learning.mixture import DisturbanceMixture
from aerolearn.models.layout import VEL

__all__ = ["GpPrior", "residual_force"]


def residual_force(
    stepper,
    mass: float,
    dt: float,
    x0: np.ndarray,
    att0: np.ndarray,
    fz0: float,
    x1: np.ndarray,
    att1: np.ndarray,
) -> np.ndarray:
    """The GP target ``xi`` (3,) of one interval, N: ``m (v_1 - f_d(x_0, u_0)_v) / dt``.

    ``stepper`` is the nominal translational model discretized over ``dt`` (s) (``rk4`` of
    :func:`aerolearn.models.translational_ode`); ``x0``, ``x1`` are 6-states ``[pos, world
    velocity]`` at the two ends, ``att0``, ``att1`` the measured ZYX attitudes (rad; their mean is
    the interval's input) and ``fz0`` the thrust command applied over it (N).
    """
    u = np.array([*(0.5 * (np.asarray(att0) + np.asarray(att1))), fz0])
    p = np.array([mass, 0.0, 0.0, 0.0])
    xp = np.asarray(stepper(x0, u, p)).ravel()
    return mass * (np.asarray(x1)[VEL] - xp[VEL]) / dt


@dataclass
class GpPrior:
    """Long-term GP data and hyperparameters for the GP-NMPC's sub-GP1 (thesis §5.4.1).

    Attributes
    ----------
    hypers : per axis x, y, z, the evidence-maximizing :class:`Hyperparameters` (N, N²)
    A : (3, n1, 2 lags) inputs (lagged targets and differences, N); Y : (3, n1) targets, N
    T : (n1,) sample times, s, shifted so that the last one is ``-1 / rate_hz``
    rate_hz : sample rate of the data, Hz (must be the GP-NMPC's control rate)
    lags : the mixture's lags; kernel : its kernel (``KernelKind`` value)
    mass_kg : the nominal model's mass the targets were formed with, kg
    metrics : summary numbers: per axis the targets' mean and standard deviation
        (``force_mean_x_N``, ``force_std_x_N``), the mean of the GP's one-step predictions over
        every sample of the log (``gp_force_mean_x_N``) and their rms error
        (``gp_residual_rms_x_N``), the hyperparameters, sample counts
    source : the log it came from
    """

    hypers: list[Hyperparameters]
    A: np.ndarray
    Y: np.ndarray
    T: np.ndarray
    rate_hz: float
    lags: int
    kernel: str
    mass_kg: float
    metrics: dict[str, float] = field(default_factory=dict)
    source: str = ""

    def save(self, path: str | Path) -> Path:
        """Write ``.npz`` (arrays plus JSON metadata); :meth:`load` reads it."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "hypers": [asdict(h) for h in self.hypers],
            "rate_hz": self.rate_hz,
            "lags": self.lags,
            "kernel": self.kernel,
            "mass_kg": self.mass_kg,
            "metrics": self.metrics,
            "source": self.source,
            "format": "aerolearn-gp-prior-1",
        }
        with atomic_open(p, "wb") as fh:
            np.savez_compressed(fh, A=self.A, Y=self.Y, T=self.T, meta=np.array(json.dumps(meta)))
        return p

    @classmethod
    def load(cls, path: str | Path) -> GpPrior:
        """Read a prior written by :meth:`save`; :class:`LogFormatError` if it is not one."""
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                A, Y, T = z["A"], z["Y"], z["T"]
            if meta.get("format") != "aerolearn-gp-prior-1":
                raise ValueError("unknown format")
            hypers = [
                Hyperparameters(**{**h, "lengthscales": tuple(h["lengthscales"])})
                for h in meta["hypers"]
            ]
        except FileNotFoundError:
            raise LogFormatError(f"{p}: no such GP prior file") from None
        except Exception as exc:
            raise LogFormatError(
                f"{p}: not a GP prior written by aerolearn learn-gp ({exc})"
            ) from None
        return cls(
            hypers,
            A,
            Y,
            T,
            float(meta["rate_hz"]),
            int(meta["lags"]),
            str(meta["kernel"]),
            float(meta["mass_kg"]),
            dict(meta.get("metrics", {})),
            str(meta.get("source", "")),
        )

    def mixture(self, config: MixtureConfig | None = None, dt: float | None = None):
        """A :class:`DisturbanceMixture` whose sub-GP1 is this prior (ready from the start).

        ``config`` must have the prior's lags and kernel and ``dt`` (s) its sample interval;
        :class:`~aerolearn.errors.ConfigError` names the mismatch.
        """
        cfg = config or MixtureConfig(lags=self.lags, kernel=KernelKind(self.kernel))
        dt = 1.0 / self.rate_hz if dt is None else dt
        if cfg.lags != self.lags:
            raise ConfigError(f"gp prior: has {self.lags} lags, the mixture {cfg.lags}")
        if cfg.kernel.value != self.kernel:
            raise ConfigError(f"gp prior: kernel {self.kernel}, the mixture {cfg.kernel.value}")
        if abs(dt * self.rate_hz - 1.0) > 1e-6:
            raise ConfigError(
                f"gp prior: learned at {self.rate_hz:g} Hz, the controller samples at "
                f"{1 / dt:g} Hz (learn it again with --rate {1 / dt:g})"
            )
        mix = DisturbanceMixture(cfg, n_axes=3, dt=dt)
        mix.set_long_term(self.hypers, self.A, self.Y, self.T)
        return mix

    def predict(self, A: np.ndarray) -> np.ndarray:
        """The GP's posterior means (5.11) (m, 3), N, at inputs ``A`` (3, m, 2 lags)."""
        A = np.asarray(A, float)
        out = np.zeros((A.shape[1], 3))
        for i, h in enumerate(self.hypers):
            gp = GaussianProcess(h, self.A[i], self.Y[i], self.T if h.periodic else None)
            t = np.zeros(A.shape[1]) if h.periodic else None
            out[:, i] = gp.predict(A[i], t)[0]
        return out
