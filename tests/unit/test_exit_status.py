"""Honest exit statuses: a run that does not track is `diverged`, an infeasible reference is warned."""

import math
import warnings

import numpy as np
import pytest

from aerolearn.config import from_mapping
from aerolearn.experiments.base import RunContext
from aerolearn.experiments.catalog import get
from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import hover_trim, load_vehicle
from aerolearn.references import Circle, Hover
from aerolearn.sim.outcome import ExitStatus, max_total_thrust
from aerolearn.sim.runner import FeasibilityWarning, reference_feasibility, simulate
from aerolearn.sim.settings import RunnerConfig

TRI = load_vehicle("tricopter-3dp")
QUAD = load_vehicle("quad-micro")


class Rotors:
    """Open loop: constant rotor speeds (rad/s)."""

    name, rate_hz = "rotors", 50.0

    def __init__(self, omega):
        self.omega = np.asarray(omega, dtype=float)

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):
        return ControlOutput(self.omega.copy(), CommandKind.ACTUATORS, {})


def _pid_circle(speed, tmp_path):
    exp = get("pid/circle")
    cfg = exp.quick_config(from_mapping(exp.config_cls, {"speed": speed}))
    return exp.run(cfg, RunContext(seed=0, quick=True, out_dir=tmp_path, progress=False))


def test_pid_circle_at_25_m_s_is_diverged_and_warned(tmp_path):
    with pytest.warns(FeasibilityWarning, match=r"required thrust m\|a\+g\| = \d+\.\d+ N"):
        res = _pid_circle(25.0, tmp_path)
    log = res.logs["pid"]
    assert log.meta["tracking"]["mean_error_m"] > 1.0
    assert log.meta["exit_status"] == ExitStatus.DIVERGED.value
    assert log.meta["feasibility"]["problems"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FeasibilityWarning)
        ok = _pid_circle(1.0, tmp_path).logs["pid"]
    assert ok.meta["exit_status"] == ExitStatus.OK.value
    assert ok.meta["tracking"]["mean_error_m"] < 0.2
    assert ok.meta["feasibility"]["problems"] == []


def test_quadrotor_climbing_4_m_above_its_reference_is_diverged():
    trim = hover_trim(QUAD)
    x0 = trim.state((0.0, 0.0, 1.0))
    ref = Hover(point=(0, 0, 1.0), duration=3.0)
    # 4 % above the hover speeds: about 8 % excess thrust, 0.8 m/s^2 up
    climb = simulate(QUAD, Rotors(trim.actuators * 1.04), ref, 3.2, x0=x0)
    rise = climb.state[-1, 2] - 1.0
    assert 3.0 < rise < 8.0, rise
    assert climb.meta["tracking"]["altitude_excursion_m"] == pytest.approx(
        np.max(np.abs(climb.state[:, 2] - 1.0))
    )
    assert climb.meta["exit_status"] == ExitStatus.DIVERGED.value
    held = simulate(QUAD, Rotors(trim.actuators), ref, 3.2, x0=x0)
    assert held.meta["exit_status"] == ExitStatus.OK.value
    # the thresholds are configuration: a lenient runner calls the same climb ok
    lenient = RunnerConfig(diverged_altitude_m=7.0, diverged_peak_m=7.0, diverged_mean_m=7.0)
    again = simulate(QUAD, Rotors(trim.actuators * 1.04), ref, 3.2, x0=x0, config=lenient)
    assert again.meta["exit_status"] == ExitStatus.OK.value


def test_feasibility_figures_follow_the_physics():
    slow = Circle(radius=1.5, speed=1.0, z=1.5, laps=1.0)
    fig, problems = reference_feasibility(TRI, slow, slow.duration)
    assert problems == []
    # centripetal v^2/r, thrust m sqrt(g^2 + a^2), tilt atan(a/g)
    a = 1.0**2 / 1.5
    assert fig["max_acceleration_m_s2"] == pytest.approx(a, rel=1e-3)
    assert fig["max_required_thrust_n"] == pytest.approx(TRI.mass * math.hypot(9.81, a), rel=1e-3)
    assert fig["max_tilt_deg"] == pytest.approx(math.degrees(math.atan2(a, 9.81)), rel=1e-2)
    assert fig["max_thrust_n"] == pytest.approx(3 * TRI.KF * TRI.omega_max**2)
    assert max_total_thrust(QUAD) > QUAD.hover_thrust
    fast = Circle(radius=1.5, speed=8.0, z=1.5, laps=1.0)
    _, problems = reference_feasibility(TRI, fast, fast.duration)
    assert any("tilt" in p for p in problems)
