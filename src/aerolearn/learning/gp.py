"""Gaussian-process disturbance regression of thesis chapter 5 (§5.3, §5.4.1).

* :class:`GaussianProcess` — zero-mean GP with the squared-exponential ARD kernel (5.7) and
  noisy targets (5.8); posterior mean and variance at deterministic inputs (5.11)–(5.12) and at
  Gaussian inputs by exact moment matching (5.14)–(5.17) (written here in NumPy: no library
  offers it for this kernel).
* :func:`fit_hyperparameters` — evidence maximization (5.9) by scikit-learn's
  ``GaussianProcessRegressor`` (``ConstantKernel * RBF(ARD) + WhiteKernel``, L-BFGS-B) on CPU.
  scikit-learn was chosen over GPyTorch because it is light, well kept and CPU-only, and the
  fit happens once per flight (sub-GP1).
* :class:`DisturbanceMixture` — the long-short-term-memory mixture of §5.4.1 for several axes at
  once: sub-GP1 holds the first ``long_s`` seconds (hyperparameters optimized once, off the
  control loop: see below), sub-GP2 a sliding window of the last ``window`` samples, merged into
  one GP with sub-GP1's hyperparameters. A new sample never refactorizes the merged kernel matrix: sub-GP1's factor is
  kept, the window enters through the Schur complement ``S = K22 - K21 K11^-1 K12`` whose inverse
  gets one rank-one *update* (new sample) and one rank-one *downdate* (oldest sample) per sample,
  O((n1 + n2) n2) work instead of O((n1 + n2)^3).
* Numerical safety: a non-positive or tiny pivot escalates a diagonal jitter through a ladder;
  when the ladder is exhausted the axis falls back to the nominal model (zero disturbance) with a
  :class:`GpNumericalWarning` and a counter (``fallback_count``); predictions are never NaN.

The hyperparameter fit runs off the control loop. When sub-GP1's ``long_s`` seconds of data are
complete (at ``t_c``, s) the mixture snapshots them and starts :func:`fit_hyperparameters` and
sub-GP1's factorization in a forked child process (one BLAS thread; a thread where the platform
does not fork: in a thread its Python held the control loop's GIL for tens of ms), and goes on
predicting the nominal zero. The job's result is taken at simulated time ``t_c + fit_latency_s``
(:class:`MixtureConfig`; the first :meth:`DisturbanceMixture.add` at or after it joins the job,
blocking if it is still running, and swaps in the sub-GP1 it built): deterministic, whatever the
machine. The time blocked in that join is not the control
step's computation: :attr:`DisturbanceMixture.last_wait_ms` reports it and the GP-NMPC passes it
on as ``offloop_wait_ms``, which the runner subtracts from the step's measured time. With
``fit_latency_s = None`` (or :attr:`DisturbanceMixture.fit_realtime`, which the GP-NMPC sets in
the runner's ``REALTIME`` timing) the latency is the fit's own measured wall time ``d`` (from its
start to the job's end): the result is taken at the first sample at or after ``t_c + d``, as
the runner maps a step's measured wall time onto simulated time. A simulation that runs ahead of
the wall clock joins the job once the simulated time since ``t_c`` exceeds the wall time since
the fit started (that wait, too, is off the loop). Not reproducible bit for bit. The samples that arrive between ``t_c`` and the result enter neither sub-GP (the window
starts filling when sub-GP1 is built, as it did when the fit ran inside the step).

Optionally (``KernelKind.PSEUDO_PERIODIC``, the thesis's §7.2 future work) a locally periodic kernel
in *time* is added to the SE kernel: ``k_pp(t, t') = s_p^2 exp(-2 sin^2(pi (t - t')/P)/g^2)
exp(-(t - t')^2 / (2 l_t^2))``. Its hyperparameters are fitted by a second evidence maximization on
the residual of the SE fit (two stages, not jointly optimal; documented in docs/gp.md).

Units: inputs and targets are in the units of the data (for the mixture of
:mod:`aerolearn.control.gp_nmpc`: N and N per sample), times in s.
"""

from __future__ import annotations

import contextlib
import enum
import math
import multiprocessing as mp
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg as sla
from threadpoolctl import ThreadpoolController

import aerolearn.learning.gp_native as gp_native
from aerolearn.config import require
from aerolearn.errors import AerolearnError, SolverError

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


# =============================================================================== the mixture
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


def _fit_all(
    A: np.ndarray, Y: np.ndarray, T: np.ndarray, config: MixtureConfig, dt: float
) -> tuple[list[Hyperparameters], float, dict[str, Any], list[str]]:
    """The off-loop job (in a child process, see :meth:`DisturbanceMixture._start_fit`):
    per-axis evidence maximization on sub-GP1's snapshot, BLAS on one thread, then sub-GP1 itself
    factorized on a scratch mixture (its Cholesky factors and weights: a third of a second that
    the control step would otherwise pay when the fit arrives).

    Returns the hyperparameters, ``time.perf_counter()`` at the job's end (a system-wide
    monotonic clock), the scratch's sub-GP1 arrays and counts (:data:`_LONG_TERM`), and the
    messages of the warnings it raised (the parent raises them again).
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with single_thread_blas():
            hypers = [
                fit_hyperparameters(A[i], Y[i], config.kernel, T, max_samples=config.fit_samples)
                for i in range(A.shape[0])
            ]
            scratch = DisturbanceMixture(replace(config, compiled=False), n_axes=A.shape[0], dt=dt)
            scratch.set_long_term(hypers, A, Y, T)
    built: dict[str, Any] = {name: getattr(scratch, name) for name in _LONG_TERM}
    built["fallback_count"] = scratch.fallback_count
    built["jitter_count"] = scratch.jitter_count
    return hypers, time.perf_counter(), built, [str(w.message) for w in caught]


#: what :meth:`DisturbanceMixture.set_long_term` builds (sub-GP1, the window's empty buffers, the
#: weights) and the off-loop job hands back; the compiled binding is made in the control process
_LONG_TERM = (
    "hypers", "_ell2", "_s2", "_noise", "_ppv", "_per", "_gam", "_dec", "_periodic", "_prior",
    "_A1", "_y1", "_t1", "_L11inv", "_beta1_0", "_A2", "_y2", "_t2", "_C", "_Sinv", "_jit2",
    "_active", "_healthy", "_beta", "_u2", "_Aall", "_tall", "_slot",
)  # fmt: skip


def _fit_executor() -> Executor:
    """Where the off-loop job runs: a forked child process where the platform forks (its Python
    work then never holds the control loop's GIL: in a thread, the steps during the fit took up
    to 65 ms on a quiet 2-core machine), else a thread."""
    if "fork" in mp.get_all_start_methods():
        return ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="aerolearn-gp-fit")


@dataclass
class _PendingFit:
    """A hyperparameter fit running off the loop on a snapshot of sub-GP1's data, started at
    ``perf_counter() == started``."""

    future: Future[tuple[list[Hyperparameters], float, dict[str, Any], list[str]]]
    A: np.ndarray
    Y: np.ndarray
    T: np.ndarray
    started: float


def _bmv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product: (b, n, m) x (b, m) -> (b, n)."""
    return np.matmul(M, v[..., None])[..., 0]


class DisturbanceMixture:
    """Long-short-term-memory GP mixture of §5.4.1 for ``n_axes`` independent axes.

    Feed it one scalar target per axis per sample with :meth:`add`; the input of sample ``k`` is
    ``a_k = [xi_{k-1}, dxi_{k-1}, ..., xi_{k-L}, dxi_{k-L}]`` built from the axis's own past
    targets (``dxi_k = xi_k - xi_{k-1}``). Until ``long_s`` seconds of samples exist and the
    hyperparameter fit on them has arrived (``fit_latency_s`` later, see the module docstring) the
    mixture is not :attr:`ready` and predicts zero (the nominal model). The axes share the sample
    times, so every array is stacked over the axes and one NumPy call serves all of them.

    Merged-GP algebra (per axis): with sub-GP1's ``K11^-1`` (from its Cholesky factor, computed
    once), the window rows ``C = K21 K11^-1`` and the Schur complement ``S = K22 + D_jit - C K12``,
    ``beta2 = S^-1 (y2 - C y1)``, ``beta1 = K11^-1 y1 - C^T beta2`` and the variance (5.12) is
    ``k** - k1^T K11^-1 k1 - r^T S^-1 r`` with ``r = k2 - C k1``. ``S^-1`` lives on the window's
    ring-buffer slots (identity on empty slots) and changes by one rank-one downdate (the slot's
    old sample) and one rank-one update (the new one) per sample.

    Parameters
    ----------
    config : :class:`MixtureConfig`
    n_axes : number of independent GPs (3: x, y, z)
    dt : sample interval, s
    """

    def __init__(self, config: MixtureConfig | None = None, n_axes: int = 3, dt: float = 0.02):
        self.config = config or MixtureConfig()
        require(n_axes >= 1, "n_axes", "must be >= 1")
        require(dt > 0, "dt", "must be positive (s)")
        self.n_axes, self.dt = n_axes, dt
        self.dim = 2 * self.config.lags
        self._jitter = np.asarray(self.config.jitter, float)  # the ladder, for the compiled path
        if self.config.compiled and self.config.kernel is KernelKind.SE:
            gp_native.available()  # compile the C kernels now, not in the step that needs them
        _threadpools()  # and find the BLAS pools now, not in the first refresh
        self._fit: _PendingFit | None = None
        #: the fit's latency is its measured wall time (the runner's REALTIME timing)
        self.fit_realtime = False
        self.reset()

    # ------------------------------------------------------------------ bookkeeping
    def reset(self) -> None:
        """Forget all data, hyperparameters and counters (a fit still running is waited for and
        dropped: no thread outlives the flight it was started in)."""
        self._drop_fit()
        #: simulated time the background fit started and its result was used, s (None: not yet)
        self.fit_started_s: float | None = None
        self.fit_arrived_s: float | None = None
        #: ms the last :meth:`add` was blocked joining the background fit (not computation)
        self.last_wait_ms = 0.0
        #: the last ``lags + 2`` targets (n_axes,), oldest first; the last ``_nh`` rows are filled
        self._H = np.zeros((self.config.lags + 2, self.n_axes))
        self._nh = 0
        self._t_last: float | None = None  # time of the last target, s
        self._long_A: list[np.ndarray] = []
        self._long_y: list[np.ndarray] = []
        self._long_t: list[float] = []
        self._t0: float | None = None
        self.hypers: list[Hyperparameters] | None = None
        self._native: gp_native.NativeMixture | None = None
        self._slot = 0
        self._since_refresh = 0
        self._refresh_pending: list[int] = []  # axes whose exact refresh is due, one per sample
        self.fallback_count = 0
        self.jitter_count = 0
        self.n_samples = 0

    @property
    def ready(self) -> bool:
        """Whether sub-GP1 is built (predictions are learned, not the nominal zero)."""
        return self.hypers is not None

    @property
    def healthy(self) -> np.ndarray:
        """Per axis: whether it predicts (False: fell back to the nominal model)."""
        if self.hypers is None:
            return np.zeros(self.n_axes, bool)
        return self._healthy.copy()

    def features(self, hist: np.ndarray | None = None) -> np.ndarray | None:
        """Input ``a`` (n_axes, D) for the *next* target from the last ``L + 1`` targets."""
        L = self.config.lags
        if hist is None and self._nh < L + 1:
            return None
        H = np.asarray(self._H[-(L + 1) :] if hist is None else hist, float)
        if H.shape[0] < L + 1:
            return None
        xi = H[::-1]  # newest first
        d = xi[:-1] - xi[1:]
        out = np.empty((self.n_axes, self.dim))
        out[:, 0::2] = xi[:L].T
        out[:, 1::2] = d[:L].T
        return out

    def _fail(self, axis: int, why: str) -> None:
        """Axis ``axis`` falls back to the nominal model: warn, count, zero its weights."""
        if not self._healthy[axis]:
            return
        self._healthy[axis] = False
        self._beta[axis] = 0.0
        self.fallback_count += 1
        warnings.warn(
            f"GP axis {axis}: {why}; falling back to the nominal model "
            f"(fallback #{self.fallback_count})",
            GpNumericalWarning,
            stacklevel=3,
        )

    # ------------------------------------------------------------------ data
    def add(self, t: float, xi: np.ndarray) -> None:
        """Fold in the targets ``xi`` (n_axes,) measured at time ``t`` (s).

        Non-finite targets are skipped (they never enter a kernel matrix).
        """
        self.last_wait_ms = 0.0
        xi = np.asarray(xi, float).reshape(self.n_axes)
        nat, c = self._native, self.config
        if (
            nat is not None
            and self._nh == self._H.shape[0]
            and not self._refresh_pending
            and not (c.refresh_every > 0 and self._since_refresh + 1 >= c.refresh_every)
        ):
            self._native_add(nat, float(t), xi)
            return
        if not np.all(np.isfinite(xi)):
            return
        a = self.features()
        H = self._H
        H[:-1] = H[1:]
        H[-1] = xi
        self._nh = min(self._nh + 1, H.shape[0])
        self._t_last = float(t)
        if a is None:
            return
        self.n_samples += 1
        if self.hypers is None:
            if self._fit is not None:
                self._take_fit(float(t))
                if self.hypers is None:
                    return  # the fit has not arrived: the sample enters neither sub-GP
            else:
                if self._t0 is None:
                    self._t0 = float(t)
                if (self.n_samples - 1) % self.config.long_stride == 0:
                    self._long_A.append(a)
                    self._long_y.append(xi.copy())
                    self._long_t.append(float(t))
                if t - self._t0 >= self.config.long_s - 1e-9:
                    self._start_fit(float(t))
                    self._take_fit(float(t))  # a fit_latency_s of 0: joined at once
                return
        self._window_add(a, xi, float(t))

    def _native_add(self, nat: gp_native.NativeMixture, t: float, xi: np.ndarray) -> None:
        """:meth:`add` of a window sample in one compiled call (no refresh due at it)."""
        j = self._slot
        code, jumps, bad = nat.add(j, xi, t)
        if code == gp_native.SKIPPED:
            return
        self._t_last = t
        self.n_samples += 1
        self._slot = (j + 1) % self.config.window
        self._since_refresh += 1
        if code == gp_native.ADDED:
            self.jitter_count += jumps
            if bad.any():
                for i in np.flatnonzero(bad):
                    self._fail(int(i), "non-finite weights")
            return
        # a pivot no rung of the ladder admits: the step-by-step path (the history is pushed)
        a = self.features(self._H[:-1])
        assert a is not None  # the history is full
        self._window_tail(j, a, xi, t)

    def _start_fit(self, t: float) -> None:
        """Snapshot sub-GP1's data and start the hyperparameter fit off the loop
        (:func:`_fit_executor`)."""
        A = np.stack(self._long_A, axis=1)  # (n_axes, n1, D)
        Y = np.stack(self._long_y, axis=1)  # (n_axes, n1)
        T = np.asarray(self._long_t)
        self._long_A, self._long_y, self._long_t = [], [], []
        pool = _fit_executor()
        started = time.perf_counter()
        future = pool.submit(_fit_all, A, Y, T, self.config, self.dt)
        pool.shutdown(wait=False)  # the worker ends with the fit
        self._fit = _PendingFit(future, A, Y, T, started)
        self.fit_started_s = t

    def _take_fit(self, t: float) -> None:
        """Build sub-GP1 from the background fit once it is due (module docstring)."""
        fit = self._fit
        assert fit is not None and self.fit_started_s is not None
        latency = None if self.fit_realtime else self.config.fit_latency_s
        since = t - self.fit_started_s  # simulated seconds since the fit started
        if latency is None:  # its own wall time, mapped onto simulated time
            if not fit.future.done() and since < time.perf_counter() - fit.started:
                return  # running, and no longer than the simulated time since its start
        elif since < latency - 1e-9:
            return
        t0 = time.perf_counter()
        _, ended, built, caught = fit.future.result()  # blocks only when slower than declared
        self.last_wait_ms = (time.perf_counter() - t0) * 1e3
        if latency is None and since < ended - fit.started:
            return  # done in wall time, but it took longer than the simulated time so far
        self._fit = None
        self._adopt_long_term(built, caught)
        self.fit_arrived_s = t

    def _adopt_long_term(self, built: dict[str, Any], caught: list[str]) -> None:
        """Take the sub-GP1 that the off-loop job built (no factorization in the control step),
        with its fallback and jitter counts and its warnings, and bind the compiled kernels."""
        for name in _LONG_TERM:
            setattr(self, name, built[name])
        self.fallback_count += built["fallback_count"]
        self.jitter_count += built["jitter_count"]
        for msg in caught:
            warnings.warn(msg, GpNumericalWarning, stacklevel=3)
        self._native = self._bind_native()

    def _drop_fit(self) -> None:
        """Wait for a running background fit and forget it."""
        fit, self._fit = self._fit, None
        if fit is not None and not fit.future.cancel():
            # the flight it belonged to is over; nothing uses its result or its error
            with contextlib.suppress(Exception):
                fit.future.result()

    def set_long_term(
        self,
        hypers: list[Hyperparameters],
        A: np.ndarray,
        Y: np.ndarray,
        T: np.ndarray,
    ) -> None:
        """Build sub-GP1 from data and hyperparameters (no fit; the mixture is ready at once).

        Parameters
        ----------
        hypers : one :class:`Hyperparameters` per axis
        A : (n_axes, n1, D) inputs; Y : (n_axes, n1) targets; T : (n1,) sample times, s
        """
        c, W = self.config, self.config.window
        A = np.asarray(A, float)
        Y = np.asarray(Y, float)
        n_ax, n1, D = A.shape
        require(n_ax == self.n_axes and self.dim == D, "A", "must be (n_axes, n1, 2 lags)")
        require(len(hypers) == n_ax, "hypers", "one per axis")
        self.hypers = list(hypers)
        self._ell2 = np.array([np.asarray(h.lengthscales) ** 2 for h in hypers])
        self._s2 = np.array([h.signal_var for h in hypers])
        self._noise = np.array([h.noise_var for h in hypers])
        self._ppv = np.array([h.pp_var for h in hypers])
        self._per = np.array([h.period for h in hypers])
        self._gam = np.array([h.pp_gamma for h in hypers])
        self._dec = np.array([h.pp_decay for h in hypers])
        self._periodic = bool(np.any(self._ppv > 0))
        self._prior = self._s2 + self._ppv
        self._A1, self._y1, self._t1 = A.copy(), Y.copy(), np.asarray(T, float).copy()
        self._L11inv = np.zeros((n_ax, n1, n1))  # inverse of sub-GP1's Cholesky factor
        self._beta1_0 = np.zeros((n_ax, n1))
        self._A2 = np.zeros((n_ax, W, D))
        self._y2 = np.zeros((n_ax, W))
        self._t2 = np.zeros(W)
        self._C = np.zeros((n_ax, W, n1))
        self._Sinv = np.tile(np.eye(W), (n_ax, 1, 1))
        self._jit2 = np.zeros((n_ax, W))
        self._active = np.zeros(W, bool)
        self._healthy = np.ones(n_ax, bool)
        self._beta = np.zeros((n_ax, n1 + W))
        self._u2 = np.zeros((n_ax, W))  # (C y1) per slot, kept with the slot
        # merged inputs [A, A^2] (for the expected kernel as one matrix-vector product) and times
        self._Aall = np.zeros((n_ax, n1 + W, 2 * D))
        self._Aall[:, :n1, :D] = A * A
        self._Aall[:, :n1, D:] = A
        self._tall = np.concatenate([self._t1, self._t2])
        self._slot = 0
        K = self._kb(A, A, self._t1, self._t1)
        for i, h in enumerate(hypers):
            try:
                L, jit = _cholesky_ladder(K[i] + h.noise_var * np.eye(n1), h, c.jitter, c.pivot_min)
            except GpNumericalError as exc:
                self._fail(i, f"sub-GP1 {exc}")
                continue
            if jit > 0:
                self.jitter_count += 1
            self._L11inv[i] = sla.solve_triangular(L, np.eye(n1), lower=True)
            self._beta1_0[i] = sla.cho_solve((L, True), Y[i])
        self._beta[:, :n1] = self._beta1_0 * self._healthy[:, None]
        self._native = self._bind_native()

    def _bind_native(self) -> gp_native.NativeMixture | None:
        """The compiled kernels over this mixture's arrays, or None (NumPy reference path)."""
        if not self.config.compiled or self._periodic or not gp_native.available():
            return None
        arrays = {
            "A1": self._A1,
            "A2": self._A2,
            "L11inv": self._L11inv,
            "C": self._C,
            "Sinv": self._Sinv,
            "y1": self._y1,
            "y2": self._y2,
            "u2": self._u2,
            "jit2": self._jit2,
            "beta1_0": self._beta1_0,
            "beta": self._beta,
            "ell2": self._ell2,
            "s2": self._s2,
            "noise": self._noise,
            "prior": self._prior,
            "active": self._active,
            "healthy": self._healthy,
            "Aall": self._Aall,
            "t2": self._t2,
            "tall": self._tall,
            "H": self._H,
            "jitter": self._jitter,
        }
        dims = (self.n_axes, self._t1.size, self.config.window, self.dim, self.config.lags)
        try:
            return gp_native.NativeMixture(arrays, dims, self.config.pivot_min)
        except SolverError:
            return None

    @contextlib.contextmanager
    def reference_path(self) -> Iterator[DisturbanceMixture]:
        """A block in which the mixture runs on the NumPy reference path (the compiled kernels
        unbound, then bound again to the state the block leaves): to compare the two paths on
        one state. The compiled path keeps only the lower triangle of ``S^-1`` current; it is
        mirrored here first."""
        bound = self._native is not None
        if bound:
            S = self._Sinv
            S[...] = np.tril(S) + np.swapaxes(np.tril(S, -1), 1, 2)
        self._native = None
        try:
            yield self
        finally:
            if bound:
                self._native = self._bind_native()

    @property
    def compiled(self) -> bool:
        """Whether the update and the predictions run in compiled C (see :class:`MixtureConfig`)."""
        return self._native is not None

    def _kb(self, a: np.ndarray, B: np.ndarray, ta, tB, axes=slice(None)) -> np.ndarray:
        """Kernel between ``a`` (n_axes, m, D) or (n_axes, D) and ``B`` (n_axes, n, D); with
        ``axes`` (an index of the axes), ``a`` and ``B`` hold those axes only."""
        single = a.ndim == 2
        a3 = a[:, None, :] if single else a
        ell = np.sqrt(self._ell2[axes])[:, None, :]
        a3, B3 = a3 / ell, B / ell
        d2 = (
            (a3 * a3).sum(-1)[:, :, None]
            + (B3 * B3).sum(-1)[:, None, :]
            - 2.0 * np.matmul(a3, B3.transpose(0, 2, 1))
        )
        K = self._s2[axes][:, None, None] * np.exp(-0.5 * np.maximum(d2, 0.0))
        if self._periodic:
            dt = np.atleast_1d(np.asarray(ta, float))[:, None] - np.asarray(tB, float)[None, :]
            s = np.sin(math.pi * dt[None] / self._per[axes][:, None, None])
            K = K + self._ppv[axes][:, None, None] * np.exp(
                -2.0 * s * s / self._gam[axes][:, None, None] ** 2
                - 0.5 * dt[None] ** 2 / self._dec[axes][:, None, None] ** 2
            )
        return K[:, 0, :] if single else K

    def _window_add(self, a: np.ndarray, xi: np.ndarray, t: float) -> None:
        j = self._slot
        self._slot = (self._slot + 1) % self.config.window
        self._since_refresh += 1
        self._window_tail(j, a, xi, t)

    def _window_tail(self, j: int, a: np.ndarray, xi: np.ndarray, t: float) -> None:
        """Slot ``j``'s old sample leaves, the new one (input ``a``, targets ``xi``, time ``t``)
        enters, a due exact refresh is made, the weights are solved."""
        c = self.config
        if self._active[j]:
            self._downdate(j)
        self._update(j, a, xi, t)
        if c.refresh_every > 0 and self._since_refresh >= c.refresh_every:
            self._since_refresh = 0
            self._refresh_pending = [int(i) for i in np.flatnonzero(self._healthy)]
        if self._refresh_pending:
            # one axis per sample: the three at once took 11-27 ms of a 20 ms period
            self._refresh([self._refresh_pending.pop(0)])
        self._solve_beta()

    def _downdate(self, j: int) -> None:
        """Remove slot ``j`` from every axis's inverse Schur complement (rank-one downdate)."""
        if self._native is not None:
            self._native.downdate(j)
            return
        f = self._Sinv[:, :, j].copy()
        piv = f[:, j].copy()
        piv[~(np.abs(piv) > 0)] = 1.0
        self._Sinv -= f[:, :, None] * (f / piv[:, None])[:, None, :]
        self._Sinv[:, j, :] = 0.0
        self._Sinv[:, :, j] = 0.0
        self._Sinv[:, j, j] = 1.0
        self._active[j] = False
        self._C[:, j] = 0.0
        self._y2[:, j] = 0.0
        self._u2[:, j] = 0.0
        self._jit2[:, j] = 0.0

    def _update(self, j: int, a: np.ndarray, y: np.ndarray, t: float) -> None:
        """Insert a sample into slot ``j`` of every axis (rank-one update of ``S^-1``)."""
        c = self.config
        native = self._native
        if native is not None:
            native.update_pre(j, a)
            sc = native.scratch
            w1, cj, s, b, base = sc["w1"], sc["cj"], sc["s"], sc["b"], sc["base"]
        else:
            k1 = self._kb(a, self._A1, t, self._t1)
            w1 = _bmv(self._L11inv, k1)  # L11^-1 k1: the quadratic form below stays >= 0
            cj = np.matmul(w1[:, None, :], self._L11inv)[:, 0, :]  # K11^-1 k1 = L11^-T w1
            k2 = self._kb(a, self._A2, t, self._t2) * self._active
            s = k2 - _bmv(self._C, k1)
            s[:, j] = 0.0
            b = _bmv(self._Sinv, s)
            b[:, j] = 0.0
        kjj = self._prior + self._noise
        if native is None:
            base = kjj - (w1 * w1).sum(1) - (s * b).sum(1)
        d = np.ones(self.n_axes)
        jit = np.zeros(self.n_axes)
        for i in range(self.n_axes):
            for attempt in range(2):
                if not self._healthy[i]:
                    break
                di = self._ladder(base[i], self._s2[i], kjj[i])
                if di is not None:
                    d[i], jit[i] = di
                    break
                if attempt == 0:
                    # round-off in the updated inverse? recompute it exactly, then try again
                    self._refresh([i])
                    b[i] = self._Sinv[i] @ s[i]
                    b[i, j] = 0.0
                    base[i] = kjj[i] - w1[i] @ w1[i] - s[i] @ b[i]
                else:
                    self._fail(i, f"window pivot {base[i]:.3g} not positive with jitter {c.jitter}")
        n1, D = self._t1.size, self.dim
        if native is not None:
            native.update_apply(j, a, y, d, jit, t)
            return
        ok = self._healthy
        b = b * ok[:, None]
        self._Sinv[:, j, j] = 0.0
        self._Sinv += b[:, :, None] * (b / d[:, None])[:, None, :]
        self._Sinv[:, :, j] = -b / d[:, None]
        self._Sinv[:, j, :] = -b / d[:, None]
        self._Sinv[:, j, j] = 1.0 / d
        self._A2[:, j] = a
        self._y2[:, j] = y * ok
        self._t2[j] = t
        self._C[:, j] = cj * ok[:, None]
        self._u2[:, j] = (cj * self._y1).sum(1) * ok
        self._jit2[:, j] = jit
        self._active[j] = True
        self._Aall[:, n1 + j, :D] = a * a
        self._Aall[:, n1 + j, D:] = a
        self._tall[n1 + j] = t

    def _ladder(self, base: float, s2: float, kjj: float) -> tuple[float, float] | None:
        """The first (pivot, jitter) of the ladder whose pivot is admissible, else None."""
        c = self.config
        for rel in c.jitter:
            d = base + rel * s2
            if np.isfinite(d) and d >= c.pivot_min * kjj:
                if rel > 0:
                    self.jitter_count += 1
                return d, rel * s2
        return None

    def _refresh(self, axes: list[int] | None = None) -> None:
        """Recompute the inverse Schur complement exactly (bounds round-off growth)."""
        with single_thread_blas():
            self._refresh_axes(axes)

    def _refresh_axes(self, axes: list[int] | None) -> None:
        act = np.flatnonzero(self._active)
        idx = np.flatnonzero(self._healthy) if axes is None else np.asarray(axes, dtype=int)
        A2 = self._A2[idx][:, act]
        K22 = self._kb(A2, A2, self._t2[act], self._t2[act], idx)
        K21 = self._kb(A2, self._A1[idx], self._t2[act], self._t1, idx)
        W = self.config.window
        assert self.hypers is not None  # the window exists only after set_long_term
        for k, i in enumerate(idx):
            S = K22[k] + np.diag(self._noise[i] + self._jit2[i, act]) - self._C[i, act] @ K21[k].T
            S = 0.5 * (S + S.T)
            try:
                L, _ = _cholesky_ladder(S, self.hypers[i], (0.0,), self.config.pivot_min)
            except GpNumericalError as exc:
                self._fail(int(i), f"Schur complement {exc}")
                continue
            Sinv = np.eye(W)
            Sinv[np.ix_(act, act)] = sla.cho_solve((L, True), np.eye(act.size))
            self._Sinv[i] = Sinv
        if self._native is not None:
            self._native.invalidate()  # its kept prediction used the old inverse

    def _solve_beta(self) -> None:
        """beta = K~^-1 y of the merged set by block elimination."""
        if self._native is not None:
            bad = self._native.solve_beta()
            for i in np.flatnonzero(bad & self._healthy):
                self._fail(int(i), "non-finite weights")
            return
        b2 = _bmv(self._Sinv, self._y2 - self._u2) * self._active
        b1 = self._beta1_0 - np.matmul(b2[:, None, :], self._C)[:, 0, :]
        n1 = b1.shape[1]
        for i in np.flatnonzero(self._healthy):
            if not (np.all(np.isfinite(b1[i])) and np.all(np.isfinite(b2[i]))):
                self._fail(int(i), "non-finite weights")
        ok = self._healthy[:, None]
        self._beta[:, :n1] = np.where(ok, b1, 0.0)
        self._beta[:, n1:] = np.where(ok, b2, 0.0)

    # ------------------------------------------------------------------ prediction
    def merged_data(self, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The merged data set of ``axis``: inputs, targets, times (s) and per-point jitter."""
        require(self.ready, "axis", "the mixture is not ready")
        act = self._active
        return (
            np.vstack([self._A1[axis], self._A2[axis, act]]),
            np.concatenate([self._y1[axis], self._y2[axis, act]]),
            np.concatenate([self._t1, self._t2[act]]),
            np.concatenate([np.zeros(self._t1.size), self._jit2[axis, act]]),
        )

    def _expected_kernel(self, a: np.ndarray, var: np.ndarray | None, t: float) -> np.ndarray:
        """E[k(a*, a_i)] over the merged points (5.16), a* ~ N(a, diag(var)): (n_axes, n).

        The quadratic form ``sum_d (a_id - a_d)^2 w_d`` is ``[a_i^2, a_i] . [w, -2 a w] + a^2 . w``:
        one batched matrix-vector product over the stored ``[A^2, A]``.
        """
        lam = self._ell2
        w = 1.0 / (lam if var is None else lam + var)
        v = np.concatenate([w, -2.0 * a * w], axis=1)
        e = _bmv(self._Aall, v) + (a * a * w).sum(1)[:, None]
        q = np.exp(-0.5 * np.maximum(e, 0.0))
        c = self._s2 if var is None else self._s2 * np.sqrt(np.prod(lam * w, axis=1))
        q *= c[:, None]
        if self._periodic:
            dt = t - self._tall
            s = np.sin(math.pi * dt[None] / self._per[:, None])
            q += self._ppv[:, None] * np.exp(
                -2.0 * s * s / self._gam[:, None] ** 2
                - 0.5 * dt[None] ** 2 / self._dec[:, None] ** 2
            )
        return q

    def _variance(self, a: np.ndarray, t: float) -> np.ndarray:
        """Latent variance (5.12) per axis at a deterministic input, by the block inverse."""
        k1 = self._kb(a, self._A1, t, self._t1)
        k2 = self._kb(a, self._A2, t, self._t2) * self._active
        r = k2 - _bmv(self._C, k1)
        w1 = _bmv(self._L11inv, k1)
        v = self._prior - (w1 * w1).sum(1) - (r * _bmv(self._Sinv, r)).sum(1)
        return np.maximum(v, 0.0)

    def predict(self, a: np.ndarray | None = None, t: float | None = None):
        """Mean (5.11) and variance (5.12) of the next target per axis: two (n_axes,) arrays.

        ``a`` (n_axes, D) defaults to the features of the latest samples; ``t`` (s) to the
        next sample time. Unhealthy axes and a mixture that is not ready give ``(0, 0)``.
        """
        a = self.features() if a is None else np.asarray(a, float)
        t = (0.0 if self._t_last is None else self._t_last + self.dt) if t is None else float(t)
        if self.hypers is None or a is None:
            return np.zeros(self.n_axes), np.zeros(self.n_axes)
        if self._native is not None and a.shape == (self.n_axes, self.dim):
            mean, var = (v.copy() for v in self._native.predict(a))
        else:
            mean = (self._expected_kernel(a, None, t) * self._beta).sum(1)
            var = self._variance(a, t) * self._healthy
        return self._safe(mean, var)

    def _safe(self, mean: np.ndarray, var: np.ndarray):
        bad = ~(np.isfinite(mean) & np.isfinite(var))
        for i in np.flatnonzero(bad):
            self._fail(int(i), "non-finite prediction")
        mean = np.where(bad | ~self._healthy, 0.0, mean)
        var = np.where(bad | ~self._healthy, 0.0, var)
        return mean, var

    def predict_horizon(self, steps: int, moment_matching: bool = True):
        """Multi-step prediction of the next ``steps`` targets per axis.

        Step 1 is the deterministic prediction (5.11)–(5.12) from the measured history; each later
        step feeds the predicted means back into the input. With ``moment_matching`` the input is
        Gaussian, the fed-back entries having the one-step predictive variance plus the noise
        variance (Δξ entries twice that; diagonal), and the mean is (5.14); without, the naive
        recursion (5.11). The variance reported for every step is the one-step variance (5.12)
        (the thesis also used (5.12) over its window, §5.4.1; recomputing it per step would cost
        O(n^2) each).

        Returns
        -------
        mean, var : (steps, n_axes) arrays, target units and squared (zeros when not ready)
        """
        mean = np.zeros((steps, self.n_axes))
        var = np.zeros((steps, self.n_axes))
        L = self.config.lags
        if self.hypers is None or self._nh < L + 1 or steps < 1:
            return mean, var
        if self._native is not None:
            mean, var, flags = self._native.horizon(self._H[-(L + 1) :], steps, moment_matching)
            if flags:
                for i in range(self.n_axes):
                    if flags >> i & 1:
                        self._fail(i, "non-finite prediction")
            if np.isfinite(mean).all() and self._healthy.all():
                return mean, var
            return self._zero_failed(mean, var)
        H = self._H[-(L + 1) :].copy()
        assert self._t_last is not None  # the history is not empty
        t_next = self._t_last + self.dt
        m0, v0 = self.predict(self.features(H), t_next)
        mean[0] = m0
        var[:] = v0
        vin = v0 + self._noise
        sv = np.zeros((self.n_axes, self.dim))
        for k in range(1, steps):
            H = np.vstack([H[1:], mean[k - 1]])
            a = self.features(H)
            assert a is not None  # H keeps its L + 1 rows
            if moment_matching:
                npred = min(k, L)
                sv[:, 0 : 2 * npred : 2] = vin[:, None]
                sv[:, 1 : 2 * npred : 2] = 2 * vin[:, None]
            q = self._expected_kernel(a, sv if moment_matching else None, t_next + k * self.dt)
            mean[k] = (q * self._beta).sum(1)
        return self._zero_failed(mean, var)

    def _zero_failed(self, mean: np.ndarray, var: np.ndarray):
        """The horizon with the axes that are not finite failed and those that failed zeroed."""
        bad = ~np.isfinite(mean).all(0)
        for i in np.flatnonzero(bad):
            self._fail(int(i), "non-finite horizon prediction")
        mean[:, bad | ~self._healthy] = 0.0
        var[:, bad | ~self._healthy] = 0.0
        return mean, var
