"""Gaussian-process disturbance regression of thesis chapter 5 (§5.3, §5.4.1): the GP.

* :class:`GaussianProcess` — zero-mean GP with the squared-exponential ARD kernel (5.7) and
  noisy targets (5.8); posterior mean and variance at deterministic inputs (5.11)–(5.12) and at
  Gaussian inputs by exact moment matching (5.14)–(5.17) (written here in NumPy: no library
  offers it for this kernel).
* :func:`fit_hyperparameters` — evidence maximization (5.9) by scikit-learn's
  ``GaussianProcessRegressor`` (``ConstantKernel * RBF(ARD) + WhiteKernel``, L-BFGS-B) on CPU.
  scikit-learn was chosen over GPyTorch because it is light, well kept and CPU-only, and the
  fit happens once per flight (sub-GP1).
* :class:`MixtureConfig` — the configuration of the long-short-term-memory mixture of §5.4.1,
  :class:`aerolearn.learning.mixture.DisturbanceMixture` (its merged window's algebra:
  :mod:`aerolearn.learning.mixture_window`).
* Numerical safety: a non-positive or tiny pivot escalates a diagonal jitter through a ladder;
  when the ladder is exhausted the axis falls back to the nominal model (zero disturbance) with a
  :class:`GpNumericalWarning` and a counter (``fallback_count``); predictions are never NaN.

Optionally (``KernelKind.PSEUDO_PERIODIC``, the thesis's §7.2 future work) a locally periodic kernel
in *time* is added to the SE kernel: ``k_pp(t, t') = s_p^2 exp(-2 sin^2(pi (t - t')/P)/g^2)
exp(-(t - t')^2 / (2 l_t^2))``. Its hyperparameters are fitted by a second evidence maximization on
the residual of the SE fit (two stages, not jointly optimal; documented in docs/gp.md).

Units: inputs and targets are in the units of the data (for the mixture of
:mod:`aerolearn.control.gp_nmpc`: N and N per sample), times in s.
"""

from __future__ import annotations

import enum
import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from threadpoolctl import ThreadpoolController

from aerolearn.config import require
from aerolearn.errors import AerolearnError

#: jitter ladder, as multiples of the signal variance
DEFAULT_JITTER = (0.0, 1e-8, 1e-6, 1e-4)
#: smallest admissible Cholesky pivot, as a multiple of (signal + noise variance)
DEFAULT_PIVOT_MIN = 1e-10


_THREADPOOLS: ThreadpoolController | None = None


def single_thread_blas():
    """A context in which BLAS/LAPACK run on one thread.

    The mixture's refactorizations (a few 200 x 200 Choleskys) took 150 ms each with OpenBLAS's
    two threads on a loaded two-core machine, against 8 ms on one thread: its threads spin and
    wait for each other's time slices. Entering and leaving the context costs ~20 us.
    """
    return _threadpools().limit(limits=1, user_api="blas")


def _threadpools() -> ThreadpoolController:
    """The process's BLAS thread pools (found once: the first look takes about 10 ms)."""
    global _THREADPOOLS
    if _THREADPOOLS is None:
        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS


class GpNumericalError(AerolearnError, ArithmeticError):
    """A kernel matrix could not be factorized even with the largest jitter of the ladder."""


class GpNumericalWarning(RuntimeWarning):
    """A GP fell back to the nominal model (zero disturbance) for numerical reasons."""


class KernelKind(enum.Enum):
    """Covariance function of the GP."""

    #: squared exponential with automatic relevance determination (5.7)
    SE = "se"
    #: SE plus a locally periodic kernel in time (thesis §7.2)
    PSEUDO_PERIODIC = "pseudo-periodic"


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters ``theta`` of (5.9), plus the optional pseudo-periodic part.

    Attributes
    ----------
    lengthscales : ``sqrt(lambda_d)`` of (5.7), one per input dimension, input units
    signal_var : process variance ``sigma_g^2``, target units squared
    noise_var : measurement noise variance ``sigma_nu^2``, target units squared
    pp_var : variance of the pseudo-periodic part (0: pure SE), target units squared
    period : its period ``P``, s
    pp_gamma : its periodic length scale ``g`` (dimensionless)
    pp_decay : its decay length ``l_t``, s
    """

    lengthscales: tuple[float, ...]
    signal_var: float
    noise_var: float
    pp_var: float = 0.0
    period: float = 10.0
    pp_gamma: float = 1.0
    pp_decay: float = 30.0

    def __post_init__(self) -> None:
        require(len(self.lengthscales) > 0, "lengthscales", "need at least one")
        require(all(v > 0 for v in self.lengthscales), "lengthscales", "must be positive")
        require(self.signal_var > 0, "signal_var", "must be positive")
        require(self.noise_var >= 0, "noise_var", "must be >= 0")
        require(self.pp_var >= 0, "pp_var", "must be >= 0")
        require(self.period > 0 and self.pp_gamma > 0 and self.pp_decay > 0, "period", "> 0")

    @property
    def dim(self) -> int:
        """Input dimension D."""
        return len(self.lengthscales)

    @property
    def periodic(self) -> bool:
        """Whether the pseudo-periodic part is active."""
        return self.pp_var > 0


def se_kernel(A: np.ndarray, B: np.ndarray, hyper: Hyperparameters) -> np.ndarray:
    """SE-ARD kernel (5.7) between rows of ``A`` (n, D) and ``B`` (m, D): (n, m)."""
    ell = np.asarray(hyper.lengthscales)
    a, b = np.atleast_2d(A) / ell, np.atleast_2d(B) / ell
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return hyper.signal_var * np.exp(-0.5 * np.maximum(d2, 0.0))


def pp_kernel(ta: np.ndarray, tb: np.ndarray, hyper: Hyperparameters) -> np.ndarray:
    """Locally periodic kernel in time between ``ta`` (n,) and ``tb`` (m,) (s): (n, m)."""
    dt = np.asarray(ta, float).reshape(-1, 1) - np.asarray(tb, float).reshape(1, -1)
    s = np.sin(math.pi * dt / hyper.period)
    return hyper.pp_var * np.exp(
        -2.0 * s * s / hyper.pp_gamma**2 - 0.5 * dt * dt / hyper.pp_decay**2
    )


def preload_fit() -> None:
    """Import what :func:`fit_hyperparameters` needs (scikit-learn's GP) now.

    A :class:`~aerolearn.learning.mixture.DisturbanceMixture` runs its fit in a forked child
    process. A child that imports scikit-learn itself, forked from a process whose other threads
    (torch's, Ray's) held locks, was seen to crash in that import; with the modules loaded before
    the fork, the child only runs the fit. Also keeps the import's ~1 s out of the control loop.
    """
    # lazy: the optional heavy dependency, loaded where a mixture is built, not at package import
    import sklearn.gaussian_process  # noqa: F401


def fit_hyperparameters(
    A: np.ndarray,
    y: np.ndarray,
    kind: KernelKind = KernelKind.SE,
    t: np.ndarray | None = None,
    max_samples: int = 300,
    restarts: int = 0,
    seed: int = 0,
    period_guess: float = 5.0,
    noise_floor: float = 1e-4,
) -> Hyperparameters:
    """Evidence maximization (5.9) with scikit-learn on at most ``max_samples`` evenly spaced rows.

    Parameters
    ----------
    A : (n, D) inputs; y : (n,) targets (zero-mean prior: no normalization)
    kind : kernel; the pseudo-periodic part needs the sample times ``t`` (n,), s
    max_samples : rows used by the fit (the fit is O(n^3) per likelihood evaluation)
    restarts : optimizer restarts from random initial values (reproducible with ``seed``)
    period_guess : initial period of the pseudo-periodic part, s
    noise_floor : lower bound of the noise variance, as a fraction of the targets' variance
        (keeps the kernel matrix's condition number below about n / noise_floor)

    Returns
    -------
    Hyperparameters with the maximum-evidence values.
    """
    # lazy: scikit-learn (about 1 s to import) loads only where a fit runs; a mixture loads it at
    # construction (preload_fit), so that its forked fit child never imports it
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, ExpSineSquared, WhiteKernel

    A = np.atleast_2d(np.asarray(A, float))
    y = np.asarray(y, float).reshape(-1)
    require(A.shape[0] == y.size and y.size >= 3, "A", "need >= 3 rows matching y")
    idx = np.unique(np.linspace(0, y.size - 1, min(max_samples, y.size)).round().astype(int))
    As, ys = A[idx], y[idx]
    var_y = float(max(np.var(ys), 1e-6))
    ell0 = np.clip(np.std(As, axis=0), 1e-2, 1e3) * 2.0
    kernel = ConstantKernel(var_y, (1e-4 * var_y, 1e4 * var_y)) * RBF(
        ell0, (1e-3, 1e5)
    ) + WhiteKernel(max(0.1, 2 * noise_floor) * var_y, (noise_floor * var_y, 10 * var_y))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # bound-hit ConvergenceWarnings are expected here
        gpr = GaussianProcessRegressor(
            kernel, alpha=1e-10, normalize_y=False, n_restarts_optimizer=restarts, random_state=seed
        ).fit(As, ys)
    k = gpr.kernel_
    hyper = Hyperparameters(
        lengthscales=tuple(float(v) for v in np.atleast_1d(k.k1.k2.length_scale)),
        signal_var=float(k.k1.k1.constant_value),
        noise_var=float(k.k2.noise_level),
    )
    if kind is KernelKind.SE:
        return hyper
    require(t is not None, "t", "the pseudo-periodic kernel needs sample times")
    ts = np.asarray(t, float).reshape(-1)[idx]
    resid = ys - gpr.predict(As)
    var_r = float(max(np.var(resid), 1e-6))
    pk = ConstantKernel(var_r, (1e-4 * var_r, 1e3 * var_r)) * ExpSineSquared(
        1.0, period_guess, (0.05, 20.0), (0.5, 60.0)
    ) * RBF(30.0, (1.0, 1e3)) + WhiteKernel(0.5 * var_r, (noise_floor * var_r, 10 * var_r))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pg = GaussianProcessRegressor(pk, alpha=1e-10, normalize_y=False).fit(
            (ts - ts[0]).reshape(-1, 1), resid
        )
    kp = pg.kernel_
    return Hyperparameters(
        lengthscales=hyper.lengthscales,
        signal_var=hyper.signal_var,
        noise_var=hyper.noise_var,
        pp_var=float(kp.k1.k1.k1.constant_value),
        period=float(kp.k1.k1.k2.periodicity),
        pp_gamma=float(kp.k1.k1.k2.length_scale),
        pp_decay=float(kp.k1.k2.length_scale),
    )


def _expected_se(mu: np.ndarray, var: np.ndarray, A: np.ndarray, hyper: Hyperparameters):
    """E[k(a*, a_i)] for a* ~ N(mu, diag(var)) (5.16): (n,)."""
    lam = np.asarray(hyper.lengthscales) ** 2
    c = hyper.signal_var * math.sqrt(float(np.prod(lam / (lam + var))))
    d = A - mu
    return c * np.exp(-0.5 * (d * d / (lam + var)).sum(1))


def _cholesky_ladder(K: np.ndarray, hyper: Hyperparameters, ladder, pivot_min: float):
    """Lower Cholesky factor of ``K + j I`` for the first jitter ``j`` of the ladder that works."""
    scale = hyper.signal_var + hyper.pp_var + hyper.noise_var
    for rel in ladder:
        jit = rel * hyper.signal_var
        try:
            L = sla.cholesky(K + jit * np.eye(K.shape[0]), lower=True, check_finite=True)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if np.min(np.diag(L)) ** 2 >= pivot_min * scale:
            return L, jit
    raise GpNumericalError(f"kernel matrix ({K.shape[0]} points) not factorizable with {ladder}")


class GaussianProcess:
    """Zero-mean GP on a fixed data set (5.7)–(5.17), factorized once.

    Parameters
    ----------
    hyper : hyperparameters (see :func:`fit_hyperparameters`)
    A : (n, D) inputs; y : (n,) noisy targets
    t : (n,) sample times, s (only for the pseudo-periodic part)
    jitter : jitter ladder (multiples of ``signal_var``); pivot_min : smallest admissible pivot
        (multiple of the total variance)

    Raises
    ------
    GpNumericalError
        when the ladder is exhausted.
    """

    def __init__(
        self,
        hyper: Hyperparameters,
        A: np.ndarray,
        y: np.ndarray,
        t: np.ndarray | None = None,
        jitter: tuple[float, ...] = DEFAULT_JITTER,
        pivot_min: float = DEFAULT_PIVOT_MIN,
    ) -> None:
        self.hyper = hyper
        self.A = np.atleast_2d(np.asarray(A, float))
        self.y = np.asarray(y, float).reshape(-1)
        require(self.A.shape == (self.y.size, hyper.dim), "A", "must be (n, D) matching y")
        self.t = None if t is None else np.asarray(t, float).reshape(-1)
        require(not hyper.periodic or self.t is not None, "t", "needed by the periodic kernel")
        K = self.kernel(self.A, self.A, self.t, self.t) + hyper.noise_var * np.eye(self.y.size)
        self.L, self.jitter = _cholesky_ladder(K, hyper, jitter, pivot_min)
        self.beta = sla.cho_solve((self.L, True), self.y)

    def kernel(self, A, B, ta=None, tb=None) -> np.ndarray:
        """Noise-free covariance between input rows ``A`` and ``B`` (and times ``ta``, ``tb``)."""
        K = se_kernel(A, B, self.hyper)
        if self.hyper.periodic:
            K = K + pp_kernel(ta, tb, self.hyper)
        return K

    def predict(self, a: np.ndarray, t: np.ndarray | float | None = None):
        """Posterior mean (5.11) and latent variance (5.12) at deterministic inputs ``a`` (m, D)."""
        a = np.atleast_2d(np.asarray(a, float))
        tt = None if t is None else np.atleast_1d(np.asarray(t, float))
        ks = self.kernel(a, self.A, tt, self.t)
        mean = ks @ self.beta
        v = sla.solve_triangular(self.L, ks.T, lower=True)
        prior = self.hyper.signal_var + (self.hyper.pp_var if self.hyper.periodic else 0.0)
        var = np.maximum(prior - (v * v).sum(0), 0.0)
        return mean, var

    def predict_uncertain(
        self,
        mu: np.ndarray,
        Sigma: np.ndarray,
        t: float | None = None,
        exact_variance: bool = True,
    ) -> tuple[float, float]:
        """Mean (5.14) and variance (5.15) at a Gaussian input ``a* ~ N(mu, Sigma)``.

        ``Sigma`` is (D, D) or its diagonal (D,). With ``exact_variance=False`` the variance is
        (5.12) at ``mu`` (what the thesis used over its window). The pseudo-periodic part is a
        function of the (deterministic) time ``t`` and is added to the expected kernel vector.
        """
        mu = np.asarray(mu, float).reshape(-1)
        S = np.asarray(Sigma, float)
        S = np.diag(S) if S.ndim == 1 else S
        h = self.hyper
        lam = np.diag(np.asarray(h.lengthscales) ** 2)
        d = self.A - mu
        M1 = lam + S
        c1 = h.signal_var / math.sqrt(np.linalg.det(np.linalg.solve(lam, M1)))
        q = c1 * np.exp(-0.5 * np.einsum("ij,ij->i", d, np.linalg.solve(M1, d.T).T))
        kp: np.ndarray | float = 0.0
        if h.periodic:
            assert self.t is not None  # required at construction for the periodic kernel
            kp = pp_kernel(np.array([t]), self.t, h)[0]
        mean = float((q + kp) @ self.beta)
        if not exact_variance:
            return mean, float(self.predict(mu, t)[1][0])
        if h.periodic:
            raise GpNumericalError("exact moment-matched variance is for the SE kernel only")
        # (5.15): E[var] + var[mean] with Q_ij of the product of two expected kernels
        n = self.y.size
        c2 = h.signal_var**2 / math.sqrt(np.linalg.det(np.linalg.solve(lam, lam + 2 * S)))
        inv2lam = 1.0 / (2.0 * np.diag(lam))
        diff = self.A[:, None, :] - self.A[None, :, :]
        z = 0.5 * (self.A[:, None, :] + self.A[None, :, :]) - mu
        M2inv = np.linalg.inv(0.5 * lam + S)
        e = -0.5 * (diff * diff * inv2lam).sum(-1) - 0.5 * np.einsum("ijk,kl,ijl->ij", z, M2inv, z)
        Q = c2 * np.exp(e)
        Kinv = sla.cho_solve((self.L, True), np.eye(n))
        var = h.signal_var - float(np.sum((Kinv - np.outer(self.beta, self.beta)) * Q)) - mean**2
        return mean, max(var, 0.0)


@dataclass(frozen=True)
class MixtureConfig:
    """Configuration of :class:`DisturbanceMixture` (defaults: thesis §5.4.1; TOML-loadable).

    Attributes
    ----------
    lags : number of past samples in the input (thesis: 5, i.e. D = 2 * lags)
    long_s : duration of sub-GP1's data, s (thesis: 15)
    long_stride : sub-GP1 keeps every ``long_stride``-th sample of its ``long_s`` seconds (3 at
        50 Hz: about 17 Hz, the rate of the thesis's GP, §5.5.2; 250 samples for 15 s)
    window : sub-GP2's sliding window, samples (thesis: 200)
    kernel : covariance function (:class:`KernelKind`)
    fit_samples : rows used by the one-off evidence maximization (evenly spaced)
    jitter : jitter ladder (multiples of the signal variance)
    pivot_min : smallest admissible Cholesky/Schur pivot (multiple of the total variance)
    refresh_every : samples between two exact recomputations of the Schur inverse (0: never); the
        axes are recomputed one per sample, on consecutive samples
    compiled : run the per-sample update and the predictions in compiled C
        (:mod:`aerolearn.learning.gp_native`, the same formulas; agrees with the NumPy reference
        to 1e-9) where a C compiler is available and the kernel is SE; False: the NumPy reference
    fit_latency_s : simulated seconds from the end of sub-GP1's data until the background
        hyperparameter fit's result is used (module docstring); None: the fit's own measured
        wall time (not reproducible). Default 10 s: the issue's measurement of the fit
        (9.3 s on a quiet 2-core Xeon at 2.0 GHz), rounded up
    """

    lags: int = 5
    long_s: float = 15.0
    long_stride: int = 3
    window: int = 200
    kernel: KernelKind = KernelKind.SE
    fit_samples: int = 300
    jitter: tuple[float, ...] = DEFAULT_JITTER
    pivot_min: float = DEFAULT_PIVOT_MIN
    refresh_every: int = 200
    compiled: bool = True
    fit_latency_s: float | None = 10.0

    def __post_init__(self) -> None:
        require(self.lags >= 1, "lags", "must be >= 1")
        require(self.long_s > 0, "long_s", "must be positive (s)")
        require(self.window >= 1, "window", "must be >= 1")
        require(self.long_stride >= 1, "long_stride", "must be >= 1")
        require(self.fit_samples >= 10, "fit_samples", "must be >= 10")
        require(len(self.jitter) >= 1 and min(self.jitter) >= 0, "jitter", "non-negative ladder")
        require(self.pivot_min > 0, "pivot_min", "must be positive")
        require(self.refresh_every >= 0, "refresh_every", "must be >= 0")
        require(
            self.fit_latency_s is None
            or (math.isfinite(self.fit_latency_s) and self.fit_latency_s >= 0),
            "fit_latency_s",
            "must be a finite number of seconds >= 0 (or None: when the fit is done)",
        )
