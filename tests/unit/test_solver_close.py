"""Solver objects are released deterministically (#13.8): ``close()`` and ``with`` free them now."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from aerolearn.bench.long import rss_mib
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import SolverError
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.ocp import Backend, acados_available
from aerolearn.references import Hover

BACKENDS = [
    Backend.CASADI_RTI,
    pytest.param(
        Backend.ACADOS,
        marks=pytest.mark.skipif(not acados_available()[0], reason="acados not available"),
    ),
]
#: RSS one NMHE keeps, MiB, measured: acados 2.2 open / 0.04 closed, casadi-rti 0.74 / 0.09
#: (what stays is the OCP description's CasADi functions and the Python objects)
PER_CLOSED_MIB = {Backend.ACADOS: 0.5, Backend.CASADI_RTI: 0.3}


@pytest.mark.parametrize("backend", BACKENDS)
def test_closed_solvers_hold_no_native_memory(backend):
    for _ in range(3):  # warm up: generated code loaded, allocator pools grown
        with Nmhe(NmheConfig(backend=backend)):
            pass
    gc.collect()
    kept = []
    r0 = rss_mib()
    for _ in range(30):
        est = Nmhe(NmheConfig(backend=backend))
        est.close()
        kept.append(est)  # the Python objects stay alive: only close() can have freed the solver
    grown = rss_mib() - r0
    assert grown < 30 * PER_CLOSED_MIB[backend], f"{grown:.1f} MiB for 30 closed NMHEs"
    del kept
    gc.collect()  # the template's __del__ finds nothing left to free (no double free)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_closed_solver_refuses_work(backend):
    ref = Hover(point=(0.0, 0.0, 1.0), duration=2.0)
    x = np.zeros(12)
    x[2] = 1.0
    with PositionNmpc(PositionNmpcConfig(backend=backend)) as ctrl:
        assert np.all(np.isfinite(ctrl.step(0.0, x, ref, None).command))
    assert ctrl.solver.closed
    ctrl.close()  # idempotent
    with pytest.raises(SolverError, match="closed"):
        ctrl.solver.solve(x[:6])
    with pytest.raises(SolverError, match="closed"):
        ctrl.reset()


@pytest.mark.parametrize("backend", BACKENDS)
def test_closing_one_solver_leaves_its_twin_working(backend):
    # two solvers of the same problem share acados' generated library: closing one drops only
    # its own handles
    ref = Hover(point=(0.0, 0.0, 1.0), duration=2.0)
    x = np.zeros(12)
    x[2], x[0] = 1.0, 0.2
    a, b = (PositionNmpc(PositionNmpcConfig(backend=backend)) for _ in range(2))
    first = b.step(0.0, x, ref, None).command
    a.close()
    b.reset()
    again = b.step(0.0, x, ref, None)
    assert again.info["status"] == 0.0 and again.command == pytest.approx(first)
    b.close()
