"""acados backend, each case in a fresh process (acados and casadi's hpipm cannot share one)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from aerolearn.bench.ocp import closed_loop
from aerolearn.ocp import Backend

pytestmark = pytest.mark.acados
ROOT = Path(__file__).resolve().parents[2]

PRELUDE = """
import json, sys, numpy as np
from aerolearn.ocp import acados_available
ok, why = acados_available()
if not ok:
    print(json.dumps({"skip": why})); sys.exit(0)
"""


def run_isolated(code: str, env: dict | None = None) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", PRELUDE + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
        cwd=ROOT,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert proc.returncode == 0 and lines, proc.stderr[-2000:]
    out = json.loads(lines[-1])
    if "skip" in out:
        pytest.skip(f"acados unavailable: {out['skip']}")
    return out


def test_acados_rti_matches_ipopt_and_weights_update():
    out = run_isolated(SHARED)
    U_ref = np.array(out["U_ipopt"])
    assert np.max(np.abs(np.array(out["U"]) - U_ref)) <= 1e-4
    assert np.max(np.abs(np.array(out["U_w"]) - np.array(out["U_w_ipopt"]))) <= 1e-4
    assert np.max(np.abs(np.array(out["U"]) - np.array(out["U_w"]))) > 1e-2
    assert out["cost"] == pytest.approx(out["objective"], rel=1e-6)
    assert out["min_margin"] >= -1e-6
    assert out["rebuilt_second"] is False
    assert out["infeasible_ok"] is False and out["infeasible_finite"]


SHARED = """
from aerolearn.models import GRAVITY, translational_ode
from aerolearn.ocp import Backend, build_solver, tracking_ocp
M = 1.442; T = np.deg2rad(20)
LBU = np.array([-T, -T, -np.inf, 0.5 * M * GRAVITY]); UBU = np.array([T, T, np.inf, 1.7 * M * GRAVITY])
def desc(lbx=None, ubx=None, name="bench"):
    return tracking_ocp(name, translational_ode(), 30, 0.01, [22, 25, 20, 1.3, 1.3, 2.0],
        [23, 24, 80, 0.012], [40, 40, 40, 2, 2, 2], (lbx, ubx, LBU, UBU),
        p0=np.array([M, 0, 0, 0]), u_guess=np.array([0, 0, 0, M * GRAVITY]))
X0 = np.array([0, 0, 0.5, 0, 0, 0.0]); Y = np.r_[1.0, 0, 1.5, 0, 0, 0, 0, 0, 0, M * GRAVITY]
def run(s, n=40):
    s.set_reference(Y, Y[:6])
    for _ in range(n):
        info = s.solve(X0)
    return info
out = {}
d = desc()
a = build_solver(d, Backend.ACADOS); info = run(a)
X, U = a.solution
out["U"] = U.tolist(); out["cost"] = info.cost; out["objective"] = a.objective(X, U)
out["min_margin"] = float(min((U - LBU)[:, [0, 1, 3]].min(), (UBU - U)[:, [0, 1, 3]].min()))
i = build_solver(d, Backend.IPOPT); run(i, 1); out["U_ipopt"] = i.solution[1].tolist()
W = np.r_[22, 25, 20, 1.3, 1.3, 2.0, 2300, 2400, 80, 1.2]
a.set_weights(W=W); run(a); out["U_w"] = a.solution[1].tolist()
i.set_weights(W=W); run(i, 1); out["U_w_ipopt"] = i.solution[1].tolist()
out["rebuilt_second"] = build_solver(d, Backend.ACADOS).rebuilt
lbx = np.array([-np.inf, -np.inf, 1.0, -np.inf, -np.inf, -np.inf])
ubx = np.array([np.inf, np.inf, 2.0, np.inf, np.inf, np.inf])
b = build_solver(desc(lbx, ubx, "bench_infeasible"), Backend.ACADOS); b.set_reference(Y, Y[:6])
info = b.solve(X0); out["infeasible_ok"] = info.ok
out["infeasible_finite"] = bool(all(np.all(np.isfinite(v)) for v in b.solution))
print(json.dumps(out))
"""


def test_discrete_and_erk_integrators_agree():
    # the DISCRETE model is the same RK4 map as acados' ERK: the same iterates, step by step
    out = run_isolated(
        SHARED.replace("print(json.dumps(out))", "")
        + """
from aerolearn.ocp.acados import AcadosIntegrator, AcadosOptions, AcadosSolver
e = AcadosSolver(d, AcadosOptions(integrator=AcadosIntegrator.ERK)); run(e)
out["U_erk"] = e.solution[1].tolist()
print(json.dumps(out))
"""
    )
    assert np.max(np.abs(np.array(out["U"]) - np.array(out["U_erk"]))) <= 1e-9


def test_acados_and_casadi_rti_closed_loops_agree():
    out = run_isolated("""
        from aerolearn.bench.ocp import closed_loop
        from aerolearn.ocp import Backend
        r = closed_loop(Backend.ACADOS, 1.0)
        print(json.dumps({"err": r["mean_error_m"], "viol": r["bound_violation"], "fail": r["failures"],
                          "tot": r["time_tot_median_ms"], "ratio": r["step_over_time_tot"]}))
    """)
    ref = closed_loop(Backend.CASADI_RTI, 1.0)
    assert abs(out["err"] - ref["mean_error_m"]) <= 1e-3
    assert out["viol"] <= 1e-6 and out["fail"] == 0
    # acados' own time_tot is measured inside the step that aerolearn times around it
    assert out["tot"] > 0 and out["ratio"] >= 0.99
    assert "time_tot_median_ms" not in ref


def test_acados_nmhe_recovers_parameters():
    out = run_isolated("""
        from aerolearn.ocp import Backend
        sys.path.insert(0, "tests/unit")
        from test_nmhe import fly_estimator
        print(json.dumps({"p": fly_estimator(Backend.ACADOS).tolist()}))
    """)
    assert np.allclose(out["p"], [1.6, 0.7, -0.4], rtol=5e-3)


def test_mixing_without_a_private_hpipm_is_a_clear_error(monkeypatch):
    import aerolearn.ocp.acados_loader as acados_mod
    from aerolearn.errors import BackendUnavailableError, SolverError

    closed_loop(Backend.CASADI_RTI, 0.02)  # maps casadi's hpipm into this process
    assert acados_mod.hpipm_owner() == "casadi"

    def no_copy(lib_dir):
        raise SolverError("no copy in this test")

    monkeypatch.setattr(acados_mod, "_ACADOS", None)
    monkeypatch.setattr(acados_mod, "private_libraries", no_copy)
    try:
        import acados  # noqa: F401
    except ImportError:
        pytest.skip("acados not installed")
    with pytest.raises(BackendUnavailableError, match="separate process"):
        acados_mod.load_acados()


MIXED = """
from aerolearn.models import GRAVITY, translational_ode
from aerolearn.ocp import Backend, build_solver, tracking_ocp
from aerolearn.ocp.acados_loader import hpipm_owner
import warnings
warnings.simplefilter("error", RuntimeWarning)  # a QP-solver fallback would be an error
M = 1.442; T = np.deg2rad(20)
LBU = np.array([-T, -T, -np.inf, 0.5 * M * GRAVITY]); UBU = np.array([T, T, np.inf, 1.7 * M * GRAVITY])
d = tracking_ocp("mixed", translational_ode(), 30, 0.01, [22, 25, 20, 1.3, 1.3, 2.0],
    [23, 24, 80, 0.012], [40, 40, 40, 2, 2, 2], (None, None, LBU, UBU),
    p0=np.array([M, 0, 0, 0]), u_guess=np.array([0, 0, 0, M * GRAVITY]))
X0 = np.array([0, 0, 0.5, 0, 0, 0.0]); Y = np.r_[1.0, 0, 1.5, 0, 0, 0, 0, 0, 0, M * GRAVITY]
order = [Backend(b) for b in ORDER]
solvers = [build_solver(d, b) for b in order]  # built one after the other, then solved in turn
out = {"qp": [getattr(s, "qp_solver", None) and s.qp_solver.value for s in solvers]}
for s in solvers:
    s.set_reference(Y, Y[:6])
for _ in range(40):
    infos = [s.solve(X0) for s in solvers]
out["ok"] = [i.ok for i in infos]
out["U"] = [s.solution[1].tolist() for s in solvers]
i = build_solver(d, Backend.IPOPT); i.set_reference(Y, Y[:6]); i.solve(X0)
out["U_ipopt"] = i.solution[1].tolist()
out["owner"] = hpipm_owner()
print(json.dumps(out))
"""


@pytest.mark.parametrize("order", [("acados", "casadi-rti"), ("casadi-rti", "acados")])
def test_acados_and_casadi_rti_share_one_process_in_any_order(order):
    out = run_isolated(f"ORDER = {list(order)!r}\n" + MIXED)
    assert out["ok"] == [True, True]
    # casadi-rti kept casadi's own HPIPM, acados its HPIPM under a private soname
    assert "hpipm" in out["qp"] and out["owner"] == "casadi"
    U_ref = np.array(out["U_ipopt"])
    for U in out["U"]:
        assert np.max(np.abs(np.array(U) - U_ref)) <= 1e-4
