"""Configs hold what they say; physically impossible scenarios are refused before any flight."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aerolearn.config import (
    require_finite,
    require_int,
    require_number,
    require_vector,
    require_weights,
)
from aerolearn.control.nmpc import PositionNmpcConfig
from aerolearn.control.pid import PidConfig, PidController
from aerolearn.errors import ConfigError, ParameterError, ShapeError
from aerolearn.interfaces import ControlOutput
from aerolearn.models import load_vehicle
from aerolearn.references import Hover
from aerolearn.sim.disturbances import PayloadDrop
from aerolearn.sim.runner import simulate

TRI = load_vehicle("tricopter-3dp")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"N": 2.5}, "N"),
        ({"N": True}, "N"),
        ({"Ts": math.inf}, "Ts"),
        ({"Ts": math.nan}, "Ts"),
        ({"W_x": (22.0, 25.0, math.nan, 1.3, 1.3, 2.0)}, "W_x"),  # min() skips a later NaN
        ({"W_u": (23.0, 24.0, 80.0, math.inf)}, "W_u"),
        ({"W_N": (1.0,) * 5}, "W_N"),
        ({"rk4_steps": 1.5}, "rk4_steps"),
        ({"mass": math.nan}, "mass"),
        ({"max_fallback_steps": 2.0}, "max_fallback_steps"),
    ],
)
def test_position_nmpc_config_rejects(kwargs, field):
    with pytest.raises(ConfigError, match=rf"^{field}:"):
        PositionNmpcConfig(**kwargs)


def test_pid_config_rejects_nan_gains():
    with pytest.raises(ConfigError, match=r"pid.kp_vel"):
        PidConfig(kp_vel=(3.0, math.nan, 4.0))
    with pytest.raises(ConfigError, match=r"pid.mass"):
        PidConfig(mass=math.inf)


def test_mu_max_in_radians_below_a_right_angle():
    with pytest.raises(ParameterError, match=r"mu_max"):
        dataclasses.replace(TRI, mu_max=10.0)
    assert dataclasses.replace(TRI, mu_max=0.6).mu_max == 0.6


def test_pid_step_refuses_a_measurement_that_is_not_a_12_state():
    pid = PidController(PidConfig(mass=TRI.mass))
    ref = Hover(point=(0, 0, 1), duration=2.0)
    with pytest.raises(ShapeError, match=r"\(6,\)"):
        pid.step(0.0, np.zeros(6), ref, None)
    x = np.zeros(12)
    x[2] = 0.5
    out = pid.step(0.0, x, ref, None)  # below the reference: more thrust than hover
    assert out.command[3] > TRI.mass * 9.81 and out.info["held"] == 0.0
    x[4] = math.nan  # a dropout holds the last command
    held = pid.step(0.02, x, ref, None)
    assert held.info["held"] == 1.0 and np.array_equal(held.command, out.command)


class Never:
    name, rate_hz = "never", 50.0

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):  # pragma: no cover - must not fly
        raise AssertionError("flown although the scenario is impossible")
        return ControlOutput(np.zeros(4))


def test_payload_drop_heavier_than_the_vehicle_is_refused_before_the_flight():
    drop = PayloadDrop(times=(1.0,), drops=(2.0,))
    with pytest.raises(ConfigError, match=r"PayloadDrop\.drops.*1\.442 kg.*-0\.558"):
        simulate(TRI, Never(), Hover(point=(0, 0, 1), duration=2.0), 2.0, disturbances=(drop,))
    PayloadDrop(times=(1.0, 2.0), drops=(0.5, 0.5)).check_vehicle(TRI)  # 0.44 kg left: fine
    with pytest.raises(ConfigError, match=r"PayloadDrop\.times"):
        PayloadDrop(times=(math.nan,), drops=(0.1,))


def test_shared_validation_helpers():
    require_finite([1.0, 2.0], "f")
    with pytest.raises(ConfigError, match=r"^f:"):
        require_finite([1.0, math.nan], "f")
    with pytest.raises(ConfigError, match=r"^f:"):
        require_finite("1.0", "f")
    require_int(np.int64(3), "n", 1)
    for bad in (2.5, 3.0, True, "3"):
        with pytest.raises(ConfigError, match=r"^n:"):
            require_int(bad, "n", 1)
    with pytest.raises(ConfigError, match=r"^n: must be >= 1"):
        require_int(0, "n", 1)
    require_weights((0.0, 1.0), 2, "w")
    for bad in ((1.0,), (1.0, -1.0), (1.0, math.nan), (math.nan, 1.0)):
        with pytest.raises(ConfigError, match=r"^w:"):
            require_weights(bad, 2, "w")


def test_scalars_and_vectors_are_told_apart():
    # found by the property tests: an empty list passed a vacuous "all finite" and then crashed
    for bad in ([], [1.0], "1", None, True, math.inf):
        with pytest.raises(ConfigError, match=r"^x:"):
            require_number(bad, "x")
    require_number(np.float64(1.5), "x")
    for bad in (0.0, [1.0], [1.0, "a"], (1.0, math.nan)):
        with pytest.raises(ConfigError, match=r"^v:"):
            require_vector(bad, 2, "v")
    require_vector((0.3, 5.0), 2, "v")
    for kwargs in ({"phi_ref": []}, {"Ts": []}, {"mass_range": 0.0}, {"tilt_max_deg": [20.0]}):
        with pytest.raises(ConfigError):
            PositionNmpcConfig(**kwargs)
