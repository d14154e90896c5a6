"""The stage-loop shim of the acados backend: C loops over the stages of a generated solver.

One ctypes call per field and RTI phase instead of one per stage (a ctypes call costs about 2 us;
the cascade's three solvers made about 250 of them per 10 ms sample). The C source is compiled
once into the solver cache (:func:`shim`); :class:`Fast` binds it to one generated solver.
"""

from __future__ import annotations

import ctypes
import hashlib

import numpy as np

from aerolearn.atomic import write_text
from aerolearn.cbuild import compile_shared
from aerolearn.errors import BackendUnavailableError, SolverError
from aerolearn.ocp.cache import cache_dir

#: C loops over stages: one ctypes call per field and step instead of one per stage (a ctypes
#: call costs ~2 us; the cascade's three solvers made ~250 of them per 10 ms sample)
_SHIM_SOURCE = r"""
typedef int (*model_set_fn)(void *, void *, void *, int, const char *, void *);
typedef void (*out_fn)(void *, void *, void *, int, const char *, void *);
typedef int (*param_fn)(void *, int, double *, int);

int al_model_set(model_set_fn fn, void *cfg, void *dims, void *in, int k0, int k1,
                 const char *field, double *data, int stride) {
    int status = 0;
    for (int k = k0; k < k1; ++k) {
        int s = fn(cfg, dims, in, k, field, data + (long)(k - k0) * stride);
        if (s && !status) status = s;
    }
    return status;
}

void al_out(out_fn fn, void *cfg, void *dims, void *out, int k0, int k1, const char *field,
            double *data, int stride) {
    for (int k = k0; k < k1; ++k) fn(cfg, dims, out, k, field, data + (long)(k - k0) * stride);
}

int al_params(param_fn fn, void *capsule, int k0, int k1, double *data, int np) {
    int status = 0;
    for (int k = k0; k < k1; ++k) {
        int s = fn(capsule, k, data + (long)(k - k0) * np, np);
        if (s && !status) status = s;
    }
    return status;
}

/* the measured state as both bounds of stage 0 */
int al_x0(model_set_fn fn, void *cfg, void *dims, void *in, double *x0) {
    int s = fn(cfg, dims, in, 0, "lbx", x0);
    int t = fn(cfg, dims, in, 0, "ubx", x0);
    return s ? s : t;
}

/* yref of stage 0 (y0), stages 1..N-1 (rows of y, stride ny) and N (ye) */
int al_yref(model_set_fn fn, void *cfg, void *dims, void *in, int N, double *y0, double *y,
            int ny, double *ye) {
    int status = fn(cfg, dims, in, 0, "yref", y0);
    for (int k = 1; k < N; ++k) {
        int s = fn(cfg, dims, in, k, "yref", y + (long)k * ny);
        if (s && !status) status = s;
    }
    int s = fn(cfg, dims, in, N, "yref", ye);
    return status ? status : s;
}

void al_shift(out_fn get, out_fn set, void *cfg, void *dims, void *out, int n, const char *field,
              double *buf) {
    for (int k = 0; k < n; ++k) {
        get(cfg, dims, out, k + 1, field, buf);
        set(cfg, dims, out, k, field, buf);
    }
}

/* one RTI step's handles and preallocated buffers, so that a phase is a single ctypes call */
typedef void (*opts_set_fn)(void *, void *, const char *, void *);
typedef int (*solve_fn)(void *);
typedef void (*get_fn)(void *, void *, const char *, void *);
typedef struct {
    model_set_fn cost_set, cons_set;
    out_fn out_get;
    param_fn update_params;
    opts_set_fn opts_set;
    solve_fn solve;
    get_fn nlp_get;
    void *cfg, *dims, *in, *out, *opts, *solver, *capsule;
    int N, ny, np, nu;
    double *y0, *y, *ye, *P, *x0, *u0, *times;
} al_ctx;

/* preparation: references and parameters of every stage (when asked), rti_phase 1, time_tot */
int al_prepare(al_ctx *c, int push_ref, int push_param) {
    if (push_ref) al_yref(c->cost_set, c->cfg, c->dims, c->in, c->N, c->y0, c->y, c->ny, c->ye);
    if (push_param) al_params(c->update_params, c->capsule, 0, c->N + 1, c->P, c->np);
    int phase = 1;
    c->opts_set(c->cfg, c->opts, "rti_phase", &phase);
    int status = c->solve(c->capsule);
    c->nlp_get(c->cfg, c->solver, "time_tot", c->times);
    return status;
}

/* the iterate's KKT residuals [stat, eq, ineq, comp] and cost into out[0..4] (what the
   template's get_stats("residuals") and get_cost() evaluate, in one call) */
typedef void (*eval_fn)(void *, void *, void *);
void al_late_stats(al_ctx *c, eval_fn eval_res, eval_fn eval_cost, double *out) {
    eval_res(c->solver, c->in, c->out);
    c->nlp_get(c->cfg, c->solver, "res_stat", out);
    c->nlp_get(c->cfg, c->solver, "res_eq", out + 1);
    c->nlp_get(c->cfg, c->solver, "res_ineq", out + 2);
    c->nlp_get(c->cfg, c->solver, "res_comp", out + 3);
    eval_cost(c->solver, c->in, c->out);
    c->nlp_get(c->cfg, c->solver, "cost_value", out + 4);
}

/* feedback: x0 as both bounds of stage 0 (when asked), rti_phase 2, time_tot, stage 0's u;
   a success (0) or iteration limit (2) whose u is not finite becomes ACADOS_NAN_DETECTED (1) */
int al_feedback(al_ctx *c, int set_x0) {
    if (set_x0) al_x0(c->cons_set, c->cfg, c->dims, c->in, c->x0);
    int phase = 2;
    c->opts_set(c->cfg, c->opts, "rti_phase", &phase);
    int status = c->solve(c->capsule);
    c->nlp_get(c->cfg, c->solver, "time_tot", c->times + 1);
    c->out_get(c->cfg, c->dims, c->out, 0, "u", c->u0);
    if (status == 0 || status == 2) {
        double zero = 0.0;
        for (int i = 0; i < c->nu; ++i) zero += 0.0 * c->u0[i]; /* NaN for inf and NaN */
        if (zero != 0.0) status = 1;
    }
    return status;
}
"""
_SHIM: ctypes.CDLL | None = None


def shim() -> ctypes.CDLL:
    """The compiled stage-loop shim (built once into the cache)."""
    global _SHIM
    if _SHIM is None:
        key = hashlib.sha256(_SHIM_SOURCE.encode()).hexdigest()[:16]
        directory = cache_dir("acados-shim", key)
        src = directory / "aerolearn_acados_shim.c"
        if not src.exists():
            write_text(src, _SHIM_SOURCE)
        try:
            so = compile_shared([src], directory / "aerolearn_acados_shim.so")
        except SolverError as exc:
            raise BackendUnavailableError(f"acados backend: {exc}") from exc
        lib = ctypes.CDLL(str(so))
        vp, ci, cp = ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p
        lib.al_model_set.argtypes = [vp, vp, vp, vp, ci, ci, cp, vp, ci]
        lib.al_out.argtypes = [vp, vp, vp, vp, ci, ci, cp, vp, ci]
        lib.al_out.restype = None
        lib.al_params.argtypes = [vp, vp, ci, ci, vp, ci]
        lib.al_shift.argtypes = [vp, vp, vp, vp, vp, ci, cp, vp]
        lib.al_shift.restype = None
        lib.al_x0.argtypes = [vp, vp, vp, vp, vp]
        lib.al_yref.argtypes = [vp, vp, vp, vp, ci, vp, vp, ci, vp]
        lib.al_prepare.argtypes = [vp, ci, ci]
        lib.al_feedback.argtypes = [vp, ci]
        lib.al_late_stats.argtypes = [vp, vp, vp, vp]
        lib.al_late_stats.restype = None
        _SHIM = lib
    return _SHIM


def _ptr(fn) -> int:
    address = ctypes.cast(fn, ctypes.c_void_p).value
    assert address is not None  # a resolved symbol is never NULL (a missing one raises on lookup)
    return int(address)


def _address(value) -> int | None:
    """An address handed out by the template (an int or a ``c_void_p``) as an int."""
    if isinstance(value, ctypes.c_void_p):
        return value.value
    return None if value is None else int(value)


class _Ctx(ctypes.Structure):
    """``al_ctx`` of the shim: the handles and buffers of one solver's RTI phases."""

    _fields_ = (
        [
            (name, ctypes.c_void_p)
            for name in (
                "cost_set",
                "cons_set",
                "out_get",
                "update_params",
                "opts_set",
                "solve",
                "nlp_get",
                "cfg",
                "dims",
                "inp",
                "out",
                "opts",
                "solver",
                "capsule",
            )
        ]
        + [
            ("N", ctypes.c_int),
            ("ny", ctypes.c_int),
            ("np", ctypes.c_int),
            ("nu", ctypes.c_int),
        ]
        + [(name, ctypes.c_void_p) for name in ("y0", "y", "ye", "P", "x0", "u0", "times")]
    )


class Fast:
    """Direct calls into the generated solver through the stage-loop shim (the template's
    per-stage ``set`` costs ~10 us a call)."""

    def __init__(self, solver, model_name: str) -> None:
        self.lib = lib = ctypes.CDLL(solver.shared_lib_name)
        self.shim = shim()
        self.cfg, self.dims = solver.nlp_config, solver.nlp_dims
        self.out_set = _ptr(lib.ocp_nlp_out_set)
        self.out_get = _ptr(lib.ocp_nlp_out_get)
        self.cost_set = _ptr(lib.ocp_nlp_cost_model_set)
        self.cons_set = _ptr(lib.ocp_nlp_constraints_model_set)
        self.update_params = _ptr(getattr(lib, f"{model_name}_acados_update_params"))
        self.opts_set = lib.ocp_nlp_solver_opts_set
        self.opts_set.argtypes = [ctypes.c_void_p] * 2 + [ctypes.c_char_p, ctypes.c_void_p]
        self.solve_fn = getattr(lib, f"{model_name}_acados_solve")
        self.solve_fn.argtypes = [ctypes.c_void_p]
        self.solve_fn.restype = ctypes.c_int
        self.out, self.inp, self.opts, self.capsule = (
            solver.nlp_out,
            solver.nlp_in,
            solver.nlp_opts,
            solver.capsule,
        )
        self.nlp_get = _ptr(lib.ocp_nlp_get)
        self.eval_res = _ptr(lib.ocp_nlp_eval_residuals)
        self.eval_cost = _ptr(lib.ocp_nlp_eval_cost)
        self.solver = solver.nlp_solver
        self.ctx: _Ctx | None = None
        self._ctx_ptr: ctypes.c_void_p | None = None

    def bind(self, N: int, buffers: dict[str, np.ndarray]) -> None:
        """Point the shim's context at the solver's preallocated buffers (``y0, y, ye, P, x0,
        u0, times``: C-contiguous float arrays that live as long as the solver)."""
        y = buffers["y"]
        handles = {
            "cost_set": self.cost_set,
            "cons_set": self.cons_set,
            "out_get": self.out_get,
            "update_params": self.update_params,
            "opts_set": _ptr(self.opts_set),
            "solve": _ptr(self.solve_fn),
            "nlp_get": self.nlp_get,
            "cfg": self.cfg,
            "dims": self.dims,
            "inp": self.inp,
            "out": self.out,
            "opts": self.opts,
            "solver": self.solver,
            "capsule": self.capsule,
        }
        ctx = _Ctx()
        for name, value in handles.items():
            setattr(ctx, name, _address(value))
        ctx.N, ctx.ny, ctx.np, ctx.nu = N, y.shape[1], buffers["P"].shape[1], buffers["u0"].size
        for name in ("y0", "y", "ye", "P", "x0", "u0", "times"):
            arr = buffers[name]
            if not (arr.flags.c_contiguous and arr.dtype == np.float64):
                raise SolverError(f"acados buffer {name}: must be C-contiguous float64")
            setattr(ctx, name, arr.ctypes.data)
        self.ctx = ctx
        self._ctx_ptr = ctypes.c_void_p(ctypes.addressof(ctx))

    def prepare(self, push_ref: bool, push_param: bool) -> int:
        """References/parameters from the bound buffers (when asked), the preparation phase and
        its ``time_tot`` (into ``times[0]``, s): one ctypes call. Returns acados' status."""
        return int(self.shim.al_prepare(self._ctx_ptr, push_ref, push_param))

    def late_stats(self, out: np.ndarray) -> None:
        """The KKT residuals ``[stat, eq, ineq, comp]`` and the cost into ``out`` (5,)."""
        self.shim.al_late_stats(self._ctx_ptr, self.eval_res, self.eval_cost, out.ctypes.data)

    def feedback(self, set_x0: bool) -> int:
        """``x0`` as stage 0's bounds (when asked), the feedback phase, its ``time_tot`` (into
        ``times[1]``, s) and stage 0's input (into ``u0``): one ctypes call. Returns acados'
        status, 1 (NaN detected) where it reports success with a non-finite ``u0``."""
        return int(self.shim.al_feedback(self._ctx_ptr, set_x0))

    def model_set(self, fn: int, k0: int, k1: int, field: bytes, data: np.ndarray, stride: int):
        """``fn(stage k, field, data[k - k0])`` for ``k0 <= k < k1`` (``stride = 0``: same data)."""
        self.shim.al_model_set(
            fn, self.cfg, self.dims, self.inp, k0, k1, field, data.ctypes.data, stride
        )

    def out_rows(self, fn: int, k0: int, k1: int, field: bytes, data: np.ndarray, stride: int):
        """``ocp_nlp_out_set/get`` of ``field`` over stages ``k0..k1-1`` into/from rows of data."""
        self.shim.al_out(fn, self.cfg, self.dims, self.out, k0, k1, field, data.ctypes.data, stride)

    def params(self, P: np.ndarray) -> None:
        """Parameters of every stage from the rows of ``P``."""
        self.shim.al_params(
            self.update_params, self.capsule, 0, P.shape[0], P.ctypes.data, P.shape[1]
        )

    def shift(self, field: bytes, n: int, buf: np.ndarray) -> None:
        """Stage ``k + 1``'s ``field`` into stage ``k`` for ``k < n``."""
        self.shim.al_shift(
            self.out_get, self.out_set, self.cfg, self.dims, self.out, n, field, buf.ctypes.data
        )
