"""Infeasible references are refused before the flight, naming the real cause (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.errors import ConfigError
from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import load_vehicle
from aerolearn.references import Circle, FigureEight, Hover, MoveToSetpoint, SlantedCircle
from aerolearn.sim.runner import simulate

TRI = load_vehicle("tricopter-3dp")


class Hold:
    """Open loop: a constant attitude-thrust command; counts its steps."""

    name, rate_hz = "hold", 50.0

    def __init__(self) -> None:
        self.steps = 0

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate) -> ControlOutput:
        self.steps += 1
        return ControlOutput(np.array([0.0, 0.0, 0.0, 14.1]), CommandKind.ATTITUDE_THRUST, {})


@pytest.mark.parametrize("ramp", [0.0, 1.0])
def test_a_speed_no_multirotor_reaches_is_refused_naming_the_speed(ramp):
    for cls in (Circle, SlantedCircle):
        with pytest.raises(ConfigError, match=r"^speed: 1e\+06 m/s is a speed no multirotor"):
            cls(speed=1e6, laps=0.5, ramp=ramp)
    Circle(speed=30.0, laps=5.0, ramp=ramp)  # fast, but a speed that exists: the runner warns


def test_laps_shorter_than_the_ramps_name_the_laps_and_the_speed():
    with pytest.raises(ConfigError) as exc:
        Circle(radius=1.5, speed=5.0, laps=0.1, ramp=1.0)
    msg = str(exc.value)
    assert msg.startswith("ramp: the motion (0.1 laps of 9.42 m at 5 m/s, 1.88 s a lap) takes")
    assert "0.188 s, less than the ramp of 1 s" in msg
    with pytest.raises(ConfigError, match=r"0\.1 laps of 12 s\) takes 1\.2 s, less than the ramp"):
        FigureEight(period=12.0, laps=0.1, ramp=2.0)
    Circle(radius=1.5, speed=5.0, laps=1.0, ramp=1.0)  # 1.88 s of laps: room for the ramp


def test_a_flight_shorter_than_one_controller_period_is_refused():
    ctrl = Hold()
    with pytest.raises(ConfigError, match=r"^duration: 0\.005 s is shorter than one period"):
        simulate(TRI, ctrl, Hover(point=(0.0, 0.0, 1.0), duration=10.0), 0.005)
    assert ctrl.steps == 0


def test_any_reference_beyond_the_speed_of_sound_is_refused_before_the_flight():
    ref = MoveToSetpoint(start=(0, 0, 1), goal=(1000, 0, 1), t_start=0.5, move_time=0.5, duration=2)
    ctrl = Hold()
    with pytest.raises(ConfigError, match=r"^reference: its speed reaches 3\.75e\+03 m/s"):
        simulate(TRI, ctrl, ref, ref.duration)
    assert ctrl.steps == 0
