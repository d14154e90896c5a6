"""The time-varying disturbance effects of a flight as one compiled function.

The disturbances of a flight that have a CasADi form (:func:`~aerolearn.sim.disturbances.
has_compiled_form`) are written into one generated function of the time ``t`` (s), the true
12-state ``x``, the vehicle's nominal ``[m, K_F, K_tau, 0]`` (``base``), this run's numbers
``p`` (every disturbance's :meth:`~aerolearn.sim.disturbances.Disturbance.run_params`, in the
flight's order) and the current rows of their random series (``rows``), returning the 9-vector
``[m, K_F, K_tau, f_x, f_y, f_z, tau_x, tau_y, tau_z]`` that the plant step reads. The
disturbances accumulate in the flight's order, as :meth:`~aerolearn.sim.disturbances.Disturbance.
apply` does, so the compiled effects are those of the Python evaluation (bit for bit, except the
fans' relative velocity: see :func:`~aerolearn.sim.disturbances.world_velocity_sx`).

The function depends only on the layout (each disturbance's class, number of parameters and
table widths), so one compiled library serves every flight of that layout; it is compiled with
gcc into ``$AEROLEARN_CACHE/plant`` (cached by a hash of the generated source) and called by the
plant's C loop at every disturbance tick (:meth:`aerolearn.sim.plant.PlantModel.advance_chunk`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import casadi as ca
import numpy as np

from aerolearn.cbuild import c_compiler, cache_dir, compile_shared
from aerolearn.errors import SolverError
from aerolearn.models.dynamics import NX
from aerolearn.sim.disturbances import (
    Disturbance,
    SymbolicEffect,
    has_compiled_form,
    is_time_varying,
)

#: name of the generated effect function (its C symbol)
EFFECT_FN = "aerolearn_effect"

Layout = tuple[tuple[str, int, tuple[int, ...]], ...]


def time_varying(disturbances: Sequence[Disturbance]) -> tuple[Disturbance, ...]:
    """The disturbances of a flight whose effect changes over the run (those with an ``apply``)."""
    return tuple(d for d in disturbances if is_time_varying(d))


def compilable(disturbances: Sequence[Disturbance]) -> bool:
    """Whether every time-varying disturbance of the flight has a compiled form."""
    return all(has_compiled_form(d) for d in time_varying(disturbances))


def layout(disturbances: Sequence[Disturbance]) -> Layout:
    """The key of the compiled function: per time-varying disturbance its class, number of run
    parameters and table widths (after the disturbances' ``reset``)."""
    return tuple(
        (
            f"{type(d).__module__}.{type(d).__qualname__}",
            len(d.run_params()),
            tuple(int(np.shape(rows)[1]) for _, rows in d.run_tables()),
        )
        for d in time_varying(disturbances)
    )


def effect_function(disturbances: Sequence[Disturbance]) -> ca.Function:
    """The symbolic effect function ``(t, x, base, p, rows) -> eff (9,)`` of the time-varying
    ``disturbances`` (after their ``reset``; see the module docstring)."""
    ds = time_varying(disturbances)
    lay = layout(ds)
    n_p = sum(n for _, n, _ in lay)
    n_rows = sum(sum(w) for _, _, w in lay)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", NX)
    base = ca.SX.sym("base", 4)
    p = ca.SX.sym("p", n_p)
    rows = ca.SX.sym("rows", n_rows)
    zero = base[3]
    eff = SymbolicEffect(base[0], base[1], base[2], [zero] * 3, [zero] * 3)
    ip = ir = 0
    for d, (_, n, widths) in zip(ds, lay, strict=True):
        own_rows = []
        for w in widths:
            own_rows.append(rows[ir : ir + w])
            ir += w
        d.symbolic_apply(t, x, p[ip : ip + n], own_rows, eff)
        ip += n
    out = ca.vertcat(eff.mass, eff.KF, eff.Ktau, *eff.force, *eff.torque)
    return ca.Function(
        EFFECT_FN, [t, x, base, p, rows], [out], ["t", "x", "base", "p", "rows"], ["eff"]
    )


class CompiledEffect:
    """The compiled effect function of one layout (memoised per process and layout).

    Attributes
    ----------
    function : the CasADi function (its virtual machine evaluates it without the library)
    address : the C function's address (``casadi_real** arg, casadi_real** res, iw, w, mem``)
    sz_w, sz_iw : sizes of its work arrays
    """

    _memo: ClassVar[dict[Layout, CompiledEffect | None]] = {}

    def __init__(self, function: ca.Function, lib: ctypes.CDLL):
        self.function = function
        self._lib = lib  # keeps the library loaded while the address is used
        self.address = int(ctypes.cast(getattr(lib, EFFECT_FN), ctypes.c_void_p).value or 0)
        self.sz_w = int(function.sz_w())
        self.sz_iw = int(function.sz_iw())

    @classmethod
    def get(cls, disturbances: Sequence[Disturbance]) -> CompiledEffect | None:
        """The compiled function of ``disturbances``' layout; None without a C compiler, when
        the compilation fails, or when one of them has no compiled form."""
        if not compilable(disturbances) or c_compiler() is None:
            return None
        key = layout(disturbances)
        if key not in cls._memo:
            cls._memo[key] = cls._build(effect_function(disturbances))
        return cls._memo[key]

    @classmethod
    def _build(cls, fn: ca.Function) -> CompiledEffect | None:
        cg = ca.CodeGenerator("aerolearn_effect.c", {"with_header": False})
        cg.add(fn)
        with tempfile.TemporaryDirectory() as tmp:
            src = Path(cg.generate(tmp + os.sep))
            version = ca.__version__.encode()  # type: ignore[attr-defined]  # casadi's stubs omit it
            digest = hashlib.sha256(src.read_bytes() + version).hexdigest()[:20]
            so = cache_dir("plant") / f"effect_{digest}.so"
            try:
                compile_shared([src], so)
            except SolverError as exc:
                warnings.warn(
                    f"disturbance effect compilation failed ({exc}); evaluating them in Python",
                    stacklevel=3,
                )
                return None
        return cls(fn, ctypes.CDLL(str(so)))


def run_inputs(
    disturbances: Sequence[Disturbance],
) -> tuple[np.ndarray, list[tuple[float, np.ndarray]]]:
    """This run's ``p`` (all run parameters, in order) and tables ``(dt, rows)`` (C-contiguous
    float64) of the time-varying ``disturbances``, as :func:`effect_function` reads them."""
    ds = time_varying(disturbances)
    p = np.array([v for d in ds for v in d.run_params()], dtype=float)
    tables = [
        (float(dt), np.ascontiguousarray(rows, dtype=float))
        for d in ds
        for dt, rows in d.run_tables()
    ]
    return p, tables
