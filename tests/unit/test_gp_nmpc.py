"""GP-NMPC (thesis §5.4): zero GP = NMPC, per-stage parameters, fallback, learning, acados."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from aerolearn.bench.ocp import CircleReference, measurement12
from aerolearn.control.gp_nmpc import GpNmpc, GpNmpcConfig, VarianceUse, chapter5_nmpc
from aerolearn.control.nmpc import InputReference, PositionNmpc
from aerolearn.interfaces import Controller
from aerolearn.learning.gp import Hyperparameters, MixtureConfig
from aerolearn.learning.mixture import DisturbanceMixture
from aerolearn.models import GRAVITY, rk4, translational_ode

MASS = 1.442
ROOT = Path(__file__).resolve().parents[2]


class _ZeroTargets(DisturbanceMixture):
    """A mixture fed zero targets: the whole GP path runs and every prediction is exactly 0."""

    def add(self, t, xi):
        super().add(t, np.zeros(3))


def _zero_mixture(jitter=None, duplicated=False) -> DisturbanceMixture:
    """A ready mixture whose sub-GP1 holds zero targets (and whose window gets zero targets)."""
    cfg = MixtureConfig() if jitter is None else MixtureConfig(jitter=jitter)
    mix = _ZeroTargets(cfg, n_axes=3, dt=0.02)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(40, 10))
    if duplicated:
        A = np.repeat(A[:10], 4, axis=0)
    hyper = Hyperparameters((1.0,) * 10, 1.0, 0.0 if duplicated else 0.1)
    # 'set_long_term' leaves the mixture ready: the controller's data go into the window
    mix.set_long_term([hyper] * 3, np.stack([A] * 3), np.zeros((3, 40)), np.arange(40) * 0.02)
    return mix


def _fly(ctrl, n, wind=lambda t: np.zeros(3)):
    """Closed loop on the 6-state plant (10 RK4 steps per 0.02 s sample) with a wind force."""
    ctrl.reset()
    plant = rk4(translational_ode(), 0.02, 10)
    ref = CircleReference()
    x = np.array([0.0, 0.0, 1.5, 0.0, 0.0, 0.0])
    x[0:3] = ref.evaluate(0.0).pos[0]
    u = np.array([0, 0, 0, MASS * GRAVITY])
    U, E = [], []
    for k in range(n):
        t = k * 0.02
        out = ctrl.step(t, measurement12(x, u), ref, None)
        u = out.command
        assert np.all(np.isfinite(u))
        U.append(u.copy())
        E.append(np.linalg.norm(x[0:3] - ref.evaluate(t).pos[0]))
        x = np.asarray(plant(x, u, np.array([MASS, *wind(t)]))).ravel()
    return np.array(U), np.array(E), out


def _nmpc_cfg():
    return chapter5_nmpc(MASS, yaw_from_reference=False)


def test_gp_nmpc_is_a_controller():
    ctrl = GpNmpc(GpNmpcConfig(nmpc=_nmpc_cfg(), rate_hz=50.0))
    assert isinstance(ctrl, Controller)
    assert ctrl.rate_hz == 50.0


def test_zero_gp_equals_nmpc():
    cfg = GpNmpcConfig(nmpc=_nmpc_cfg(), variance_use=VarianceUse.NONE, rate_hz=50.0)
    gp = GpNmpc(cfg, mixture=_zero_mixture())
    U_gp, _, out = _fly(gp, 60)
    assert out.info["gp_active"] == 1.0  # the per-stage parameter path was used
    nm = PositionNmpc(_nmpc_cfg())
    nm.rate_hz = 50.0
    U_nm, _, _ = _fly(nm, 60)
    np.testing.assert_allclose(U_gp, U_nm, atol=1e-9)


def test_per_stage_forces_change_the_plan():
    nm = PositionNmpc(_nmpc_cfg())
    ref = CircleReference()
    x = measurement12(np.array([*ref.evaluate(0.0).pos[0], 0, 0, 0]), np.zeros(4))
    N = nm.config.N
    const = np.tile([1.0, 0.0, 0.0], (N + 1, 1))
    ramp = np.column_stack([np.linspace(0.0, 2.0, N + 1), np.zeros(N + 1), np.zeros(N + 1)])
    plans = []
    for F in (const, ramp):
        nm.reset()
        nm.set_stage_forces(F)
        nm.step(0.0, x, ref, None)
        plans.append(nm.solver.inputs().copy())
        # the solver's stage parameters are the forces, stage by stage
        np.testing.assert_allclose(nm.solver.P[:, 1:4], F)
    # stage-0 force is the same; the later stages differ, so the plans differ
    assert np.max(np.abs(plans[0] - plans[1])) > 1e-3
    nm.set_stage_forces(None)
    assert np.all(nm.solver.P[:, 1:4] == 0)


def test_fallback_on_ill_conditioned_data_and_the_nmpc_still_flies():
    mix = _zero_mixture(jitter=(0.0,), duplicated=True)
    assert mix.fallback_count == 3  # sub-GP1 could not be factorized on any axis
    ctrl = GpNmpc(GpNmpcConfig(nmpc=_nmpc_cfg(), rate_hz=50.0), mixture=mix)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        U, E, out = _fly(ctrl, 150, wind=lambda t: np.array([1.0, 0.5, 0.0]))
    assert out.info["gp_fallback_count"] == 3.0
    assert out.info["gp_Fx"] == 0.0  # the nominal model
    assert np.all(ctrl.nmpc.lbu - 1e-9 <= U) and np.all(ctrl.nmpc.ubu + 1e-9 >= U)
    # it flies exactly as the nominal NMPC does
    nm = PositionNmpc(_nmpc_cfg())
    nm.rate_hz = 50.0
    U_nm, _, _ = _fly(nm, 150, wind=lambda t: np.array([1.0, 0.5, 0.0]))
    np.testing.assert_allclose(U, U_nm, atol=1e-9)
    assert E[-1] < 0.5


def _wind(t):
    return np.array([1.5 + np.sin(2 * np.pi * t / 4.0), -1.0, 0.0])


def test_gp_nmpc_learns_a_wind_and_beats_nmpc():
    wind = _wind

    mix_cfg = MixtureConfig(long_s=3.0, window=100, fit_samples=150, fit_latency_s=1.0)
    gp = GpNmpc(GpNmpcConfig(nmpc=_nmpc_cfg(), mixture=mix_cfg, rate_hz=50.0))
    _, E_gp, out = _fly(gp, 500, wind)
    assert out.info["gp_ready"] == 1.0 and out.info["gp_fallback_count"] == 0.0
    nm = PositionNmpc(_nmpc_cfg())
    nm.rate_hz = 50.0
    _, E_nm, _ = _fly(nm, 500, wind)
    late = slice(250, None)
    assert np.mean(E_gp[late]) < 0.5 * np.mean(E_nm[late])
    # the learned stage-0 force is the wind (noise-free plant)
    assert out.info["gp_Fx"] == pytest.approx(wind(499 * 0.02 + 0.02)[0], abs=0.15)
    assert out.info["gp_Fy"] == pytest.approx(-1.0, abs=0.15)


def test_thesis_nmhe_input_reference():
    cfg = chapter5_nmpc(MASS, input_reference=InputReference.THESIS_NMHE, yaw_from_reference=False)
    nm = PositionNmpc(cfg)
    nm.params = np.array([MASS, 0.3, 0.2, 0.5])
    ref = CircleReference()
    assert nm._set_reference(0.0, ref)
    yref = nm.solver.yref
    np.testing.assert_allclose(yref[:, 9], 1.2 * MASS * GRAVITY - 2 * 0.5)
    np.testing.assert_allclose(yref[:, 7], 0.0)


ACADOS = """
import json, sys, numpy as np
from aerolearn.ocp import acados_available
ok, why = acados_available()
if not ok:
    print(json.dumps({"skip": why})); sys.exit(0)
sys.path.insert(0, "tests/unit")
from dataclasses import replace
from test_gp_nmpc import _fly, _nmpc_cfg, _wind, MixtureConfig, GpNmpc, GpNmpcConfig
from aerolearn.control.nmpc import PositionNmpc
cfg = replace(_nmpc_cfg(), backend="acados")
mix_cfg = MixtureConfig(long_s=3.0, window=100, fit_samples=150, fit_latency_s=1.0)
gp = GpNmpc(GpNmpcConfig(nmpc=cfg, mixture=mix_cfg, rate_hz=50.0))
U, E, o = _fly(gp, 500, _wind)
nm = PositionNmpc(cfg)
nm.rate_hz = 50.0
U_nm, E_nm, _ = _fly(nm, 500, _wind)
print(json.dumps({"ready": o.info["gp_ready"], "E_gp": float(np.mean(E[250:])),
                  "E_nm": float(np.mean(E_nm[250:])),
                  "U_early": float(np.max(np.abs(U[:140] - U_nm[:140])))}))
"""


@pytest.mark.acados
def test_gp_nmpc_on_acados():
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(ACADOS)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=ROOT,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert proc.returncode == 0 and lines, proc.stderr[-2000:]
    res = json.loads(lines[-1])
    if "skip" in res:
        pytest.skip(f"acados unavailable: {res['skip']}")
    assert res["ready"] == 1.0
    # before sub-GP1 is built the per-stage (zero) forces give exactly the NMPC's plan
    assert res["U_early"] < 1e-9
    assert res["E_gp"] < 0.5 * res["E_nm"]


class _FixedVariance(DisturbanceMixture):
    """A ready mixture predicting zero force with a given one-step variance (N^2) per axis."""

    var = np.zeros(3)

    @property
    def ready(self) -> bool:
        return True

    def predict_horizon(self, steps, moment_matching=True):
        return np.zeros((steps, 3)), np.tile(self.var, (steps, 1))


@pytest.mark.parametrize("use", [VarianceUse.TIGHTEN, VarianceUse.NONE])
def test_bound_backoff_follows_the_variance_and_is_set_only_when_it_changes(use):
    mix = _FixedVariance(MixtureConfig(), n_axes=3, dt=0.02)
    cfg = GpNmpcConfig(nmpc=_nmpc_cfg(), rate_hz=50.0, variance_use=use)
    ctrl = GpNmpc(cfg, mixture=mix)
    base_lb, base_ub = ctrl.nmpc.lbu.copy(), ctrl.nmpc.ubu.copy()
    calls = []
    set_bounds = ctrl.nmpc.solver.set_bounds
    ctrl.nmpc.solver.set_bounds = lambda **kw: (calls.append(kw), set_bounds(**kw))
    ref = CircleReference()
    x = measurement12(np.array([*ref.evaluate(0.0).pos[0], 0, 0, 0]), np.zeros(4))
    mg = MASS * GRAVITY
    for k, var in enumerate(([0.04, 0.09, 0.25], [0.04, 0.09, 0.25], [1.0, 0.0, 4.0])):
        mix.var = np.array(var)
        ctrl.step(0.02 * k, x, ref, None)
        d_tilt = math.atan(1.96 * np.sqrt(max(var[0], var[1])) / mg)
        d_f = 1.96 * np.sqrt(var[2])
        if use is VarianceUse.NONE:
            d_tilt = d_f = 0.0
        delta = np.array([d_tilt, d_tilt, 0.0, d_f])
        want_lb = base_lb + delta
        want_ub = base_ub - delta
        np.testing.assert_allclose(ctrl.nmpc.lbu, want_lb, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ctrl.nmpc.ubu, want_ub, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(ctrl.nmpc.solver.lbu, ctrl.nmpc.lbu)
        np.testing.assert_array_equal(ctrl.nmpc.solver.ubu, ctrl.nmpc.ubu)
    # TIGHTEN: set at the first step and when the variance changed, not for the same variance
    assert len(calls) == (2 if use is VarianceUse.TIGHTEN else 0)
