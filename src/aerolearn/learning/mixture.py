"""The long-short-term-memory GP mixture of thesis §5.4.1 (:class:`DisturbanceMixture`).

:class:`DisturbanceMixture` serves several axes at once: sub-GP1 holds the first ``long_s``
seconds (hyperparameters optimized once, off the control loop: see below), sub-GP2 a sliding
window of the last ``window`` samples, merged into one GP with sub-GP1's hyperparameters (the
merged window's algebra: :class:`aerolearn.learning.mixture_window.MergedWindow`; its
configuration :class:`aerolearn.learning.gp.MixtureConfig`).

The hyperparameter fit runs off the control loop. When sub-GP1's ``long_s`` seconds of data are
complete (at ``t_c``, s) the mixture snapshots them and starts
:func:`aerolearn.learning.gp.fit_hyperparameters` and sub-GP1's factorization in a forked child
process (one BLAS thread; a thread where the platform does not fork: in a thread its Python held
the control loop's GIL for tens of ms), and goes on predicting the nominal zero. The job's result
is taken at simulated time ``t_c + fit_latency_s`` (:class:`~aerolearn.learning.gp.MixtureConfig`;
the first :meth:`DisturbanceMixture.add` at or after it joins the job, blocking if it is still
running, and swaps in the sub-GP1 it built): deterministic, whatever the machine. The time
blocked in that join is not the control step's computation:
:attr:`DisturbanceMixture.last_wait_ms` reports it and the GP-NMPC passes it on as
``offloop_wait_ms``, which the runner subtracts from the step's measured time. With
``fit_latency_s = None`` (or :attr:`DisturbanceMixture.fit_realtime`, which the GP-NMPC sets in
the runner's ``REALTIME`` timing) the latency is the fit's own measured wall time ``d`` (from its
start to the job's end): the result is taken at the first sample at or after ``t_c + d``, as
the runner maps a step's measured wall time onto simulated time. A simulation that runs ahead of
the wall clock joins the job once the simulated time since ``t_c`` exceeds the wall time since
the fit started (that wait, too, is off the loop). Not reproducible bit for bit. The samples
that arrive between ``t_c`` and the result enter neither sub-GP (the window starts filling when
sub-GP1 is built, as it did when the fit ran inside the step).

Units as in :mod:`aerolearn.learning.gp`.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg as sla

import aerolearn.learning.gp as gp
import aerolearn.learning.gp_native as gp_native
from aerolearn.config import require
from aerolearn.errors import SolverError
from aerolearn.learning.gp import (
    GpNumericalError,
    GpNumericalWarning,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
    _cholesky_ladder,
    _threadpools,
    single_thread_blas,
)
from aerolearn.learning.mixture_window import MergedWindow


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
                gp.fit_hyperparameters(A[i], Y[i], config.kernel, T, max_samples=config.fit_samples)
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


class DisturbanceMixture(MergedWindow):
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
        gp.preload_fit()  # and scikit-learn, so that the forked fit child never imports it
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
