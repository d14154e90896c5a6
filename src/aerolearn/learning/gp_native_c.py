"""The C source of the GP mixture's compiled path (:mod:`aerolearn.learning.gp_native` builds and
binds it; the formulas are those of the NumPy reference in
:mod:`aerolearn.learning.mixture_window`).

Layout: every array is the mixture's own (stacked over the axes, C order); the inverse Schur
complement ``S^-1`` is symmetric and only its lower triangle is read and written here (the
NumPy path, which reads the whole matrix, gets the upper triangle mirrored first:
:meth:`aerolearn.learning.mixture.DisturbanceMixture.reference_path`).
"""

SOURCE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>

/* an AVX2/FMA clone of every hot function beside the baseline one, chosen when the library is
   loaded (GNU ifunc): the same source, vectorized four doubles wide where the CPU has AVX2 */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define HOT __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define HOT
#endif
#define INL static inline __attribute__((always_inline))
/* four doubles (GNU vector extension: one AVX register, two SSE2 ones in the baseline build) */
typedef double v4d __attribute__((vector_size(32)));

typedef struct {
    int na, n1, W, D, L, nj;
    /* the mixture's arrays (NumPy's, read and written in place), stacked over the axes */
    double *A1, *A2, *L11inv, *C, *Sinv, *y1, *y2, *u2, *jit2, *beta1_0, *beta, *ell2, *s2;
    double *noise, *prior, *Aall, *t2, *tall, *H, *jitter;
    unsigned char *active, *healthy;
    double pivot_min;
    /* this binding's own: XT (na, D, n1 + W) the merged inputs dimension-major; the scratch of
       one update, k (na, n1 + W), w1, cj (na, n1), s, b (na, W), base (na,); e (n1 + W),
       f, g, h (W,), an (na, D); and what the last prediction computed at its input pa (na, D):
       pw1 = L11^-1 k1 (na, n1), pww = |pw1|^2 (na,), pr = k2 - C k1 on the active slots and
       pSr = S^-1 pr (na, W), mean1, var1 (na,); pvalid: they are current */
    double *XT, *k, *w1, *cj, *s, *b, *base, *e, *ev, *f, *g, *h, *an;
    double *pa, *pw1, *pww, *pr, *pSr, *mean1, *var1;
    int pvalid;
} gp_ctx;

/* e^x to about one ulp, in arithmetic that vectorizes: x = n ln2 + r, |r| <= ln2 / 2, e^r by
   its Taylor series to degree 13 (truncation below 1e-17), 2^n by the exponent bits. NaN stays
   NaN; below -708 (e^x < 3.3e-308) it returns 0 */
INL double al_exp(double x) {
    const double shift = 0x1.8p52, inv_ln2 = 0x1.71547652b82fep0;
    const double ln2hi = 0x1.62e42fefa3800p-1, ln2lo = 0x1.ef35793c76730p-45;
    double xc = x < -708.0 ? -708.0 : x;
    xc = xc > 708.0 ? 708.0 : xc;
    double kd = xc * inv_ln2 + shift;
    uint64_t ki;
    memcpy(&ki, &kd, 8);
    kd -= shift;
    double r = (xc - kd * ln2hi) - kd * ln2lo;
    double p = 1.0 / 6227020800.0;
    p = p * r + 1.0 / 479001600.0;
    p = p * r + 1.0 / 39916800.0;
    p = p * r + 1.0 / 3628800.0;
    p = p * r + 1.0 / 362880.0;
    p = p * r + 1.0 / 40320.0;
    p = p * r + 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    uint64_t sb = (ki << 52) + ((uint64_t)1023 << 52);
    double sc;
    memcpy(&sc, &sb, 8);
    return x < -708.0 ? 0.0 : p * sc;
}

/* the dot products below sum in 16 independent lanes (4 AVX registers of FMAs in flight, a fixed
   order: the same on every run) and add the lanes pairwise at the end */
#define LANES 16
INL double lanes_sum(const double *acc) {
    double s8[8];
    for (int u = 0; u < 8; ++u) s8[u] = acc[u] + acc[u + 8];
    return ((s8[0] + s8[4]) + (s8[2] + s8[6])) + ((s8[1] + s8[5]) + (s8[3] + s8[7]));
}

INL double dotn(const double *restrict x, const double *restrict y, int n) {
    double acc[LANES] = {0.0};
    int q = 0;
    for (; q + LANES <= n; q += LANES)
        for (int u = 0; u < LANES; ++u) acc[u] += x[q + u] * y[q + u];
    double tail = 0.0;
    for (; q < n; ++q) tail += x[q] * y[q];
    return lanes_sum(acc) + tail;
}

/* row . x, and y += xr row (n entries): one read of row for both */
INL double dot_axpy(const double *restrict row, const double *restrict x, double *restrict y,
                    double xr, int n) {
    double acc[LANES] = {0.0};
    int q = 0;
    for (; q + LANES <= n; q += LANES)
        for (int u = 0; u < LANES; ++u) {
            acc[u] += row[q + u] * x[q + u];
            y[q + u] += xr * row[q + u];
        }
    double tail = 0.0;
    for (; q < n; ++q) {
        tail += row[q] * x[q];
        y[q] += xr * row[q];
    }
    return lanes_sum(acc) + tail;
}

/* the (expected) SE kernel (5.7)/(5.16) of axis i at a (D,) against the merged points p0..p1-1
   (0..n1-1 sub-GP1, n1.. the window slots) into out[p0..p1-1]: cf exp(-1/2 sum_d (x_pd - a_d)^2
   w_d) with w = 1 / (lambda + var), cf = s2 sqrt(prod lambda w) (var NULL: w = 1 / lambda,
   cf = s2) */
INL void kvec(const gp_ctx *c, int i, const double *a, const double *var, int p0, int p1,
              double *restrict out) {
    int D = c->D, n = c->n1 + c->W;
    const double *ell2 = c->ell2 + (long)i * D, *XT = c->XT + (long)i * D * n;
    double w[64], cf = c->s2[i], prod = 1.0;
    for (int d = 0; d < D; ++d) {
        double lam = ell2[d];
        w[d] = var ? 1.0 / (lam + var[d]) : 1.0 / lam;
        prod *= lam * w[d];
    }
    if (var) cf *= sqrt(prod);
    double *restrict e = c->e;
    int p = p0;
    for (; p + 8 <= p1; p += 8) { /* 8 points at a time, their sums kept in registers */
        v4d acc0 = {0.0, 0.0, 0.0, 0.0}, acc1 = acc0;
        for (int d = 0; d < D; ++d) {
            const double *x = XT + (long)d * n + p;
            v4d x0, x1;
            memcpy(&x0, x, sizeof x0);
            memcpy(&x1, x + 4, sizeof x1);
            double ad = a[d], wd = w[d];
            v4d z0 = x0 - ad, z1 = x1 - ad;
            acc0 += z0 * z0 * wd;
            acc1 += z1 * z1 * wd;
        }
        memcpy(e + p, &acc0, sizeof acc0);
        memcpy(e + p + 4, &acc1, sizeof acc1);
    }
    for (; p < p1; ++p) {
        double acc = 0.0;
        for (int d = 0; d < D; ++d) {
            double z = XT[(long)d * n + p] - a[d];
            acc += z * z * w[d];
        }
        e[p] = acc;
    }
    for (p = p0; p < p1; ++p) out[p] = cf * al_exp(-0.5 * e[p]);
}

/* y = S x for a symmetric S (W, W) of which only the lower triangle is read */
INL void sym_mv(const double *S, int W, const double *restrict x, double *restrict y) {
    for (int r = 0; r < W; ++r) y[r] = 0.0;
    for (int r = 0; r < W; ++r) {
        const double *restrict row = S + (long)r * W;
        double xr = x[r];
        y[r] += dot_axpy(row, x, y, xr, r) + row[r] * xr;
    }
}

/* one pass over the lower-triangular L (n1, n1): w = L k (and |w|^2 into *ww); with wold,
   cj = L^T wold too */
INL void lpass(const double *L, int n1, const double *restrict k, double *restrict w, double *ww,
               const double *restrict wold, double *restrict cj) {
    double acc2 = 0.0;
    if (wold)
        for (int q = 0; q < n1; ++q) cj[q] = 0.0;
    for (int r = 0; r < n1; ++r) {
        const double *restrict row = L + (long)r * n1;
        double acc = wold ? dot_axpy(row, k, cj, wold[r], r + 1) : dotn(row, k, r + 1);
        w[r] = acc;
        acc2 += acc * acc;
    }
    *ww = acc2;
}

/* the features (na, D) for the target after the L + 1 targets H0 (L + 1, na), oldest first:
   newest first, the value and its difference to the one before */
INL void features(int na, int L, const double *H0, double *a) {
    int D = 2 * L;
    for (int i = 0; i < na; ++i)
        for (int l = 0; l < L; ++l) {
            double x = H0[(L - l) * na + i], xo = H0[(L - l - 1) * na + i];
            a[(long)i * D + 2 * l] = x;
            a[(long)i * D + 2 * l + 1] = x - xo;
        }
}

/* the one-step prediction quantities of axis i at a (D,): kernel k (n1 + W) into c->k,
   pw1, pww, pr, pSr; mean (5.11) and latent variance (5.12) into mean1, var1 */
INL void predict_axis(gp_ctx *c, int i, const double *a) {
    int n1 = c->n1, W = c->W, n = n1 + W;
    double *k = c->k + (long)i * n, *w1 = c->pw1 + (long)i * n1;
    double *r = c->pr + (long)i * W, *t = c->pSr + (long)i * W;
    const double *Li = c->L11inv + (long)i * n1 * n1, *Ci = c->C + (long)i * W * n1;
    const double *Si = c->Sinv + (long)i * W * W, *beta = c->beta + (long)i * n;
    kvec(c, i, a, 0, 0, n, k);
    double m = dotn(k, beta, n1), ww;
    for (int p = 0; p < W; ++p)
        if (c->active[p]) m += k[n1 + p] * beta[n1 + p];
    lpass(Li, n1, k, w1, &ww, 0, 0);
    c->pww[i] = ww;
    for (int p = 0; p < W; ++p)
        r[p] = c->active[p] ? k[n1 + p] - dotn(Ci + (long)p * n1, k, n1) : 0.0;
    sym_mv(Si, W, r, t);
    double v = c->prior[i] - ww - dotn(r, t, W);
    c->mean1[i] = m;
    c->var1[i] = c->healthy[i] ? (v > 0.0 ? v : 0.0) : 0.0;
}

/* the one-step prediction at a (na, D) of every axis: mean1, var1; its quantities are kept for
   the update of the sample that will have this input */
HOT void gp_predict(gp_ctx *c, const double *a) {
    for (int i = 0; i < c->na; ++i) predict_axis(c, i, a + (long)i * c->D);
    memcpy(c->pa, a, sizeof(double) * c->na * c->D);
    c->pvalid = 1;
}

void gp_invalidate(gp_ctx *c) { c->pvalid = 0; }

/* gp_predict unless the last prediction was at this very input (and nothing changed since) */
HOT void gp_predict_at(gp_ctx *c, const double *a) {
    if (!(c->pvalid && memcmp(a, c->pa, sizeof(double) * c->na * c->D) == 0)) gp_predict(c, a);
}

/* slot j leaves every axis (rank-one downdate of S^-1, lower triangle) */
HOT void gp_downdate(gp_ctx *c, int j) {
    int W = c->W;
    double *f = c->f, *g = c->g;
    c->pvalid = 0;
    for (int i = 0; i < c->na; ++i) {
        double *S = c->Sinv + (long)i * W * W;
        for (int r = 0; r < W; ++r) f[r] = r >= j ? S[(long)r * W + j] : S[(long)j * W + r];
        double piv = f[j];
        if (!(fabs(piv) > 0)) piv = 1.0;
        for (int q = 0; q < W; ++q) g[q] = f[q] / piv;
        for (int r = 0; r < W; ++r) {
            double fr = f[r];
            double *restrict row = S + (long)r * W;
            for (int q = 0; q <= r; ++q) row[q] -= fr * g[q];
        }
        for (int q = 0; q < j; ++q) S[(long)j * W + q] = 0.0;
        for (int r = j + 1; r < W; ++r) S[(long)r * W + j] = 0.0;
        S[(long)j * W + j] = 1.0;
        memset(c->C + ((long)i * W + j) * c->n1, 0, sizeof(double) * c->n1);
        c->y2[(long)i * W + j] = 0.0;
        c->u2[(long)i * W + j] = 0.0;
        c->jit2[(long)i * W + j] = 0.0;
    }
    c->active[j] = 0;
}

/* a new sample a (na, D) in the (empty) slot j up to the pivots: k1 (c->k), w1 = L11^-1 k1,
   cj = L11^-T w1, s = k2 - C k1, b = S^-1 s (entry j zero) and base = k** - |w1|^2 - s.b */
HOT void gp_update_pre(gp_ctx *c, int j, const double *a) {
    int n1 = c->n1, W = c->W, D = c->D, n = n1 + W;
    for (int i = 0; i < c->na; ++i) {
        double *k = c->k + (long)i * n, *w1 = c->w1 + (long)i * n1, *cj = c->cj + (long)i * n1;
        double *s = c->s + (long)i * W, *b = c->b + (long)i * W;
        const double *Ci = c->C + (long)i * W * n1, *Si = c->Sinv + (long)i * W * W;
        double ww;
        kvec(c, i, a + (long)i * D, 0, 0, n, k);
        lpass(c->L11inv + (long)i * n1 * n1, n1, k, w1, &ww, 0, 0);
        /* cj = L^T w1: a second pass, w1 being complete only after the first */
        for (int q = 0; q < n1; ++q) cj[q] = 0.0;
        for (int r = 0; r < n1; ++r) {
            const double *restrict row = c->L11inv + (long)i * n1 * n1 + (long)r * n1;
            double wr = w1[r];
            for (int q = 0; q <= r; ++q) cj[q] += wr * row[q];
        }
        for (int r = 0; r < W; ++r)
            s[r] = (c->active[r] && r != j) ? k[n1 + r] - dotn(Ci + (long)r * n1, k, n1) : 0.0;
        sym_mv(Si, W, s, b);
        b[j] = 0.0;
        c->base[i] = c->prior[i] + c->noise[i] - ww - dotn(s, b, W);
    }
}

/* the state writes of slot j's new sample (after its pivots): inputs, target, C row, u2,
   jitter (per axis, ok: healthy) */
INL void slot_writes(gp_ctx *c, int i, int j, const double *a, double y, double jit, double t) {
    int n1 = c->n1, W = c->W, D = c->D, n = n1 + W;
    double ok = c->healthy[i] ? 1.0 : 0.0;
    const double *ai = a + (long)i * D, *cj = c->cj + (long)i * n1, *y1 = c->y1 + (long)i * n1;
    memcpy(c->A2 + ((long)i * W + j) * D, ai, sizeof(double) * D);
    double *XT = c->XT + (long)i * D * n, *Aall = c->Aall + ((long)i * n + n1 + j) * 2 * D;
    for (int d = 0; d < D; ++d) {
        XT[(long)d * n + n1 + j] = ai[d];
        Aall[d] = ai[d] * ai[d];
        Aall[D + d] = ai[d];
    }
    c->y2[(long)i * W + j] = y * ok;
    double *Cj = c->C + ((long)i * W + j) * n1, u = 0.0;
    for (int q = 0; q < n1; ++q) {
        Cj[q] = cj[q] * ok;
        u += cj[q] * y1[q];
    }
    c->u2[(long)i * W + j] = u * ok;
    c->jit2[(long)i * W + j] = jit;
    if (i == 0) {
        c->t2[j] = t;
        c->tall[n1 + j] = t;
    }
}

/* the sample enters the empty slot j with pivots d (na,) and jitters jit (na,) (rank-one update
   of S^-1, lower triangle); y (na,) targets, t its time, s; an unhealthy axis keeps an empty
   slot */
HOT void gp_update_apply(gp_ctx *c, int j, const double *a, const double *y, const double *d,
                         const double *jit, double t) {
    int W = c->W;
    double *h = c->h;
    c->pvalid = 0;
    for (int i = 0; i < c->na; ++i) {
        double ok = c->healthy[i] ? 1.0 : 0.0;
        double *S = c->Sinv + (long)i * W * W, *b = c->b + (long)i * W;
        double di = d[i];
        for (int r = 0; r < W; ++r) {
            b[r] *= ok;
            h[r] = b[r] / di;
        }
        for (int r = 0; r < W; ++r) {
            if (r == j) continue;
            double br = b[r];
            double *restrict row = S + (long)r * W;
            for (int q = 0; q <= r; ++q) row[q] += br * h[q];
        }
        for (int q = 0; q < j; ++q) S[(long)j * W + q] = -h[q];
        for (int r = j + 1; r < W; ++r) S[(long)r * W + j] = -h[r];
        S[(long)j * W + j] = 1.0 / di;
        slot_writes(c, i, j, a, y[i], jit[i], t);
    }
    c->active[j] = 1;
}

/* beta = K~^-1 y by block elimination for axis i from b2 = S^-1 (y2 - u2) (na, W, masked by
   the active slots); with k1 (n1,) the C pass also gives r = k2 - C k1 into rout (k2 from k).
   Returns whether the weights are finite; an unhealthy axis gets zero weights */
INL int beta_axis(gp_ctx *c, int i, const double *b2, const double *k, double *rout) {
    int n1 = c->n1, W = c->W, n = n1 + W;
    const double *Ci = c->C + (long)i * W * n1, *beta1_0 = c->beta1_0 + (long)i * n1;
    double *beta = c->beta + (long)i * n, *restrict b1 = beta;
    for (int q = 0; q < n1; ++q) b1[q] = beta1_0[q];
    for (int r = 0; r < W; ++r) {
        const double *restrict row = Ci + (long)r * n1;
        if (!c->active[r]) {
            if (rout) rout[r] = 0.0;
            continue;
        }
        double br = b2[r];
        if (rout)
            rout[r] = k[n1 + r] - dot_axpy(row, k, b1, -br, n1);
        else if (br != 0.0)
            for (int q = 0; q < n1; ++q) b1[q] -= br * row[q];
    }
    if (!c->healthy[i]) {
        memset(beta, 0, sizeof(double) * n);
        return 1;
    }
    int finite = 1;
    for (int q = 0; q < n1; ++q) finite &= isfinite(b1[q]) ? 1 : 0;
    for (int r = 0; r < W; ++r) {
        finite &= isfinite(b2[r]) ? 1 : 0;
        beta[n1 + r] = b2[r];
    }
    return finite;
}

/* beta = K~^-1 y by block elimination; bad (na,) gets 1 where an axis's weights are not finite
   (its beta is left to the caller's fall-back) */
HOT void gp_solve_beta(gp_ctx *c, unsigned char *bad) {
    int W = c->W;
    c->pvalid = 0; /* the weights change: the kept one-step mean is stale */
    double *e = c->f, *b2 = c->g;
    for (int i = 0; i < c->na; ++i) {
        const double *y2 = c->y2 + (long)i * W, *u2 = c->u2 + (long)i * W;
        for (int q = 0; q < W; ++q) e[q] = y2[q] - u2[q];
        sym_mv(c->Sinv + (long)i * W * W, W, e, b2);
        for (int r = 0; r < W; ++r)
            if (!c->active[r]) b2[r] = 0.0;
        bad[i] = beta_axis(c, i, b2, 0, 0) ? 0 : 1;
    }
}

/* the first (pivot, jitter) of the ladder whose pivot is admissible; 0 when none */
INL int ladder(const gp_ctx *c, double base, double s2, double kjj, double *d, double *jit,
               int *jcount) {
    for (int q = 0; q < c->nj; ++q) {
        double rel = c->jitter[q], dq = base + rel * s2;
        if (isfinite(dq) && dq >= c->pivot_min * kjj) {
            if (rel > 0) ++*jcount;
            *d = dq;
            *jit = rel * s2;
            return 1;
        }
    }
    return 0;
}

/* One sample, the whole per-sample work in one call: the target row y (na,) at time t (s) is
   appended to the history H (L + 2, na; oldest first) and enters slot j (whose old sample leaves
   first), the weights are solved and the next sample's one-step prediction (mean1, var1) is
   made. The downdate and the update are one pass over S^-1 (the downdated inverse applied to
   the new sample's residual comes from the last prediction's S^-1 r at the same input), which
   also gives S^-1 (y2 - u2); one pass over C gives both beta1 and the next prediction's r.
   Returns 0 when done (*jcount: ladder steps above 0 taken, bad (na,): non-finite weights),
   1 when y is not finite (nothing changed), 2 when an axis's pivot is not admissible on the
   ladder (only H changed: the caller takes the step-by-step path) */
HOT int gp_add(gp_ctx *c, int j, const double *y, double t, int *jcount, unsigned char *bad) {
    int na = c->na, n1 = c->n1, W = c->W, D = c->D, L = c->L, n = n1 + W;
    for (int i = 0; i < na; ++i)
        if (!isfinite(y[i])) return 1;
    memmove(c->H, c->H + na, sizeof(double) * (L + 1) * na);
    memcpy(c->H + (L + 1) * na, y, sizeof(double) * na);
    double a[8 * 64], dv[8], jv[8];
    features(na, L, c->H, a);
    features(na, L, c->H + na, c->an);
    if (!(c->pvalid && memcmp(a, c->pa, sizeof(double) * na * D) == 0)) gp_predict(c, a);
    int had = c->active[j], jc = 0;
    /* the pivots of the new sample against the downdated inverse (nothing written yet) */
    for (int i = 0; i < na; ++i) {
        double *k = c->k + (long)i * n, *w1 = c->w1 + (long)i * n1, *cj = c->cj + (long)i * n1;
        double *s = c->s + (long)i * W, *b = c->b + (long)i * W, *f = c->f;
        const double *pr = c->pr + (long)i * W, *pSr = c->pSr + (long)i * W;
        const double *S = c->Sinv + (long)i * W * W;
        double ww;
        kvec(c, i, c->an + (long)i * D, 0, 0, n1, k); /* the next input against sub-GP1 */
        lpass(c->L11inv + (long)i * n1 * n1, n1, k, w1, &ww, c->pw1 + (long)i * n1, cj);
        c->base[i] = ww; /* kept for the prediction below */
        for (int r = 0; r < W; ++r) s[r] = r == j ? 0.0 : pr[r];
        if (had) {
            for (int r = 0; r < W; ++r) f[r] = r >= j ? S[(long)r * W + j] : S[(long)j * W + r];
            double piv = f[j];
            if (!(fabs(piv) > 0)) piv = 1.0;
            double fs = dotn(f, s, W) / piv, rj = pr[j];
            for (int r = 0; r < W; ++r) b[r] = (pSr[r] - f[r] * rj) - f[r] * fs;
        } else {
            for (int r = 0; r < W; ++r) b[r] = pSr[r];
        }
        b[j] = 0.0;
        double kjj = c->prior[i] + c->noise[i];
        double base = kjj - c->pww[i] - dotn(s, b, W);
        dv[i] = 1.0;
        jv[i] = 0.0;
        if (c->healthy[i] && !ladder(c, base, c->s2[i], kjj, dv + i, jv + i, &jc)) return 2;
    }
    *jcount = jc;
    c->active[j] = 1;
    for (int i = 0; i < na; ++i) {
        double *S = c->Sinv + (long)i * W * W, *b = c->b + (long)i * W;
        double *f = c->f, *g = c->g, *h = c->h, *e = c->ev, *b2 = c->s + (long)i * W;
        double ok = c->healthy[i] ? 1.0 : 0.0, di = dv[i];
        /* f: column j of the old inverse; g = f / its pivot (the downdate's outer product) */
        if (had) {
            for (int r = 0; r < W; ++r) f[r] = r >= j ? S[(long)r * W + j] : S[(long)j * W + r];
            double piv = f[j];
            if (!(fabs(piv) > 0)) piv = 1.0;
            for (int q = 0; q < W; ++q) g[q] = f[q] / piv;
        } else {
            for (int q = 0; q < W; ++q) f[q] = g[q] = 0.0;
        }
        for (int r = 0; r < W; ++r) {
            b[r] *= ok;
            h[r] = b[r] / di;
        }
        slot_writes(c, i, j, a, y[i], jv[i], t);
        const double *y2 = c->y2 + (long)i * W, *u2 = c->u2 + (long)i * W;
        for (int q = 0; q < W; ++q) e[q] = y2[q] - u2[q];
        /* S^-1 <- S^-1 - f g^T + b h^T off row and column j, which become -h and 1 / d; and
           b2 = S^-1 e with the new inverse, row by row as it is written */
        for (int q = 0; q < W; ++q) b2[q] = 0.0;
        for (int r = 0; r < W; ++r) {
            double *restrict row = S + (long)r * W;
            if (r == j) {
                for (int q = 0; q < j; ++q) row[q] = -h[q];
                row[j] = 1.0 / di;
            } else {
                double fr = f[r], br = b[r];
                for (int q = 0; q <= r; ++q) row[q] = (row[q] - fr * g[q]) + br * h[q];
                if (j < r) row[j] = -h[r];
            }
            double er = e[r];
            b2[r] += dot_axpy(row, e, b2, er, r) + row[r] * er;
        }
        for (int r = 0; r < W; ++r)
            if (!c->active[r]) b2[r] = 0.0;
        /* the next input against the window (slot j holds the new sample now) */
        double *k = c->k + (long)i * n, *pr = c->pr + (long)i * W, *t2 = c->pSr + (long)i * W;
        kvec(c, i, c->an + (long)i * D, 0, n1, n, k);
        bad[i] = beta_axis(c, i, b2, k, pr) ? 0 : 1;
        const double *beta = c->beta + (long)i * n;
        double m = dotn(k, beta, n1);
        for (int p = 0; p < W; ++p)
            if (c->active[p]) m += k[n1 + p] * beta[n1 + p];
        sym_mv(S, W, pr, t2);
        double ww = c->base[i], v = c->prior[i] - ww - dotn(pr, t2, W);
        memcpy(c->pw1 + (long)i * n1, c->w1 + (long)i * n1, sizeof(double) * n1);
        c->pww[i] = ww;
        c->mean1[i] = m;
        c->var1[i] = c->healthy[i] ? (v > 0.0 ? v : 0.0) : 0.0;
    }
    memcpy(c->pa, c->an, sizeof(double) * na * D);
    c->pvalid = 1;
    return 0;
}

/* Horizon of predict_horizon: step 0 the one-step prediction (5.11)-(5.12) at the features of
   H0 (L + 1, na; oldest first) (kept from the last prediction at that input, else made), each
   later step the mean (5.14) at the fed-back means, the fed-back entries Gaussian with the
   one-step variance plus the noise (differences twice that; mm 0: deterministic (5.11));
   mean, var (steps, na). Returns a bit per axis whose one-step mean or variance is not finite */
HOT int gp_horizon(gp_ctx *c, const double *H0, int steps, int mm, double *mean, double *var) {
    int na = c->na, L = c->L, D = c->D, n = c->n1 + c->W;
    double H[(16 + 1) * 8], a[8 * 64], sv[64], vin[8];
    features(na, L, H0, a);
    if (!(c->pvalid && memcmp(a, c->pa, sizeof(double) * na * D) == 0)) gp_predict(c, a);
    int flags = 0;
    for (int i = 0; i < na; ++i) {
        double m0 = c->mean1[i], v0 = c->var1[i];
        if (!(isfinite(m0) && isfinite(v0))) {
            flags |= 1 << i;
            m0 = v0 = 0.0;
        }
        mean[i] = m0;
        for (int k = 0; k < steps; ++k) var[(long)k * na + i] = v0;
        vin[i] = v0 + c->noise[i];
    }
    memcpy(H, H0, sizeof(double) * (L + 1) * na);
    double *q = c->k; /* scratch: the expected kernel row of one axis */
    for (int k = 1; k < steps; ++k) {
        memmove(H, H + na, sizeof(double) * L * na);
        for (int i = 0; i < na; ++i) H[L * na + i] = mean[(long)(k - 1) * na + i];
        int npred = k < L ? k : L;
        features(na, L, H, a);
        for (int i = 0; i < na; ++i) {
            for (int d = 0; d < D; ++d) sv[d] = 0.0;
            for (int l = 0; l < npred; ++l) {
                sv[2 * l] = vin[i];
                sv[2 * l + 1] = 2 * vin[i];
            }
            kvec(c, i, a + (long)i * D, mm ? sv : 0, 0, n, q);
            mean[(long)k * na + i] = dotn(q, c->beta + (long)i * n, n);
        }
    }
    return flags;
}
"""
