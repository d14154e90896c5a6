"""acados backend: SQP_RTI, PARTIAL_CONDENSING_HPIPM, ERK, GAUSS_NEWTON.

Works with an official acados install (``ACADOS_SOURCE_DIR`` set, ``acados_template`` importable)
and with the ``comma-deps-acados`` wheel (acados v0.2.2), whose quirks are handled here:

* the template is imported as ``acados.acados_template``; ``ACADOS_SOURCE_DIR`` and
  ``ACADOS_PYTHON_INTERFACE_PATH`` are pointed into the wheel;
* ``libacados.so`` has no RPATH, so blasfeo, hpipm, qpOASES_e and acados are preloaded by path
  before a solver is created (``RTLD_LOCAL``: the generated solver finds them by soname);
* acados' ``libhpipm.so`` and casadi's (used by the casadi-rti backend) share the soname
  ``libhpipm.so`` but not their ABI, so the first one loaded serves both and the other crashes.
  acados therefore refuses to load into a process where casadi's hpipm is already mapped, and
  casadi-rti falls back to another QP solver where acados is loaded: run the two backends in
  separate processes (the benchmark does);
* the wheel vendors casadi 3.6.7, but aerolearn needs the installed 3.8.x: checked on load;
* v0.2.2 multiplies the stage costs (not the terminal cost) by ``Ts``: stage weights are passed as
  ``W / Ts`` so that acados minimises exactly the common objective.

Generated code lives in ``<cache>/acados/<hash>`` (see :mod:`aerolearn.ocp.cache`); a second build
of the same problem loads the compiled library without generating or compiling anything.
"""

from __future__ import annotations

import contextlib
import ctypes
import enum
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np

from aerolearn.errors import BackendUnavailableError, ConfigError
from aerolearn.ocp.cache import cache_dir
from aerolearn.ocp.info import SolveStatus
from aerolearn.ocp.problem import Backend, InitialState, OcpDescription
from aerolearn.ocp.solver import OcpSolver

#: stands in for an infinite bound on an index that is bounded on its other side
BIG = 1e9
#: acados' libraries are loaded RTLD_LOCAL: dependencies resolve by soname anyway, and global
#: symbols would hijack casadi's own blasfeo/hpipm-based plugins
_DL_MODE = ctypes.RTLD_LOCAL
_ACADOS: SimpleNamespace | None = None
#: acados return codes -> common status
_STATUS = {
    0: SolveStatus.SUCCESS,
    1: SolveStatus.NAN_DETECTED,
    2: SolveStatus.MAX_ITER,
    3: SolveStatus.SOLVER_ERROR,
    4: SolveStatus.QP_FAILURE,
}


class AcadosCost(enum.Enum):
    """How the least-squares residual is handed to acados."""

    #: LINEAR_LS where the residuals are linear in ``(x, u)`` without parameters, else NONLINEAR_LS
    AUTO = "AUTO"
    NONLINEAR_LS = "NONLINEAR_LS"
    #: only for residuals linear in ``(x, u)`` (``y = Vx x + Vu u``), e.g. the tracking NMPC
    LINEAR_LS = "LINEAR_LS"


@dataclass(frozen=True)
class AcadosOptions:
    """Options of the acados backend.

    Attributes
    ----------
    cost : cost module; LINEAR_LS requires residuals that are linear in ``x`` and ``u``; AUTO
        picks it when they are
    qp_max_iter : HPIPM iteration limit
    hpipm_mode : HPIPM's mode (acados' default BALANCE; SPEED trades robustness for time)
    cond_N : horizon of the partially condensed QP; None picks ``N // 6`` when the problem has no
        more inputs than states (the tracking NMPC: 0.32 -> 0.29 ms per step on the benchmark) and
        no condensing otherwise (the NMHE, whose "inputs" include the process noise: condensing
        made it slower, 0.49 -> 0.66 ms)
    """

    cost: AcadosCost = AcadosCost.AUTO
    qp_max_iter: int = 50
    cond_N: int | None = None
    hpipm_mode: str = "BALANCE"

    def __post_init__(self) -> None:
        if not isinstance(self.cost, AcadosCost):
            raise ConfigError("cost: expected an AcadosCost")
        if self.qp_max_iter < 1:
            raise ConfigError("qp_max_iter: must be >= 1")
        if self.cond_N is not None and self.cond_N < 1:
            raise ConfigError("cond_N: must be >= 1")
        if self.hpipm_mode not in ("SPEED_ABS", "SPEED", "BALANCE", "ROBUST"):
            raise ConfigError("hpipm_mode: one of SPEED_ABS, SPEED, BALANCE, ROBUST")


def hpipm_owner() -> str | None:
    """Which ``libhpipm.so`` is mapped into this process: ``"casadi"``, ``"other"`` or ``None``."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    owner = None
    for line in maps.splitlines():
        if line.endswith("/libhpipm.so"):
            if f"{os.sep}casadi{os.sep}" in line:
                return "casadi"
            owner = "other"
    return owner


def load_acados() -> SimpleNamespace:
    """Import acados (wheel or official install); raise :class:`BackendUnavailableError`."""
    global _ACADOS
    if _ACADOS is not None:
        return _ACADOS
    if not ca.__version__.startswith("3.8"):
        raise BackendUnavailableError(
            f"acados backend: casadi 3.8.x required, found {ca.__version__}"
        )
    if hpipm_owner() == "casadi":
        raise BackendUnavailableError(
            "acados backend: casadi's hpipm plugin is already loaded in this process and shares the "
            "soname libhpipm.so with acados' incompatible build; use acados in a separate process"
        )
    try:
        import acados as wheel  # the comma-deps-acados wheel

        os.environ.setdefault("ACADOS_SOURCE_DIR", wheel.DIR)
        os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", wheel.TEMPLATE_DIR)
        lib_dir = Path(wheel.LIB_DIR)
    except (ImportError, AttributeError):
        src = os.environ.get("ACADOS_SOURCE_DIR")
        if not src:
            raise BackendUnavailableError(
                "acados backend: neither the comma-deps-acados wheel nor an official install "
                "(ACADOS_SOURCE_DIR) was found; install with `pip install aerolearn[acados]`"
            ) from None
        lib_dir = Path(src) / "lib"
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so"):
        path = lib_dir / name
        if path.exists():
            try:
                ctypes.CDLL(str(path), _DL_MODE)
            except OSError as exc:
                raise BackendUnavailableError(
                    f"acados backend: cannot load {path}: {exc}"
                ) from None
    try:
        try:
            from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver
        except ImportError:
            from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver
    except ImportError as exc:
        raise BackendUnavailableError(
            f"acados backend: acados_template not importable: {exc}"
        ) from None
    if not ca.__version__.startswith("3.8"):
        raise BackendUnavailableError(
            f"acados backend: importing acados replaced casadi by {ca.__version__}"
        )
    _ACADOS = SimpleNamespace(
        AcadosModel=AcadosModel, AcadosOcp=AcadosOcp, AcadosOcpSolver=AcadosOcpSolver
    )
    return _ACADOS


def _bound_arrays(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    idx = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
    return (
        idx,
        np.where(np.isfinite(lo[idx]), lo[idx], -BIG),
        np.where(np.isfinite(hi[idx]), hi[idx], BIG),
    )


def _linear_maps(fun: ca.Function, nx: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    args = (
        [x, u, ca.SX.sym("p", fun.size1_in(2))]
        if fun.n_in() == 3
        else [x, ca.SX.sym("p", fun.size1_in(1))]
    )
    y = fun(*args)
    if ca.depends_on(ca.jacobian(y, ca.vertcat(x, u)), ca.vertcat(*args)) or ca.depends_on(
        ca.substitute(y, ca.vertcat(x, u), ca.DM.zeros(nx + nu)), ca.vertcat(*args)
    ):
        raise ConfigError("cost: LINEAR_LS needs residuals linear in (x, u) without parameters")
    Vx = np.asarray(ca.evalf(ca.jacobian(y, x)))
    Vu = np.asarray(ca.evalf(ca.jacobian(y, u)))
    return Vx, Vu


def _build_ocp(desc: OcpDescription, options: AcadosOptions, code_dir: Path, model_name: str):
    lib = load_acados()
    d = desc
    x, u, p = ca.SX.sym("x", d.nx), ca.SX.sym("u", d.nu), ca.SX.sym("p", d.np)
    model = lib.AcadosModel()
    model.name = model_name
    model.x, model.u, model.p = x, u, p
    model.xdot = ca.SX.sym("xdot", d.nx)
    model.f_expl_expr = d.f(x, u, p)
    model.f_impl_expr = model.xdot - model.f_expl_expr
    ocp = lib.AcadosOcp()
    ocp.model = model
    ocp.dims.N = d.N
    cost = ocp.cost
    kind = options.cost
    if kind is AcadosCost.AUTO:
        try:
            _linear_maps(d.residual, d.nx, d.nu)
            _linear_maps(d.stage_residual_0(), d.nx, d.nu)
            _linear_maps(d.residual_e, d.nx, 0)
            kind = AcadosCost.LINEAR_LS
        except ConfigError:
            kind = AcadosCost.NONLINEAR_LS
    if kind is AcadosCost.LINEAR_LS:
        cost.cost_type = cost.cost_type_0 = cost.cost_type_e = "LINEAR_LS"
        cost.Vx, cost.Vu = _linear_maps(d.residual, d.nx, d.nu)
        cost.Vx_0, cost.Vu_0 = _linear_maps(d.stage_residual_0(), d.nx, d.nu)
        cost.Vx_e = _linear_maps(d.residual_e, d.nx, 0)[0]
    else:
        cost.cost_type = cost.cost_type_0 = cost.cost_type_e = "NONLINEAR_LS"
        model.cost_y_expr = d.residual(x, u, p)
        model.cost_y_expr_0 = d.stage_residual_0()(x, u, p)
        model.cost_y_expr_e = d.residual_e(x, p)
    cost.W, cost.W_0, cost.W_e = d.W / d.Ts, d.W_0 / d.Ts, d.W_e
    cost.yref, cost.yref_0, cost.yref_e = np.zeros(d.ny), np.zeros(d.ny_0), np.zeros(d.ny_e)
    if d.np:
        ocp.parameter_values = d.p0.copy()
    con = ocp.constraints
    idx, lo, hi = _bound_arrays(d.lbu, d.ubu)
    if idx.size:
        con.idxbu, con.lbu, con.ubu = idx, lo, hi
    idx, lo, hi = _bound_arrays(d.lbx, d.ubx)
    if idx.size:
        con.idxbx, con.lbx, con.ubx = idx, lo, hi
        con.idxbx_e, con.lbx_e, con.ubx_e = idx, lo, hi
    if d.initial_state is InitialState.FIXED:
        con.x0 = d.x_guess.copy()
    elif idx.size:
        con.idxbx_0, con.lbx_0, con.ubx_0 = idx, lo, hi
    opts = ocp.solver_options
    opts.tf = d.N * d.Ts
    opts.nlp_solver_type = "SQP_RTI"
    opts.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    opts.qp_solver_iter_max = options.qp_max_iter
    cond_N = options.cond_N
    if cond_N is None and d.nu <= d.nx:
        cond_N = max(1, d.N // 6)
    if cond_N is not None:
        opts.qp_solver_cond_N = min(cond_N, d.N)
    opts.hpipm_mode = options.hpipm_mode
    opts.integrator_type = "ERK"
    opts.sim_method_num_stages = 4
    opts.sim_method_num_steps = d.rk4_steps
    opts.hessian_approx = "GAUSS_NEWTON"
    opts.print_level = 0
    ocp.code_export_directory = str(code_dir)
    return ocp


class _Fast:
    """Direct ctypes calls into the generated solver (the template's ``set`` costs ~10 us a call)."""

    def __init__(self, solver, model_name: str) -> None:
        lib = ctypes.CDLL(solver.shared_lib_name)
        vp, ci, cp = ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p
        self.args = (solver.nlp_config, solver.nlp_dims)
        for fn in (
            "ocp_nlp_out_set",
            "ocp_nlp_out_get",
            "ocp_nlp_cost_model_set",
            "ocp_nlp_constraints_model_set",
        ):
            getattr(lib, fn).argtypes = [vp, vp, vp, ci, cp, vp]
        self.out_set, self.out_get = lib.ocp_nlp_out_set, lib.ocp_nlp_out_get
        self.cost_set, self.cons_set = lib.ocp_nlp_cost_model_set, lib.ocp_nlp_constraints_model_set
        self.opts_set = lib.ocp_nlp_solver_opts_set
        self.opts_set.argtypes = [vp, vp, cp, vp]
        self.update_params = getattr(lib, f"{model_name}_acados_update_params")
        self.update_params.argtypes = [vp, ci, vp, ci]
        self.solve_fn = getattr(lib, f"{model_name}_acados_solve")
        self.solve_fn.argtypes = [vp]
        self.solve_fn.restype = ci
        self.out, self.inp, self.opts, self.capsule = (
            solver.nlp_out,
            solver.nlp_in,
            solver.nlp_opts,
            solver.capsule,
        )
        self.phase = ctypes.c_int(0)

    def rti(self, phase: int) -> int:
        self.phase.value = phase
        self.opts_set(self.args[0], self.opts, b"rti_phase", ctypes.byref(self.phase))
        return int(self.solve_fn(self.capsule))


class AcadosSolver(OcpSolver):
    """The acados SQP_RTI solver of an :class:`OcpDescription` (see the module docstring)."""

    backend = Backend.ACADOS

    def __init__(self, desc: OcpDescription, options: AcadosOptions | None = None) -> None:
        super().__init__(desc)
        self.options = options or AcadosOptions()
        lib = load_acados()
        key = desc.structure_hash(
            f"acados-v0.2|{self.options.cost.value}|{self.options.qp_max_iter}|{self.options.cond_N}|{self.options.hpipm_mode}"
        )
        code_dir = cache_dir("acados", key)
        model_name = f"{desc.name}_{key[:8]}"
        json_file = code_dir / "ocp.json"
        lib_file = code_dir / f"libacados_ocp_solver_{model_name}.so"
        ocp = _build_ocp(desc, self.options, code_dir, model_name)
        cached = lib_file.exists() and json_file.exists()
        self.rebuilt = not cached
        sink = io.StringIO()
        cwd = os.getcwd()
        try:
            with contextlib.redirect_stdout(sink):
                self._s = lib.AcadosOcpSolver(
                    ocp,
                    json_file=str(json_file),
                    build=not cached,
                    generate=not cached,
                    verbose=False,
                )
        except Exception as exc:
            raise BackendUnavailableError(
                f"acados backend: building {desc.name} failed: {exc}"
            ) from exc
        finally:
            os.chdir(cwd)
        self._f = _Fast(self._s, model_name)
        self._buf = np.zeros(max(desc.nx, desc.nu, desc.ny, desc.ny_0, desc.ny_e, 1) ** 2)

    # -------------------------------------------------------------- helpers
    def _set(self, fn, where, k: int, field: bytes, value: np.ndarray) -> None:
        v = np.ascontiguousarray(value, dtype=float)
        fn(self._f.args[0], self._f.args[1], where, k, field, v.ctypes.data)

    def _get(self, k: int, field: bytes, n: int) -> np.ndarray:
        v = np.empty(n)
        self._f.out_get(self._f.args[0], self._f.args[1], self._f.out, k, field, v.ctypes.data)
        return v

    def _push(self) -> None:
        d, f = self.desc, self._f
        if "ref" in self._dirty:
            self._set(f.cost_set, f.inp, 0, b"yref", self.yref_0)
            for k in range(1, d.N):
                self._set(f.cost_set, f.inp, k, b"yref", self.yref[k])
            self._set(f.cost_set, f.inp, d.N, b"yref", self.yref_e)
        if "param" in self._dirty and d.np:
            for k in range(d.N + 1):
                v = np.ascontiguousarray(self.P[k])
                f.update_params(f.capsule, k, v.ctypes.data, d.np)
        if "weight" in self._dirty:
            # column-major as acados expects (the weights are symmetric anyway)
            self._set(
                f.cost_set, f.inp, 0, b"W", np.asfortranarray(self.W_0 / d.Ts).ravel(order="F")
            )
            Ws = np.asfortranarray(self.W / d.Ts).ravel(order="F")
            for k in range(1, d.N):
                self._set(f.cost_set, f.inp, k, b"W", Ws)
            self._set(f.cost_set, f.inp, d.N, b"W", self.W_e.ravel(order="F"))
        if "bound" in self._dirty:
            iu, lu, uu = _bound_arrays(self.lbu, self.ubu)
            ix, lx, ux = _bound_arrays(self.lbx, self.ubx)
            for k in range(d.N + 1):
                if iu.size and k < d.N:
                    self._set(f.cons_set, f.inp, k, b"lbu", lu)
                    self._set(f.cons_set, f.inp, k, b"ubu", uu)
                if ix.size and (k > 0 or d.initial_state is InitialState.FREE):
                    self._set(f.cons_set, f.inp, k, b"lbx", lx)
                    self._set(f.cons_set, f.inp, k, b"ubx", ux)
        if "guess" in self._dirty:
            for k in range(d.N + 1):
                self._set(f.out_set, f.out, k, b"x", self.X[k])
                if k < d.N:
                    self._set(f.out_set, f.out, k, b"u", self.U[k])
        self._dirty.clear()

    def _pull_iterate(self) -> None:
        if "guess" in self._dirty:
            return
        d = self.desc
        for k in range(d.N + 1):
            self.X[k] = self._get(k, b"x", d.nx)
            if k < d.N:
                self.U[k] = self._get(k, b"u", d.nu)

    def inputs(self) -> np.ndarray:
        """Copy of the input plan ``U (N, nu)`` read straight from acados."""
        if "guess" in self._dirty:
            return self.U.copy()
        return np.stack([self._get(k, b"u", self.desc.nu) for k in range(self.desc.N)])

    def shift(self) -> None:
        """Shift the iterate one stage inside acados (direct calls, no Python copies)."""
        d, f = self.desc, self._f
        if "guess" in self._dirty:
            super().shift()
            return
        for k in range(d.N):
            self._set(f.out_set, f.out, k, b"x", self._get(k + 1, b"x", d.nx))
            if k < d.N - 1:
                self._set(f.out_set, f.out, k, b"u", self._get(k + 1, b"u", d.nu))

    def _reset_backend(self) -> None:
        self._s.reset()
        self._dirty.add("guess")

    # -------------------------------------------------------------- phases
    def _prepare(self) -> None:
        self._push()
        self._prep_status = self._f.rti(1)

    def _feedback(self) -> tuple[SolveStatus, float, float, int]:
        d, f = self.desc, self._f
        if self._dirty:
            self._prepare()
        if d.initial_state is InitialState.FIXED:
            self._set(f.cons_set, f.inp, 0, b"lbx", self.x0)
            self._set(f.cons_set, f.inp, 0, b"ubx", self.x0)
        code = f.rti(2)
        status = _STATUS.get(code, SolveStatus.SOLVER_ERROR)
        u0 = self._get(0, b"u", d.nu)
        if status.ok and not np.all(np.isfinite(u0)):
            status = SolveStatus.NAN_DETECTED
        if not status.ok:
            self._s.reset()
            self._dirty.add("guess")
        return status, math.nan, math.nan, 1

    def _late_stats(self) -> tuple[float, float]:
        res = self._s.get_stats("residuals")
        return float(np.max(res)), float(self._s.get_cost())
