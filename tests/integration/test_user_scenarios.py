"""A user's vehicle, scenario and controller, all outside the package, flown through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

SCENARIO = """
name = "my quadrotor: circle with two payload drops"
x0 = [0.0, 0.0, 1.5]

[flight]
vehicle = "myquad.toml"
# ideal: on flight the NMHE's mass estimate wanders to its lower bound 13 % of the flight (under
# the estimate's latency and coloured noise; docs/world.md)
profile = "ideal"

[reference]
kind = "circle"
radius = 1.5
speed = 1.0
center = [-1.5, 0.0]
z = 1.5
laps = 2.5

[[disturbances]]
kind = "payload-drop"
times = [6.0, 12.0]
drops = [0.08, 0.1]
"""

CONTROLLER = '''
import numpy as np

from aerolearn.models.dynamics import attitude_from_thrust_vector
from aerolearn.interfaces import ControlOutput


class LevelPd:
    """PD on position with level attitude feed-forward (world-frame velocity ~ body at small tilt)."""

    def __init__(self, vehicle):
        self.name, self.rate_hz, self.mass = "level-pd", 50.0, vehicle.mass

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):
        ref = reference.evaluate(t)
        acc = ref.acc[0] + 4.0 * (ref.pos[0] - measurement[:3]) + 3.0 * (ref.vel[0] - measurement[3:6])
        phi, theta, thrust = attitude_from_thrust_vector(self.mass * (acc + [0.0, 0.0, 9.81]), 0.0)
        return ControlOutput(np.array([phi, theta, 0.0, thrust]))


class NoRate:
    def __init__(self):
        self.name = "no-rate"

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):
        return None


class BareArray(LevelPd):
    def step(self, t, measurement, reference, estimate):
        return super().step(t, measurement, reference, estimate).command
'''


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory, user_quad_toml) -> Path:
    d = tmp_path_factory.mktemp("user")
    (d / "myquad.toml").write_text(user_quad_toml)
    (d / "drops.toml").write_text(SCENARIO)
    (d / "userpkg").mkdir()
    (d / "userpkg" / "__init__.py").write_text("")
    (d / "userpkg" / "ctrl.py").write_text(textwrap.dedent(CONTROLLER))
    return d


def _cli(user_dir: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(user_dir)}
    return subprocess.run(
        [sys.executable, "-m", "aerolearn.cli", *args],
        cwd=user_dir,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_user_vehicle_scenario_and_controller_fly_through_the_cli(user_dir):
    out = user_dir / "run"
    proc = _cli(
        user_dir,
        "run",
        "--scenario",
        "drops.toml",
        "--controllers",
        "userpkg.ctrl:LevelPd,sl-flc,nmpc-nmhe",
        "--out",
        str(out),
        "--no-progress",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((out / "metrics.json").read_text())
    runs = doc["runs"]
    assert set(runs) == {"userpkg.ctrl:LevelPd", "sl-flc", "nmpc-nmhe"}
    for label, run in runs.items():
        assert run["exit_status"] == "ok", label
    learn = runs["nmpc-nmhe"]
    assert learn["z_error_mean_m"] < 0.03
    # the NMHE's bounds follow the 1.0 kg vehicle and cover the 0.82 kg after both drops
    lo, hi = doc["extra"]["mass_range_kg"]
    assert lo == pytest.approx(0.82) and hi == pytest.approx(1.0)
    assert learn["estimation"]["m"]["at_bound_fraction"] < 0.05
    # the user's controller flew the identical scenario: same reference and same truth
    assert runs["userpkg.ctrl:LevelPd"]["euclidean_error_mean_m"] < 0.5


@pytest.mark.parametrize(
    ("label", "message"),
    [("userpkg.ctrl:NoRate", "rate_hz"), ("userpkg.ctrl:BareArray", "not a ControlOutput")],
)
def test_a_controller_that_breaks_the_protocol_gets_a_clear_error(user_dir, label, message):
    proc = _cli(
        user_dir,
        "run",
        "--scenario",
        "drops.toml",
        "--quick",
        "--controllers",
        label,
        "--out",
        str(user_dir / "bad"),
        "--no-progress",
    )
    assert proc.returncode == 2
    assert message in proc.stderr and "protocol" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_unknown_module_label_is_a_config_error(user_dir):
    proc = _cli(user_dir, "run", "--scenario", "drops.toml", "--controllers", "nopkg.x:Y")
    assert proc.returncode == 2 and "cannot import 'nopkg.x'" in proc.stderr
