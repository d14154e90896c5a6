"""The merged window of the GP mixture (thesis §5.4.1): the algebra of
:class:`aerolearn.learning.mixture.DisturbanceMixture`, its base class :class:`MergedWindow`.

Sub-GP1 holds the first ``long_s`` seconds, sub-GP2 a sliding window of the last ``window``
samples, merged into one GP with sub-GP1's hyperparameters. A new sample never refactorizes the
merged kernel matrix: sub-GP1's factor is kept, the window enters through the Schur complement
``S = K22 - K21 K11^-1 K12`` whose inverse gets one rank-one *update* (new sample) and one
rank-one *downdate* (oldest sample) per sample, O((n1 + n2) n2) work instead of O((n1 + n2)^3);
an exact recomputation bounds round-off growth (``MixtureConfig.refresh_every``). Each step
runs on the NumPy reference path or on the compiled kernels (:mod:`aerolearn.learning.gp_native`)
where they are bound. Units as in :mod:`aerolearn.learning.gp`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.linalg as sla

import aerolearn.learning.gp_native as gp_native
from aerolearn.learning.gp import (
    GpNumericalError,
    GpNumericalWarning,
    Hyperparameters,
    MixtureConfig,
    _cholesky_ladder,
    single_thread_blas,
)


def _bmv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product: (b, n, m) x (b, m) -> (b, n)."""
    return np.matmul(M, v[..., None])[..., 0]


class MergedWindow:
    """Merged-GP algebra of the mixture (per axis, stacked over the axes; see
    :class:`aerolearn.learning.mixture.DisturbanceMixture`, which sets these arrays up in its
    ``set_long_term``): the window's ring-buffer slots, the inverse Schur complement ``S^-1`` and
    its rank-one updates, the exact refresh, the weights, and the reference path's kernels."""

    config: MixtureConfig
    n_axes: int
    dim: int
    hypers: list[Hyperparameters] | None
    fallback_count: int
    jitter_count: int
    _native: gp_native.NativeMixture | None
    _slot: int
    _since_refresh: int
    _refresh_pending: list[int]
    _healthy: np.ndarray
    _active: np.ndarray
    _ell2: np.ndarray
    _s2: np.ndarray
    _noise: np.ndarray
    _ppv: np.ndarray
    _per: np.ndarray
    _gam: np.ndarray
    _dec: np.ndarray
    _periodic: bool
    _prior: np.ndarray
    _A1: np.ndarray
    _y1: np.ndarray
    _t1: np.ndarray
    _L11inv: np.ndarray
    _beta1_0: np.ndarray
    _A2: np.ndarray
    _y2: np.ndarray
    _t2: np.ndarray
    _C: np.ndarray
    _Sinv: np.ndarray
    _jit2: np.ndarray
    _beta: np.ndarray
    _u2: np.ndarray
    _Aall: np.ndarray
    _tall: np.ndarray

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
