"""Compiled path of the GP mixture's hot loop (:class:`aerolearn.learning.mixture.DisturbanceMixture`).

The per-sample work of the mixture — the rank-one downdate and update of every axis's inverse
Schur complement, the weights by block elimination, the one-step prediction (5.11)–(5.12) and the
moment-matched horizon recursion (5.14) — written once more in C (:mod:`aerolearn.learning.gp_native_c`)
over the mixture's own NumPy arrays (no copies: the C code reads and writes them in place),
batched over the axes and the horizon steps. The formulas are those of the NumPy reference in
:mod:`aerolearn.learning.mixture_window`; what differs is rounding only:

* the quadratic forms of the SE kernel are summed as ``sum_d (a_d - b_d)^2 / l_d^2`` instead of
  NumPy's expanded ``|a|^2 + |b|^2 - 2 a.b`` (more accurate), and ``exp`` is the library's own
  (:c:func:`al_exp`: a degree-13 series after ``x = n ln2 + r``, about one ulp; 0 below ``-708``),
  written so that the compiler vectorizes it: the horizon's 15 steps evaluate about 20,000
  kernels per control step;
* one sample is one call (:meth:`NativeMixture.add`): the history is pushed, the old sample's
  downdate and the new one's update of ``S^-1`` are one pass over it (the downdated inverse
  applied to the new sample's residual follows, in ``O(W)``, from the last prediction's ``S^-1 r``
  at the same input: the prediction of step ``k`` is made at the input of sample ``k + 1``), the
  same pass gives ``S^-1 (y2 - u2)``, one pass over ``C`` gives both ``beta1 = K11^-1 y1 - C^T
  beta2`` and the next prediction's ``r = k2 - C k1``, one over ``L11^-1`` both ``K11^-1 k1`` of
  the new sample and ``L11^-1 k1`` of the next input; and the next one-step prediction is made
  then and kept (``S^-1`` is read three times per sample instead of six, ``C`` once instead of
  twice, ``L11^-1`` once instead of three times);
* ``S^-1`` is symmetric and only its lower triangle is kept current (half the memory traffic);
  :meth:`aerolearn.learning.mixture.DisturbanceMixture.reference_path` mirrors it for the NumPy path;
* the hot functions are built twice, for the baseline x86-64 and for AVX2/FMA, and the loader
  picks the CPU's (GNU ``target_clones``; other platforms get the baseline build only).

``tests/unit/test_gp_native.py`` checks that both paths agree to 1e-9 over long runs. The
decisions are those of the reference: the jitter ladder (in C on the fast path; a pivot that no
rung admits returns the sample to the step-by-step path, where Python recomputes the inverse
exactly and retries), the exact refresh and the fall-back of an axis stay in Python, and the
pseudo-periodic kernel has no compiled path.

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
from aerolearn.learning.gp_native_c import SOURCE

#: no reassociation (the dot products' order is written out in their 16 lanes, and ``al_exp``'s
#: rounding to an integer must stay as written); NaN and inf keep their meaning (no
#: ``-ffinite-math-only``)
_FLAGS = ("-O3", "-fno-math-errno", "-fno-trapping-math")
_LIB: ctypes.CDLL | None = None
_FAILED: str | None = None

#: the limits of the fixed scratch in the C code (lags, axes, input dimension)
MAX_LAGS, MAX_AXES, MAX_DIM = 16, 8, 64

#: :meth:`NativeMixture.add`'s results: done, skipped (a non-finite target), step by step
ADDED, SKIPPED, STEPWISE = 0, 1, 2

_INTS = ("na", "n1", "W", "D", "L", "nj")
#: the mixture's arrays the C code reads and writes (by ``gp_ctx`` field)
SHARED = (
    "A1", "A2", "L11inv", "C", "Sinv", "y1", "y2", "u2", "jit2", "beta1_0", "beta", "ell2", "s2",
    "noise", "prior", "Aall", "t2", "tall", "H", "jitter", "active", "healthy",
)  # fmt: skip
_OWN = (
    "XT", "k", "w1", "cj", "s", "b", "base", "e", "ev", "f", "g", "h", "an",
    "pa", "pw1", "pww", "pr", "pSr", "mean1", "var1",
)  # fmt: skip


class GpCtx(ctypes.Structure):
    """``gp_ctx`` of the C source: dimensions, the addresses of the arrays, the ladder."""

    _fields_ = (
        [(n, ctypes.c_int) for n in _INTS]
        + [(n, ctypes.c_void_p) for n in SHARED]
        + [("pivot_min", ctypes.c_double)]
        + [(n, ctypes.c_void_p) for n in _OWN]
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
    key = hashlib.sha256((SOURCE + " ".join(_FLAGS)).encode()).hexdigest()[:16]
    directory = cache_dir("gp-native", key)
    src = directory / "aerolearn_gp.c"
    if not src.exists():
        tmp = directory / f".gp.{os.getpid()}.c"
        tmp.write_text(SOURCE)
        os.replace(tmp, src)
    try:
        so = compile_shared([src], directory / "aerolearn_gp.so", flags=_FLAGS)
    except SolverError as exc:
        _FAILED = str(exc)
        raise
    lib = ctypes.CDLL(str(so))
    vp, ci, cd = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    for name, args, res in (
        ("gp_downdate", [vp, ci], None),
        ("gp_update_pre", [vp, ci, vp], None),
        ("gp_update_apply", [vp, ci, vp, vp, vp, vp, cd], None),
        ("gp_solve_beta", [vp, vp], None),
        ("gp_predict_at", [vp, vp], None),
        ("gp_invalidate", [vp], None),
        ("gp_add", [vp, ci, vp, cd, vp, vp], ci),
        ("gp_horizon", [vp, vp, ci, ci, vp, vp], ci),
    ):
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = res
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
    arrays : the mixture's C-contiguous arrays by ``gp_ctx`` field name (:data:`SHARED`; float64,
        ``active`` and ``healthy`` bool)
    dims : ``na, n1, W, D, L``
    pivot_min : the smallest admissible pivot (multiple of the total variance); the ladder is
        ``arrays["jitter"]`` (multiples of the signal variance)

    Raises
    ------
    SolverError
        when the library is not built, a limit is exceeded or an array is not as described.
    """

    def __init__(
        self,
        arrays: dict[str, np.ndarray],
        dims: tuple[int, int, int, int, int],
        pivot_min: float,
    ) -> None:
        na, n1, W, D, L = dims
        if L > MAX_LAGS or na > MAX_AXES or D > MAX_DIM or D != 2 * L:
            raise SolverError(f"compiled GP: at most {MAX_LAGS} lags and {MAX_AXES} axes")
        self.lib = library()
        n = n1 + W
        own = {
            "XT": np.ascontiguousarray(
                np.concatenate([arrays["A1"], arrays["A2"]], axis=1).transpose(0, 2, 1)
            ),
            "k": np.zeros((na, n)),
            "w1": np.zeros((na, n1)),
            "cj": np.zeros((na, n1)),
            "s": np.zeros((na, W)),
            "b": np.zeros((na, W)),
            "base": np.zeros(na),
            "e": np.zeros(n),
            "ev": np.zeros(W),
            "f": np.zeros(W),
            "g": np.zeros(W),
            "h": np.zeros(W),
            "an": np.zeros((na, D)),
            "pa": np.zeros((na, D)),
            "pw1": np.zeros((na, n1)),
            "pww": np.zeros(na),
            "pr": np.zeros((na, W)),
            "pSr": np.zeros((na, W)),
            "mean1": np.zeros(na),
            "var1": np.zeros(na),
        }
        #: the update's scratch that the step-by-step path reads (views)
        self.scratch = {k: own[k] for k in ("w1", "cj", "s", "b", "base")}
        self._keep = {k: arrays[k] for k in SHARED} | own  # the addresses stay valid while bound
        ctx = GpCtx()
        ctx.na, ctx.n1, ctx.W, ctx.D, ctx.L = na, n1, W, D, L
        ctx.nj = arrays["jitter"].size
        ctx.pivot_min = float(pivot_min)
        for name, arr in self._keep.items():
            want = np.bool_ if name in ("active", "healthy") else np.float64
            if arr.dtype != want or not arr.flags.c_contiguous:
                raise SolverError(f"compiled GP: {name} must be C-contiguous {want.__name__}")
            setattr(ctx, name, arr.ctypes.data)
        self.ctx = ctx
        self.ptr = ctypes.addressof(ctx)
        self.na, self.dim = na, D
        self._y = np.zeros(na)
        self._jc = np.zeros(1, np.intc)
        self._bad = np.zeros(na, np.bool_)
        self._a = np.zeros((na, D))
        self._v = np.zeros((4, na))  # y, d, jit of the step-by-step update
        self._addr = {
            k: v.ctypes.data for k, v in (("y", self._y), ("jc", self._jc), ("bad", self._bad))
        }
        self._addr["a"] = self._a.ctypes.data
        self._mean1, self._var1 = own["mean1"], own["var1"]

    def add(self, j: int, y: np.ndarray, t: float) -> tuple[int, int, np.ndarray]:
        """Push the targets ``y`` (na,) of time ``t`` (s) into the history and, when they are
        finite, into slot ``j`` with the weights and the next one-step prediction (module
        docstring). Returns the result (:data:`ADDED`, :data:`SKIPPED`: not finite, nothing
        changed, or :data:`STEPWISE`: a pivot needs the step-by-step path, only the history
        changed), the ladder steps above 0 taken and per axis whether its weights came out
        non-finite (a view)."""
        self._y[:] = y
        a = self._addr
        code = self.lib.gp_add(self.ptr, j, a["y"], t, a["jc"], a["bad"])
        return code, int(self._jc[0]), self._bad

    def horizon(self, H0: np.ndarray, steps: int, mm: bool) -> tuple[np.ndarray, np.ndarray, int]:
        """Means and variances (steps, na) of the horizon from the last ``L + 1`` targets ``H0``
        (C-contiguous (L + 1, na), oldest first), and a bit per axis whose one-step (bit ``i``)
        prediction was not finite."""
        mean = np.empty((steps, self.na))
        var = np.empty((steps, self.na))
        flags = self.lib.gp_horizon(
            self.ptr, H0.ctypes.data, steps, int(mm), mean.ctypes.data, var.ctypes.data
        )
        return mean, var, int(flags)

    def downdate(self, j: int) -> None:
        """Slot ``j`` leaves every axis."""
        self.lib.gp_downdate(self.ptr, j)

    def update_pre(self, j: int, a: np.ndarray) -> None:
        """``w1, cj, s, b, base`` of the sample ``a`` (na, D) into the empty slot ``j``
        (:attr:`scratch`)."""
        self._a[:] = a
        self.lib.gp_update_pre(self.ptr, j, self._addr["a"])

    def update_apply(
        self, j: int, a: np.ndarray, y: np.ndarray, d: np.ndarray, jit: np.ndarray, t: float
    ) -> None:
        """The sample (input ``a`` (na, D), targets ``y`` (na,), time ``t``, s) enters slot
        ``j`` with pivots ``d`` and jitters ``jit`` (na,)."""
        self._a[:] = a
        v = self._v
        v[0], v[1], v[2] = y, d, jit
        base = v.ctypes.data
        step = v.strides[0]
        self.lib.gp_update_apply(
            self.ptr, j, self._addr["a"], base, base + step, base + 2 * step, float(t)
        )

    def solve_beta(self) -> np.ndarray:
        """Recompute the weights; returns per axis whether they came out non-finite."""
        self.lib.gp_solve_beta(self.ptr, self._addr["bad"])
        return self._bad

    def predict(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One-step mean and latent variance at ``a`` (na, D) (views of internal buffers; kept
        from the last prediction when it was at this input)."""
        self._a[:] = a
        self.lib.gp_predict_at(self.ptr, self._addr["a"])
        return self._mean1, self._var1

    def invalidate(self) -> None:
        """Forget the kept prediction (after the arrays were changed from Python)."""
        self.lib.gp_invalidate(self.ptr)
