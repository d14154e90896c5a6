"""OCP core: RTI converges to IPOPT, run-time updates, validation, typed failures, cascade pieces."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.errors import BackendUnavailableError, ConfigError, ShapeError
from aerolearn.models import GRAVITY, load_vehicle, rigid_body_ode, translational_ode
from aerolearn.models.dynamics import nominal_params
from aerolearn.ocp import (
    INFO_KEYS,
    Backend,
    CasadiRtiOptions,
    CasadiRtiSolver,
    SolveInfo,
    SolveStatus,
    build_solver,
    mhe_ocp,
    tracking_ocp,
)

M = 1.442
TILT = np.deg2rad(20)
LBU = np.array([-TILT, -TILT, -np.inf, 0.5 * M * GRAVITY])
UBU = np.array([TILT, TILT, np.inf, 1.7 * M * GRAVITY])
X0 = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
YREF = np.r_[1.0, 0.0, 1.5, 0, 0, 0, 0, 0, 0, M * GRAVITY]


def bench_desc(lbx=None, ubx=None, name="bench"):
    return tracking_ocp(
        name,
        translational_ode(),
        30,
        0.01,
        [22, 25, 20, 1.3, 1.3, 2.0],
        [23, 24, 80, 0.012],
        [40, 40, 40, 2, 2, 2],
        (lbx, ubx, LBU, UBU),
        p0=np.array([M, 0, 0, 0]),
        u_guess=np.array([0, 0, 0, M * GRAVITY]),
    )


@pytest.fixture(scope="module")
def desc():
    return bench_desc()


@pytest.fixture(scope="module")
def reference_solution(desc):
    s = build_solver(desc, Backend.IPOPT)
    s.set_reference(YREF, YREF[:6])
    assert s.solve(X0).status is SolveStatus.SUCCESS
    return s.solution


def _iterate_rti(solver, n=40):
    solver.set_reference(YREF, YREF[:6])
    for _ in range(n):
        info = solver.solve(X0)
        assert info.ok
    return info


def _backends():
    # acados runs in its own process (see test_ocp_acados.py): it cannot share one with casadi's hpipm
    return [Backend.CASADI_RTI]


@pytest.mark.parametrize("backend", _backends())
def test_rti_converges_to_ipopt(desc, reference_solution, backend):
    solver = build_solver(desc, backend)
    info = _iterate_rti(solver)
    X, U = solver.solution
    assert np.max(np.abs(U - reference_solution[1])) <= 1e-4
    assert np.max(np.abs(X - reference_solution[0])) <= 1e-4
    # bounds hold (the tilt bound is active on this problem)
    assert np.all(U >= LBU - 1e-6) and np.all(U <= UBU + 1e-6)
    assert np.isclose(U[:, 1].max(), TILT, atol=1e-6)
    # every backend minimises the same function
    assert info.cost == pytest.approx(solver.objective(X, U), rel=1e-3)
    assert info.kkt < 1e-3


@pytest.mark.parametrize("backend", _backends())
def test_weights_change_at_run_time(desc, backend):
    solver = build_solver(desc, backend)
    _iterate_rti(solver)
    U1 = solver.solution[1]
    W = np.r_[22, 25, 20, 1.3, 1.3, 2.0, 2300, 2400, 80, 1.2]
    solver.set_weights(W=W)
    _iterate_rti(solver)
    U2 = solver.solution[1]
    assert np.max(np.abs(U1 - U2)) > 1e-2
    ref = build_solver(desc, Backend.IPOPT)
    ref.set_weights(W=W)
    ref.set_reference(YREF, YREF[:6])
    ref.solve(X0)
    assert np.max(np.abs(ref.solution[1] - U2)) <= 1e-4


def test_rejects_bad_input(desc):
    solver = CasadiRtiSolver(desc)
    with pytest.raises(ShapeError, match="yref"):
        solver.set_reference(np.zeros(3))
    with pytest.raises(ShapeError, match="p"):
        solver.set_parameters(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ShapeError, match="lbu"):
        solver.set_bounds(lbu=UBU + 1.0)
    with pytest.raises(ShapeError, match="W"):
        solver.set_weights(W=-np.ones(10))
    info = solver.solve(np.array([np.nan, 0, 0, 0, 0, 0]))
    assert info.status is SolveStatus.INVALID_INPUT and not info.ok
    info = solver.solve(np.zeros(5))
    assert info.status is SolveStatus.INVALID_INPUT
    with pytest.raises(ConfigError, match="N"):
        tracking_ocp(
            "x", translational_ode(), 0, 0.01, np.ones(6), np.ones(4), np.ones(6), (None,) * 4
        )


def test_injected_failure_is_typed(desc):
    solver = CasadiRtiSolver(desc)
    solver.set_reference(YREF, YREF[:6])
    solver.solve(X0)
    X_before = solver.solution[0]
    solver.inject_failure(1)
    info = solver.solve(X0)
    assert info.status is SolveStatus.SOLVER_ERROR and not info.ok
    assert np.array_equal(solver.solution[0], X_before)
    assert solver.solve(X0).ok


@pytest.mark.parametrize("backend", _backends())
def test_infeasible_bounds_reported(backend):
    # z must stay in [1, 2] but starts at 0.5: the first QP is infeasible
    lbx = np.array([-np.inf, -np.inf, 1.0, -np.inf, -np.inf, -np.inf])
    ubx = np.array([np.inf, np.inf, 2.0, np.inf, np.inf, np.inf])
    solver = build_solver(bench_desc(lbx, ubx, name="bench_infeasible"), backend)
    solver.set_reference(YREF, YREF[:6])
    info = solver.solve(X0)
    assert not info.ok
    X, U = solver.solution
    assert np.all(np.isfinite(X)) and np.all(np.isfinite(U))


def test_info_record_is_flat_and_stable():
    info = SolveInfo(
        SolveStatus.QP_FAILURE, kkt=1.0, time_prep_ms=0.1, time_feedback_ms=0.2, fallback=True
    )
    d = info.as_dict()
    assert tuple(d) == INFO_KEYS
    assert d["status"] == 2.0 and d["fallback"] == 1.0
    assert d["solve_time_ms"] == pytest.approx(0.3)
    assert all(isinstance(v, float) for v in d.values())


def test_acados_unavailable_is_clear(monkeypatch):
    import aerolearn.ocp.acados_loader as acm

    monkeypatch.setattr(acm, "_ACADOS", None)
    monkeypatch.setattr(acm.ca, "__version__", "3.6.7")
    with pytest.raises(BackendUnavailableError, match=r"casadi 3\.8"):
        acm.load_acados()


def test_cascade_pieces_are_expressible():
    """§3.4.2: 12-state NMHE estimating K_F, K_tau; attitude L-NMPC on Omega_1..3, mu.

    The pieces are checked by value: the model at the hover trim is at rest, a known rotation
    maps body to world, the allocation inverts the model's wrench, the NMHE's augmented dynamics
    are the model with the estimated coefficients plus the noise rate, its residuals stack what
    (3.2) says, and one L-NMPC step turns a roll back toward level.
    """
    from aerolearn.models.allocation import Allocator
    from aerolearn.models.trim import hover_trim

    talon = load_vehicle("tricopter-talon")
    f = rigid_body_ode(talon)
    p = nominal_params(talon)

    def xdot(x, u, par=p):
        return np.asarray(f(x, u, par)).ravel()

    # hover trim: every derivative is zero (the tilted tail's side force balanced by the roll)
    trim = hover_trim(talon)
    assert abs(trim.phi) > 1e-3  # a tricopter hovers rolled
    assert np.max(np.abs(xdot(trim.state(), trim.actuators))) < 1e-9
    # a known rotation: rolled 90 deg, the body y axis is world up; yawed 90 deg, body x is world y
    x = np.zeros(12)
    x[6], x[4] = np.pi / 2, 1.0
    assert xdot(x, trim.actuators)[0:3] == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    x = np.zeros(12)
    x[8], x[3] = np.pi / 2, 1.0
    assert xdot(x, trim.actuators)[0:3] == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    # the allocation inverts the model's wrench (level, at rest: body accelerations are F/m - g
    # and I^-1 tau; the tilted tail's side force -K_F O3^2 sin(mu) is outside the allocation)
    wrench = np.array([1.1 * talon.mass * GRAVITY, 0.02, -0.03, 0.01])
    u = Allocator(talon)(wrench, clip=False)
    d = xdot(np.zeros(12), u)
    assert d[5] == pytest.approx(wrench[0] / talon.mass - GRAVITY, rel=1e-9)
    assert d[9:12] == pytest.approx(np.linalg.solve(talon.inertia, wrench[1:]), rel=1e-9)
    assert d[4] == pytest.approx(-talon.KF * u[2] ** 2 * np.sin(u[3]) / talon.mass, rel=1e-9)

    mhe = mhe_ocp(
        "cascade_nmhe",
        f,
        30,
        0.01,
        (1, 2),
        W_nu=np.ones(16),
        W_omega=np.ones(14),
        P_L=np.ones(14),
        p_bounds=(0.8 * p[1:3], 1.2 * p[1:3]),
        p_nominal=p,
    )
    assert (mhe.nx, mhe.nu, mhe.np) == (14, 18, 7)
    # augmented dynamics: the model with the estimated K_F, K_tau (states 12, 13) and the known
    # parameters as online data, constant coefficients, plus the process noise as a rate
    q = p[[0, 3, 4, 5, 6, 7, 8]]
    kf, kt = 1.1 * talon.KF, 0.9 * talon.Ktau
    X = np.r_[trim.state(), kf, kt]
    om = np.linspace(-1.0, 1.0, 14) * 1e-3
    U = np.r_[trim.actuators, om]
    p_est = p.copy()
    p_est[1:3] = kf, kt
    expect = np.r_[xdot(trim.state(), trim.actuators, p_est), 0.0, 0.0] + om / 0.01
    assert np.asarray(mhe.f(X, U, q)).ravel() == pytest.approx(expect, rel=1e-9, abs=1e-12)
    # at the nominal coefficients and without noise the trim is at rest in the NMHE's model too
    X0 = np.r_[trim.state(), p[1], p[2]]
    U0 = np.r_[trim.actuators, np.zeros(14)]
    assert np.max(np.abs(np.asarray(mhe.f(X0, U0, q)))) < 1e-9
    # residuals: [x; u; omega] per stage, the arrival term [x; p] added at stage 0, x at the end
    assert np.asarray(mhe.residual(X, U, q)).ravel() == pytest.approx(np.r_[X[:12], U])
    assert np.asarray(mhe.stage_residual_0()(X, U, q)).ravel() == pytest.approx(np.r_[X[:12], U, X])
    assert np.asarray(mhe.residual_e(X, q)).ravel() == pytest.approx(X[:12])

    hover = np.sqrt(talon.mass * GRAVITY / 3 / talon.KF)
    wx = np.r_[0, 0, 0, 0, 0, 0, 10, 10, 10, 1, 1, 1]
    lnmpc = tracking_ocp(
        "attitude_lnmpc",
        f,
        20,
        0.01,
        wx,
        [1e-4, 1e-4, 1e-4, 1.0],
        2 * wx,
        (
            None,
            None,
            np.r_[0, 0, 0, -0.5],
            np.r_[1.5 * hover] * np.r_[1, 1, 1, 0] + np.r_[0, 0, 0, 0.5],
        ),
        p0=p,
        u_guess=np.r_[hover, hover, hover, 0.0],
    )
    solver = CasadiRtiSolver(lnmpc, CasadiRtiOptions(compile=False))
    x0 = np.zeros(12)
    x0[6] = 0.05
    solver.set_reference(np.r_[np.zeros(12), hover, hover, hover, 0.0], np.zeros(12))
    info = solver.solve(x0)
    assert info.ok and np.all(np.isfinite(solver.solution[1]))
    Xs, Us = solver.solution
    # rolled right (phi > 0): tau_x = (F2 - F1) l2 must be negative, so rotor 1 spins faster,
    # and the predicted roll comes back toward level
    assert Us[0, 0] > Us[0, 1]
    assert Xs[-1, 6] < 0.8 * x0[6]
