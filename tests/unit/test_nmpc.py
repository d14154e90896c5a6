"""Position NMPC (§3.4.1.2): protocol, config, closed loop, fault handling (SPEC §9)."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.bench.ocp import MASS, CircleReference, bench_config, closed_loop, measurement12
from aerolearn.config import ConfigError
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import ShapeError
from aerolearn.interfaces import CommandKind, Controller, EstimateOutput
from aerolearn.models import GRAVITY, rk4, translational_ode
from aerolearn.ocp import Backend, SolveStatus


@pytest.fixture(scope="module")
def ctrl():
    return PositionNmpc(bench_config(Backend.CASADI_RTI))


def _fly(ctrl, n, fault=None):
    """Fly the benchmark loop; ``fault(k, meas, estimate) -> (meas, estimate)`` perturbs inputs."""
    ctrl.reset()
    plant = rk4(translational_ode(), 0.01, 10)
    ref = CircleReference()
    x = np.array([0.0, 0.0, 0.5, 0, 0, 0])
    u = np.array([0, 0, 0, MASS * GRAVITY])
    infos = []
    for k in range(n):
        meas, est = measurement12(x, u), None
        if fault is not None:
            meas, est = fault(k, meas, est)
        out = ctrl.step(k * 0.01, meas, ref, est)
        u = out.command
        assert out.kind is CommandKind.ATTITUDE_THRUST
        assert np.all(np.isfinite(u))
        assert np.all(u >= ctrl.lbu - 1e-6) and np.all(u <= ctrl.ubu + 1e-6)
        infos.append(dict(out.info))
        x = np.asarray(plant(x, u, np.array([MASS, 0, 0, 0]))).ravel()
    return x, infos


def test_protocol_and_config(tmp_path, ctrl):
    assert isinstance(ctrl, Controller) and ctrl.rate_hz == pytest.approx(100.0)
    path = tmp_path / "nmpc.toml"
    path.write_text('backend = "ipopt"\nphi_ref = -0.0414\nN = 20\n')
    cfg = PositionNmpcConfig.from_toml(path)
    assert cfg.backend is Backend.IPOPT and cfg.N == 20 and cfg.phi_ref == -0.0414
    path.write_text("horizon = 3\n")
    with pytest.raises(ConfigError, match="horizon"):
        PositionNmpcConfig.from_toml(path)
    thesis = PositionNmpcConfig()
    assert thesis.bound_mass == 1.9 and thesis.N == 30
    with pytest.raises(ShapeError):
        ctrl.step(0.0, np.zeros(6), CircleReference(), None)


def test_closed_loop_tracks_and_keeps_bounds(ctrl):
    x, infos = _fly(ctrl, 300)
    assert all(i["status"] == 0 for i in infos)
    assert set(infos[0]) == set(infos[-1])
    ref = CircleReference().evaluate(3.0).pos[0]
    assert np.linalg.norm(x[:3] - ref) < 0.5


def test_nan_state_falls_back_then_hovers_and_recovers(ctrl):
    def fault(k, meas, est):
        if 50 <= k < 70:
            meas = meas.copy()
            meas[0] = np.nan
        return meas, est

    x, infos = _fly(ctrl, 150, fault)
    bad = infos[50:70]
    assert all(i["status"] == SolveStatus.INVALID_INPUT and i["fallback"] == 1.0 for i in bad)
    assert max(i["fallback_count"] for i in bad) == 20
    assert infos[100]["status"] == 0 and infos[100]["fallback"] == 0.0
    assert np.all(np.isfinite(x)) and x[2] > 0.4


def test_injected_solver_failure_and_nan_parameter(ctrl):
    def fault(k, meas, est):
        if k == 30:
            ctrl.solver.inject_failure(15)
        if 80 <= k < 90:
            est = EstimateOutput(params=np.array([np.nan, 0.0, 0.0]), names=("m", "Fx", "Fy"))
        elif k >= 90:
            est = EstimateOutput(params=np.array([MASS, 0.0, 0.0]), names=("m", "Fx", "Fy"))
        return meas, est

    x, infos = _fly(ctrl, 150, fault)
    assert all(i["status"] == SolveStatus.SOLVER_ERROR for i in infos[30:45])
    assert infos[40]["fallback_count"] > ctrl.config.max_fallback_steps  # hover by now
    assert all(i["param_rejected"] == 1.0 and i["status"] == 0 for i in infos[80:90])
    assert infos[120]["status"] == 0 and np.all(np.isfinite(x))


def test_estimate_updates_model(ctrl):
    ctrl.reset()
    est = EstimateOutput(params=np.array([1.8, 0.5, -0.2]), names=("m", "Fx", "Fy"))
    out = ctrl.step(
        0.0, measurement12(np.array([0, 0, 1.5, 0, 0, 0.0]), np.zeros(4)), CircleReference(), est
    )
    assert np.allclose(ctrl.params[:3], [1.8, 0.5, -0.2]) and out.info["param_rejected"] == 0.0
    assert np.allclose(ctrl.solver.yref[:, 9], 1.8 * GRAVITY)
    ctrl.reset()


def _plan(ctrl):
    """The input plan of one cold step from a fixed state off the reference."""
    ctrl.reset()
    meas = measurement12(np.array([0.3, -0.2, 0.5, 0, 0, 0]), np.array([0, 0, 0, MASS * GRAVITY]))
    ctrl.step(0.0, meas, CircleReference(), None)
    return ctrl._plan.copy()


def test_weights_change_without_rebuild(ctrl):
    solver = ctrl.solver
    a = _plan(ctrl)
    ctrl.set_weights(W_u=[230, 240, 80, 0.12])  # 10x heavier inputs: a gentler plan
    b = _plan(ctrl)
    assert ctrl.solver is solver
    assert not np.allclose(a, b, atol=1e-4)
    assert np.abs(b[:, :2]).max() < np.abs(a[:, :2]).max()  # less tilt with costlier inputs
    ctrl.set_weights()  # back to the config's weights: the first plan again
    np.testing.assert_allclose(_plan(ctrl), a, atol=1e-9)


def test_quick_closed_loop_statistics():
    r = closed_loop(Backend.CASADI_RTI, 0.3)
    assert r["bound_violation"] <= 1e-6 and r["failures"] == 0


def test_warm_start_follows_the_time_that_elapsed():
    """At 50 Hz with Ts = 0.01 s, two OCP intervals pass per sample: the warm start skips two."""
    from dataclasses import replace

    cfg = replace(bench_config(Backend.CASADI_RTI), rate_hz=50.0)
    ctrl50 = PositionNmpc(cfg)
    assert ctrl50.rate_hz == 50.0 and ctrl50.intervals_per_sample() == 2
    assert PositionNmpc(bench_config(Backend.CASADI_RTI)).intervals_per_sample() == 1
    ref = CircleReference()
    meas = measurement12(np.array([0.0, 0.0, 0.5, 0, 0, 0]), np.array([0, 0, 0, MASS * GRAVITY]))
    ctrl50.step(0.0, meas, ref, None)
    plan = ctrl50._plan  # the plan the step solved for (inside its bounds)
    guess = ctrl50.solver.inputs()  # the warm start of the next sample, 20 ms = 2 intervals on
    np.testing.assert_allclose(guess[:-2], plan[2:], atol=1e-9)
    assert not np.allclose(guess[:-1], plan[1:], atol=1e-6)
    with pytest.raises(ConfigError, match="rate_hz"):
        PositionNmpcConfig(rate_hz=0.0)
