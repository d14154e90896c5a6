"""Compiled path of the GP mixture's hot loop (:class:`aerolearn.learning.gp.DisturbanceMixture`).

The per-sample work of the mixture — the rank-one downdate and update of every axis's inverse
Schur complement, the weights by block elimination, the one-step prediction (5.11)–(5.12) and the
moment-matched horizon recursion (5.14) — written once more in C over the mixture's own NumPy
arrays (no copies: the C code reads and writes them in place), batched over the axes and the
horizon steps. It is a transcription of the NumPy reference in :mod:`aerolearn.learning.gp`
(the same formulas in the same order; the quadratic forms of the SE kernel are summed as
``sum_d (a_d - b_d)^2 / l_d^2`` instead of NumPy's expanded ``|a|^2 + |b|^2 - 2 a.b``, which is
more accurate and differs by rounding only); ``tests/unit/test_gp_native.py`` checks that both
agree to 1e-9 over long runs. The decisions stay in Python: the jitter ladder, the exact
refresh, the fall-back of an axis, the pseudo-periodic kernel (which has no compiled path).

The library is built once into the cache (:func:`aerolearn.cbuild.compile_shared`); without a C
compiler :func:`available` is False and the mixture keeps the NumPy path.
"""

from __future__ import annotations

import ctypes
import hashlib
import os

import numpy as np

from aerolearn.cbuild import cache_dir, compile_shared
from aerolearn.errors import SolverError

_SOURCE = r"""
#include <math.h>
#include <string.h>

typedef struct {
    int na, n1, W, D, L;
    double *A1, *A2, *L11inv, *C, *Sinv, *y1, *y2, *u2, *jit2, *beta1_0, *beta, *ell2, *s2;
    double *noise, *prior;
    unsigned char *active, *healthy;
    /* scratch of one update: (na, n1) k1, w1, cj; (na, W) k2, s, b; (na,) base */
    double *k1, *w1, *cj, *k2, *s, *b, *base;
    /* what gp_predict computed at its input pa (na, D): k1, w1 = L11^-1 k1 (na, n1),
       r = k2 - C k1 on the active slots (na, W), |w1|^2 (na,); the next sample's input is the
       same, and until a slot is filled (gp_update_apply) the update may take them as they are */
    double *pa, *pk1, *pw1, *pr, *pww;
    int pvalid;
} gp_ctx;

/* SE kernel (5.7) of a (D,) against the rows of B (n, D): out (n,) */
static void se_row(const double *a, const double *B, int n, int D, const double *ell2,
                   double s2, double *out) {
    double w[64];
    for (int d = 0; d < D; ++d) w[d] = 1.0 / ell2[d];
    for (int p = 0; p < n; ++p) {
        const double *bp = B + (long)p * D;
        double d2 = 0.0;
        for (int d = 0; d < D; ++d) {
            double e = a[d] - bp[d];
            d2 += e * e * w[d];
        }
        out[p] = s2 * exp(-0.5 * d2);
    }
}

static double dot(const double *x, const double *y, int n) {
    double acc = 0.0;
    for (int q = 0; q < n; ++q) acc += x[q] * y[q];
    return acc;
}

/* slot j leaves every axis (rank-one downdate of S^-1); f: (2 W,) scratch */
void gp_downdate(gp_ctx *c, int j, double *f) {
    int W = c->W;
    double *g = f + W;
    for (int i = 0; i < c->na; ++i) {
        double *S = c->Sinv + (long)i * W * W;
        for (int r = 0; r < W; ++r) f[r] = S[(long)r * W + j];
        double piv = f[j];
        if (!(fabs(piv) > 0)) piv = 1.0;
        for (int q = 0; q < W; ++q) g[q] = f[q] / piv;
        for (int r = 0; r < W; ++r) {
            double fr = f[r];
            double *row = S + (long)r * W;
            for (int q = 0; q < W; ++q) row[q] -= fr * g[q];
        }
        for (int q = 0; q < W; ++q) {
            S[(long)j * W + q] = 0.0;
            S[(long)q * W + j] = 0.0;
        }
        S[(long)j * W + j] = 1.0;
        memset(c->C + ((long)i * W + j) * c->n1, 0, sizeof(double) * c->n1);
        c->y2[(long)i * W + j] = 0.0;
        c->u2[(long)i * W + j] = 0.0;
        c->jit2[(long)i * W + j] = 0.0;
    }
    c->active[j] = 0;
}

/* everything of a new sample a (na, D) in slot j up to the pivots: k1, w1 = L11^-1 k1,
   cj = L11^-T w1, s = k2 - C k1, b = S^-1 s (entry j zero) and base = k** - |w1|^2 - s.b */
void gp_update_pre(gp_ctx *c, int j, const double *a) {
    int n1 = c->n1, W = c->W, D = c->D;
    if (c->pvalid && memcmp(a, c->pa, sizeof(double) * c->na * D) == 0) {
        /* the prediction's kernel rows at this very input: only slot j (just emptied) differs,
           and an empty slot's s is zero either way */
        memcpy(c->k1, c->pk1, sizeof(double) * c->na * n1);
        memcpy(c->w1, c->pw1, sizeof(double) * c->na * n1);
        for (int i = 0; i < c->na; ++i) {
            const double *Li = c->L11inv + (long)i * n1 * n1, *w1 = c->w1 + (long)i * n1;
            const double *Si = c->Sinv + (long)i * W * W, *pr = c->pr + (long)i * W;
            double *cj = c->cj + (long)i * n1, *s = c->s + (long)i * W, *b = c->b + (long)i * W;
            memset(cj, 0, sizeof(double) * n1);
            for (int r = 0; r < n1; ++r) {
                const double *row = Li + (long)r * n1;
                double wr = w1[r];
                for (int q = 0; q <= r; ++q) cj[q] += wr * row[q];
            }
            for (int r = 0; r < W; ++r) s[r] = (c->active[r] && r != j) ? pr[r] : 0.0;
            double sb = 0.0;
            for (int r = 0; r < W; ++r) {
                double acc = dot(Si + (long)r * W, s, W);
                b[r] = r == j ? 0.0 : acc;
                sb += s[r] * b[r];
            }
            c->base[i] = c->prior[i] + c->noise[i] - c->pww[i] - sb;
        }
        return;
    }
    for (int i = 0; i < c->na; ++i) {
        const double *ai = a + (long)i * D, *ell2 = c->ell2 + (long)i * D;
        double *k1 = c->k1 + (long)i * n1, *w1 = c->w1 + (long)i * n1;
        double *cj = c->cj + (long)i * n1, *k2 = c->k2 + (long)i * W;
        double *s = c->s + (long)i * W, *b = c->b + (long)i * W;
        const double *Li = c->L11inv + (long)i * n1 * n1;
        const double *Ci = c->C + (long)i * W * n1, *Si = c->Sinv + (long)i * W * W;
        se_row(ai, c->A1 + (long)i * n1 * D, n1, D, ell2, c->s2[i], k1);
        se_row(ai, c->A2 + (long)i * W * D, W, D, ell2, c->s2[i], k2);
        double ww = 0.0;
        for (int r = 0; r < n1; ++r) { /* L11inv is lower triangular */
            double acc = dot(Li + (long)r * n1, k1, r + 1);
            w1[r] = acc;
            ww += acc * acc;
        }
        memset(cj, 0, sizeof(double) * n1);
        for (int r = 0; r < n1; ++r) {
            const double *row = Li + (long)r * n1;
            double wr = w1[r];
            for (int q = 0; q <= r; ++q) cj[q] += wr * row[q];
        }
        for (int r = 0; r < W; ++r) {
            if (!c->active[r] || r == j) {
                s[r] = 0.0;
                continue;
            }
            s[r] = k2[r] - dot(Ci + (long)r * n1, k1, n1);
        }
        double sb = 0.0;
        for (int r = 0; r < W; ++r) {
            double acc = dot(Si + (long)r * W, s, W);
            b[r] = r == j ? 0.0 : acc;
            sb += s[r] * b[r];
        }
        c->base[i] = c->prior[i] + c->noise[i] - ww - sb;
    }
}

/* the sample enters slot j with pivots d (na,) and jitters jit (na,) (rank-one update of S^-1);
   y (na,) targets; an unhealthy axis keeps an empty slot; g: (W,) scratch */
void gp_update_apply(gp_ctx *c, int j, const double *a, const double *y, const double *d,
                     const double *jit, double *g) {
    int n1 = c->n1, W = c->W, D = c->D;
    c->pvalid = 0; /* slot j changes: the prediction's kernel rows are stale */
    for (int i = 0; i < c->na; ++i) {
        double ok = c->healthy[i] ? 1.0 : 0.0;
        double *S = c->Sinv + (long)i * W * W, *b = c->b + (long)i * W;
        double di = d[i];
        for (int r = 0; r < W; ++r) b[r] *= ok;
        for (int q = 0; q < W; ++q) g[q] = b[q] / di;
        S[(long)j * W + j] = 0.0;
        for (int r = 0; r < W; ++r) {
            double br = b[r];
            double *row = S + (long)r * W;
            for (int q = 0; q < W; ++q) row[q] += br * g[q];
        }
        for (int r = 0; r < W; ++r) {
            double v = -b[r] / di;
            S[(long)r * W + j] = v;
            S[(long)j * W + r] = v;
        }
        S[(long)j * W + j] = 1.0 / di;
        memcpy(c->A2 + ((long)i * W + j) * D, a + (long)i * D, sizeof(double) * D);
        c->y2[(long)i * W + j] = y[i] * ok;
        double *Cj = c->C + ((long)i * W + j) * n1;
        const double *cj = c->cj + (long)i * n1, *y1 = c->y1 + (long)i * n1;
        double u = 0.0;
        for (int q = 0; q < n1; ++q) {
            Cj[q] = cj[q] * ok;
            u += cj[q] * y1[q];
        }
        c->u2[(long)i * W + j] = u * ok;
        c->jit2[(long)i * W + j] = jit[i];
    }
    c->active[j] = 1;
}

/* beta = K~^-1 y by block elimination; b2: (2 W,) scratch; bad (na,) gets 1 where an axis's
   weights are not finite (its beta is left to the caller's fall-back) */
void gp_solve_beta(gp_ctx *c, double *b2, unsigned char *bad) {
    int n1 = c->n1, W = c->W, n = n1 + W;
    for (int i = 0; i < c->na; ++i) {
        const double *Si = c->Sinv + (long)i * W * W, *Ci = c->C + (long)i * W * n1;
        const double *y2 = c->y2 + (long)i * W, *u2 = c->u2 + (long)i * W;
        double *beta = c->beta + (long)i * n, *e = b2 + W;
        for (int q = 0; q < W; ++q) e[q] = y2[q] - u2[q];
        for (int r = 0; r < W; ++r) {
            double acc = 0.0;
            if (c->active[r]) acc = dot(Si + (long)r * W, e, W);
            b2[r] = acc;
        }
        double *b1 = beta;
        const double *beta1_0 = c->beta1_0 + (long)i * n1;
        if (!c->healthy[i]) {
            memset(beta, 0, sizeof(double) * n);
            bad[i] = 0;
            continue;
        }
        for (int q = 0; q < n1; ++q) b1[q] = beta1_0[q];
        for (int r = 0; r < W; ++r) {
            double br = b2[r];
            if (br == 0.0) continue;
            const double *row = Ci + (long)r * n1;
            for (int q = 0; q < n1; ++q) b1[q] -= br * row[q];
        }
        int finite = 1;
        for (int q = 0; q < n1; ++q) finite &= isfinite(b1[q]) ? 1 : 0;
        for (int r = 0; r < W; ++r) {
            finite &= isfinite(b2[r]) ? 1 : 0;
            beta[n1 + r] = b2[r];
        }
        bad[i] = finite ? 0 : 1;
    }
}

/* E[k(a*, a_i)] . beta over the merged points for a* ~ N(a, diag(var)) (5.14), one axis;
   var NULL: deterministic (5.11) */
static double mm_mean(const gp_ctx *c, int i, const double *a, const double *var) {
    int n1 = c->n1, W = c->W, D = c->D;
    const double *ell2 = c->ell2 + (long)i * D, *beta = c->beta + (long)i * (n1 + W);
    double w[64];
    double cf = c->s2[i], prod = 1.0;
    for (int d = 0; d < D; ++d) {
        double lam = ell2[d];
        w[d] = var ? 1.0 / (lam + var[d]) : 1.0 / lam;
        prod *= lam * w[d];
    }
    if (var) cf *= sqrt(prod);
    double m = 0.0;
    const double *A1 = c->A1 + (long)i * n1 * D, *A2 = c->A2 + (long)i * W * D;
    for (int p = 0; p < n1 + W; ++p) {
        double bp = beta[p];
        if (bp == 0.0) continue;
        const double *x = p < n1 ? A1 + (long)p * D : A2 + (long)(p - n1) * D;
        double e = 0.0;
        for (int d = 0; d < D; ++d) {
            double z = x[d] - a[d];
            e += z * z * w[d];
        }
        m += cf * exp(-0.5 * e) * bp;
    }
    return m;
}

/* one-step mean (5.11) and latent variance (5.12) at a (na, D): mean, var (na,);
   uses the k1, w1, k2, s scratch */
void gp_predict(gp_ctx *c, const double *a, double *mean, double *var) {
    int n1 = c->n1, W = c->W, D = c->D;
    for (int i = 0; i < c->na; ++i) {
        const double *ai = a + (long)i * D, *ell2 = c->ell2 + (long)i * D;
        double *k1 = c->pk1 + (long)i * n1, *k2 = c->k2 + (long)i * W, *r = c->pr + (long)i * W;
        double *w1 = c->pw1 + (long)i * n1;
        const double *Li = c->L11inv + (long)i * n1 * n1;
        const double *Ci = c->C + (long)i * W * n1, *Si = c->Sinv + (long)i * W * W;
        const double *beta = c->beta + (long)i * (n1 + W);
        se_row(ai, c->A1 + (long)i * n1 * D, n1, D, ell2, c->s2[i], k1);
        se_row(ai, c->A2 + (long)i * W * D, W, D, ell2, c->s2[i], k2);
        double m = dot(k1, beta, n1); /* (5.11): the weights of empty slots are zero */
        for (int p = 0; p < W; ++p)
            if (c->active[p]) m += k2[p] * beta[n1 + p];
        mean[i] = m;
        double ww = 0.0;
        for (int p = 0; p < n1; ++p) {
            double acc = dot(Li + (long)p * n1, k1, p + 1);
            w1[p] = acc;
            ww += acc * acc;
        }
        c->pww[i] = ww;
        for (int p = 0; p < W; ++p) {
            if (!c->active[p]) {
                r[p] = 0.0;
                continue;
            }
            r[p] = k2[p] - dot(Ci + (long)p * n1, k1, n1);
        }
        double rSr = 0.0;
        for (int p = 0; p < W; ++p)
            if (r[p] != 0.0) rSr += r[p] * dot(Si + (long)p * W, r, W);
        double v = c->prior[i] - ww - rSr;
        var[i] = c->healthy[i] ? (v > 0.0 ? v : 0.0) : 0.0;
    }
    memcpy(c->pa, a, sizeof(double) * c->na * D);
    c->pvalid = 1;
}

/* horizon steps 1..steps-1 of predict_horizon: H (L+1, na) the last targets (oldest first),
   m0 (na,) step 0's mean, vin (na,) the fed-back variance; mean (steps, na) rows 1.. written */
void gp_rollout(gp_ctx *c, const double *H0, const double *m0, const double *vin, int steps,
                int mm, double *mean) {
    int na = c->na, L = c->L, D = c->D;
    double H[(16 + 1) * 8], a[64], sv[64];
    if (L > 16 || na > 8 || D > 64) return;
    memcpy(H, H0, sizeof(double) * (L + 1) * na);
    for (int i = 0; i < na; ++i) mean[i] = m0[i];
    for (int k = 1; k < steps; ++k) {
        memmove(H, H + na, sizeof(double) * L * na);
        for (int i = 0; i < na; ++i) H[L * na + i] = mean[(long)(k - 1) * na + i];
        int npred = k < L ? k : L;
        for (int i = 0; i < na; ++i) {
            for (int l = 0; l < L; ++l) { /* features: newest first, value and difference */
                double x = H[(L - l) * na + i], xo = H[(L - l - 1) * na + i];
                a[2 * l] = x;
                a[2 * l + 1] = x - xo;
            }
            for (int d = 0; d < D; ++d) sv[d] = 0.0;
            for (int l = 0; l < npred; ++l) {
                sv[2 * l] = vin[i];
                sv[2 * l + 1] = 2 * vin[i];
            }
            mean[(long)k * na + i] = mm_mean(c, i, a, mm ? sv : 0);
        }
    }
}
"""

#: reductions may be reordered (vectorized dot products: a different rounding, not a different
#: result beyond it); NaN and inf keep their meaning (no ``-ffinite-math-only``)
_FLAGS = ("-O3", "-fno-math-errno", "-fassociative-math", "-fno-signed-zeros", "-fno-trapping-math")
_LIB: ctypes.CDLL | None = None
_FAILED: str | None = None

#: the limits of the fixed scratch in ``gp_rollout`` (lags, axes, input dimension)
MAX_LAGS, MAX_AXES, MAX_DIM = 16, 8, 64


class GpCtx(ctypes.Structure):
    """``gp_ctx`` of the C source: dimensions and the addresses of the mixture's arrays."""

    _fields_ = (
        [(n, ctypes.c_int) for n in ("na", "n1", "W", "D", "L")]
        + [
            (n, ctypes.c_void_p)
            for n in (
                "A1",
                "A2",
                "L11inv",
                "C",
                "Sinv",
                "y1",
                "y2",
                "u2",
                "jit2",
                "beta1_0",
                "beta",
                "ell2",
                "s2",
                "noise",
                "prior",
                "active",
                "healthy",
                "k1",
                "w1",
                "cj",
                "k2",
                "s",
                "b",
                "base",
                "pa",
                "pk1",
                "pw1",
                "pr",
                "pww",
            )
        ]
        + [("pvalid", ctypes.c_int)]
    )


def library() -> ctypes.CDLL:
    """The compiled library (built once into the cache).

    Raises
    ------
    SolverError
        when there is no C compiler or compiling fails.
    """
    global _LIB, _FAILED
    if _LIB is not None:
        return _LIB
    if _FAILED is not None:
        raise SolverError(_FAILED)
    key = hashlib.sha256(_SOURCE.encode()).hexdigest()[:16]
    directory = cache_dir("gp-native", key)
    src = directory / "aerolearn_gp.c"
    if not src.exists():
        tmp = directory / f".gp.{os.getpid()}.c"
        tmp.write_text(_SOURCE)
        os.replace(tmp, src)
    try:
        so = compile_shared([src], directory / "aerolearn_gp.so", flags=_FLAGS)
    except SolverError as exc:
        _FAILED = str(exc)
        raise
    lib = ctypes.CDLL(str(so))
    vp, ci = ctypes.c_void_p, ctypes.c_int
    for name, args in (
        ("gp_downdate", [vp, ci, vp]),
        ("gp_update_pre", [vp, ci, vp]),
        ("gp_update_apply", [vp, ci, vp, vp, vp, vp, vp]),
        ("gp_solve_beta", [vp, vp, vp]),
        ("gp_predict", [vp, vp, vp, vp]),
        ("gp_rollout", [vp, vp, vp, vp, ci, ci, vp]),
    ):
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = None
    _LIB = lib
    return lib


def available() -> bool:
    """Whether the compiled path can be used (a C compiler built the library)."""
    try:
        library()
    except SolverError:
        return False
    return True


class NativeMixture:
    """The compiled kernels bound to one mixture's arrays (rebind after they are reallocated).

    Parameters
    ----------
    arrays : the mixture's C-contiguous arrays by ``gp_ctx`` field name (float64; ``active`` and
        ``healthy`` bool)
    dims : ``na, n1, W, D, L``
    """

    def __init__(self, arrays: dict[str, np.ndarray], dims: tuple[int, int, int, int, int]):
        na, n1, W, D, L = dims
        if L > MAX_LAGS or na > MAX_AXES or D > MAX_DIM:
            raise SolverError(f"compiled GP: at most {MAX_LAGS} lags and {MAX_AXES} axes")
        self.lib = library()
        self.scratch = {
            "k1": np.zeros((na, n1)),
            "w1": np.zeros((na, n1)),
            "cj": np.zeros((na, n1)),
            "k2": np.zeros((na, W)),
            "s": np.zeros((na, W)),
            "b": np.zeros((na, W)),
            "base": np.zeros(na),
            "pa": np.zeros((na, D)),
            "pk1": np.zeros((na, n1)),
            "pw1": np.zeros((na, n1)),
            "pr": np.zeros((na, W)),
            "pww": np.zeros(na),
        }
        self._keep = dict(arrays) | self.scratch  # the addresses stay valid while bound
        ctx = GpCtx()
        ctx.na, ctx.n1, ctx.W, ctx.D, ctx.L = na, n1, W, D, L
        for name, arr in self._keep.items():
            want = np.bool_ if name in ("active", "healthy") else np.float64
            if arr.dtype != want or not arr.flags.c_contiguous:
                raise SolverError(f"compiled GP: {name} must be C-contiguous {want.__name__}")
            setattr(ctx, name, arr.ctypes.data)
        self.ctx = ctx
        self.ptr = ctypes.c_void_p(ctypes.addressof(ctx))
        self._f = np.zeros(2 * W)
        self._bad = np.zeros(na, np.bool_)
        self._mean1 = np.zeros(na)
        self._var1 = np.zeros(na)

    def downdate(self, j: int) -> None:
        """Slot ``j`` leaves every axis."""
        self.lib.gp_downdate(self.ptr, j, self._f.ctypes.data)

    def update_pre(self, j: int, a: np.ndarray) -> None:
        """``k1, w1, cj, s, b, base`` of the sample ``a`` (na, D) into slot ``j`` (scratch)."""
        ac = np.ascontiguousarray(a, float)  # kept alive across the call
        self.lib.gp_update_pre(self.ptr, j, ac.ctypes.data)

    def update_apply(
        self, j: int, a: np.ndarray, y: np.ndarray, d: np.ndarray, jit: np.ndarray
    ) -> None:
        """The sample enters slot ``j`` with pivots ``d`` and jitters ``jit`` (na,)."""
        args = [np.ascontiguousarray(v, float) for v in (a, y, d, jit)]
        self.lib.gp_update_apply(self.ptr, j, *(v.ctypes.data for v in args), self._f.ctypes.data)

    def solve_beta(self) -> np.ndarray:
        """Recompute the weights; returns per axis whether they came out non-finite."""
        self.lib.gp_solve_beta(self.ptr, self._f.ctypes.data, self._bad.ctypes.data)
        return self._bad

    def predict(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One-step mean and latent variance at ``a`` (na, D) (views of internal buffers)."""
        ac = np.ascontiguousarray(a, float)  # kept alive across the call
        self.lib.gp_predict(
            self.ptr,
            ac.ctypes.data,
            self._mean1.ctypes.data,
            self._var1.ctypes.data,
        )
        return self._mean1, self._var1

    def rollout(
        self, H: np.ndarray, m0: np.ndarray, vin: np.ndarray, steps: int, mm: bool
    ) -> np.ndarray:
        """Means (steps, na) of the horizon recursion from the history ``H`` (L+1, na)."""
        out = np.zeros((steps, self.ctx.na))
        Hc, mc, vc = (np.ascontiguousarray(v, float) for v in (H, m0, vin))
        self.lib.gp_rollout(
            self.ptr,
            Hc.ctypes.data,
            mc.ctypes.data,
            vc.ctypes.data,
            steps,
            int(mm),
            out.ctypes.data,
        )
        return out
