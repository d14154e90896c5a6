"""casadi-rti per-stage linearization: equal to the whole-problem oracle, code size flat in N."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from aerolearn.bench.build import shipped_description
from aerolearn.ocp import CasadiRtiOptions, CasadiRtiSolver, SolveStatus
from aerolearn.ocp.casadi_rti import linearization, stage_functions, stage_linearization


def _random_args(fun: ca.Function, rng: np.random.Generator) -> list[np.ndarray]:
    args = []
    for i in range(fun.n_in()):
        a = rng.normal(size=fun.size_in(i))
        if fun.name_in(i).startswith("W"):
            a = a @ a.T  # weights are symmetric positive semi-definite
        args.append(a)
    return args


@pytest.mark.parametrize(
    ("name", "horizon"),
    [("nmpc", None), ("nmhe", None), ("nmpc", 1), ("cascade-nmhe", 4)],
)
def test_stage_linearization_equals_whole_problem(name, horizon):
    desc = shipped_description(name, horizon)
    oracle = linearization(desc)
    lin, H_sp, A_sp = stage_linearization(desc)
    # the QP keeps the structure HPIPM sees today
    assert H_sp == oracle.sparsity_out(0)
    assert A_sp == oracle.sparsity_out(2)
    rng = np.random.default_rng(14)
    for _ in range(3):
        args = _random_args(oracle, rng)
        H, g, A, b, J = (np.asarray(ca.DM(v).full()) for v in oracle(*args))
        h, gs, a, bs, Js = (np.asarray(v.full()) for v in lin(*args))
        got = (
            np.asarray(ca.DM(H_sp, h).full()),
            gs,
            np.asarray(ca.DM(A_sp, a).full()),
            bs,
            Js,
        )
        for want, have in zip((H, g, A, b, J), got, strict=True):
            scale = max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(have, want, rtol=0, atol=1e-10 * scale)
        # a sign error or a swapped stage would not survive this
        assert np.max(np.abs(H)) > 0 and np.max(np.abs(b)) > 0


def test_large_stages_stay_call_graphs_small_ones_are_expanded():
    big = stage_functions(shipped_description("cascade-nmhe", 4))
    small = stage_functions(shipped_description("nmpc", 4))
    assert big.first.is_a("MXFunction") and big.stage.is_a("MXFunction")
    assert small.first.is_a("SXFunction") and small.stage.is_a("SXFunction")


@pytest.mark.parametrize("name", ["nmpc", "nmhe"])
def test_generated_code_does_not_grow_with_horizon(name, tmp_path):
    sizes = []
    for N in (10, 60):
        lin = stage_linearization(shipped_description(name, N))[0]
        gen = ca.CodeGenerator(f"{name}{N}.c", {"with_header": False})
        gen.add(lin)
        gen.generate(str(tmp_path) + "/")
        sizes.append((tmp_path / f"{name}{N}.c").stat().st_size)
    assert sizes[1] < 1.1 * sizes[0], sizes


def test_compiled_and_interpreted_linearizations_give_the_same_iterates():
    desc = shipped_description("nmpc", 10)
    x0 = np.array([0.3, -0.2, 0.5, 0.1, 0.0, -0.1])
    yref = np.r_[1.0, 0.0, 1.5, 0, 0, 0, 0, 0, 0, desc.u_guess[3]]
    plans = []
    for compile_ in (True, False):
        s = CasadiRtiSolver(desc, CasadiRtiOptions(compile=compile_))
        s.set_reference(yref, yref[:6])
        for _ in range(3):
            assert s.solve(x0).status is SolveStatus.SUCCESS
        plans.append(s.solution)
    np.testing.assert_allclose(plans[0][0], plans[1][0], atol=1e-10)
    np.testing.assert_allclose(plans[0][1], plans[1][1], atol=1e-10)
    assert np.max(np.abs(plans[0][1] - desc.u_guess)) > 1e-3  # the solver moved the plan


@pytest.mark.parametrize("name", ["nmpc", "nmhe", "cascade-nmhe"])
def test_linearization_outputs_are_dense_columns(name):
    lin = stage_linearization(shipped_description(name, 3))[0]
    for i in range(lin.n_out()):
        assert lin.sparsity_out(i).is_dense() and lin.size2_out(i) == 1


def test_build_benchmark_table_and_cli_choice():
    from aerolearn.bench.build import SHIPPED, format_table
    from aerolearn.cli import build_parser

    row = {
        "generated_c_bytes": 1000,
        "cold_build_s": 1.0,
        "compiler_max_rss_mb": 50.0,
        "warm_load_s": 0.1,
    }
    result = {"ocps": {n: {"casadi-rti": row, "acados": {"skipped": "absent"}} for n in SHIPPED}}
    text = format_table(result)
    assert all(n in text for n in SHIPPED) and "skipped: absent" in text
    args = build_parser().parse_args(["bench", "build", "--out", "x.json"])
    assert args.what == "build" and args.out == "x.json"


def test_shipped_descriptions_take_the_horizon():
    assert shipped_description("nmpc", 12).N == 12
    assert shipped_description("nmhe", 12).N == 12
    with pytest.raises(ValueError, match="unknown OCP"):
        shipped_description("gp-nmpc")


def test_hpipm_iteration_limit_on_a_cold_start_still_moves_the_iterate():
    # A 1 m step for the 6-state model at Ts = 0.02 s from a hover guess: HPIPM's SPEED mode
    # reaches its iteration limit on the first QP. Rejecting that step (as QP_FAILURE) left the
    # iterate, and so the next QP, unchanged: every later step failed and the vehicle never moved.
    from aerolearn.models import translational_ode
    from aerolearn.models.dynamics import rk4
    from aerolearn.ocp import tracking_ocp

    m, g, N, Ts = 1.442, 9.81, 30, 0.02
    f = translational_ode()
    hover = np.array([0.0, 0.0, 0.0, m * g])
    desc = tracking_ocp(
        "step_ocp_cold",
        f,
        N,
        Ts,
        W_x=[22, 25, 20, 1.3, 1.3, 2],
        W_u=[23, 24, 80, 0.012],
        W_N=[40, 40, 40, 2, 2, 2],
        bounds=(None, None, [-0.5, -0.5, -np.inf, 0.5 * m * g], [0.5, 0.5, np.inf, 1.7 * m * g]),
        p0=[m, 0.0, 0.0, 0.0],
        u_guess=hover,
    )
    solver = CasadiRtiSolver(desc, CasadiRtiOptions())
    target = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    solver.set_reference(np.concatenate([target, hover]), target)
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    solver.set_initial_guess(np.tile(x, (N + 1, 1)), np.tile(hover, (N, 1)))
    plant = rk4(f, Ts, 2)
    statuses = []
    for _ in range(150):  # 3 s
        statuses.append(solver.solve(x).status)
        x = np.asarray(plant(x, solver.inputs()[0], [m, 0.0, 0.0, 0.0])).ravel()
        solver.shift()
    assert all(s.ok for s in statuses), sorted(set(statuses))
    assert statuses.count(SolveStatus.SUCCESS) > 140  # the limit is hit on the cold start only
    assert np.linalg.norm(x[:3] - target[:3]) < 0.02


@pytest.mark.parametrize("name", ["nmpc", "nmhe"])
def test_the_backends_take_the_problems_symbols_and_cost(name):
    """The horizon's symbols and weighted residuals are declared once, in the problem
    (``OcpDescription.horizon_symbols``/``horizon_residuals``); the casadi-rti linearizations
    and IPOPT's NLP take them, so their inputs and costs are the problem's."""
    from aerolearn.ocp import Backend, build_solver
    from aerolearn.ocp.problem import HORIZON_DATA_NAMES

    desc = shipped_description(name, 3)
    oracle = linearization(desc)
    lin, _, _ = stage_linearization(desc)
    assert oracle.name_in() == lin.name_in() == ["w", *HORIZON_DATA_NAMES]
    h = desc.horizon_symbols(ca.SX)
    assert [s.shape for s in h.args()] == [oracle.size_in(i) for i in range(1, 8)]
    x, u, p = desc.stage_symbols(ca.MX)
    assert (x.shape, u.shape, p.shape) == ((desc.nx, 1), (desc.nu, 1), (desc.np, 1))
    # the problem's cost, 1/2 sum r^T W r over its residuals, at random data
    N, nx, nu = desc.N, desc.nx, desc.nu
    w = ca.SX.sym("w", N * (nx + nu) + nx)
    xs = [w[k * (nx + nu) : k * (nx + nu) + nx] for k in range(N + 1)]
    us = [w[k * (nx + nu) + nx : (k + 1) * (nx + nu)] for k in range(N)]
    cost = sum(0.5 * ca.dot(r, ca.mtimes(W, r)) for r, W in desc.horizon_residuals(xs, us, h))
    J = ca.Function("J", [w, *h.args()], [cost])
    rng = np.random.default_rng(5)
    args = _random_args(oracle, rng)
    want = float(J(*args))
    assert abs(want) > 0
    assert float(oracle(*args)[4]) == pytest.approx(want, rel=1e-12)
    assert float(lin(*args)[4]) == pytest.approx(want, rel=1e-10)
    # IPOPT's NLP objective: the same cost of the same data (its x0 parameter unused by it)
    ip = build_solver(desc, Backend.IPOPT)
    nlp = ip._nlp_def  # type: ignore[attr-defined]
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"]])
    X = np.column_stack([args[0][k * (nx + nu) : k * (nx + nu) + nx] for k in range(N + 1)])
    U = np.column_stack([args[0][k * (nx + nu) + nx : (k + 1) * (nx + nu)] for k in range(N)])
    par = np.concatenate([np.zeros(nx), *(np.asarray(a).reshape(-1, order="F") for a in args[1:])])
    got = float(f(np.concatenate([X.reshape(-1, order="F"), U.reshape(-1, order="F")]), par))
    assert got == pytest.approx(want, rel=1e-12)
