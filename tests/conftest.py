"""Shared test configuration."""

import os

import matplotlib
import numpy as np

matplotlib.use("Agg")
os.environ.setdefault("AEROLEARN_NO_PROGRESS", "1")

try:  # tests convert CasADi DMs with numpy freely; keep casadi's legacy conversion, silently
    import casadi as _ca

    _ca.GlobalOptions.setNumpyMode(-1)
except AttributeError:
    pass


from dataclasses import dataclass

import pytest

from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.recipes import Built, register_label

#: a 1.0 kg quadrotor of a user's own: only the fields a quadrotor uses
USER_QUAD_TOML = """
kind = "quadrotor"
mass = 1.0
l1 = 0.12
l2 = 0.12
Ixx = 0.011
Iyy = 0.011
Izz = 0.02
KF = 6.0e-6
Ktau = 1.0e-7
rotor_radius = 0.1
omega_max = 1100.0
"""


@pytest.fixture(scope="session")
def user_quad_toml() -> str:
    """The vehicle TOML text of a user's 1.0 kg quadrotor."""
    return USER_QUAD_TOML


class _Raiser:
    """A user's controller that raises ``RuntimeError("planted failure")`` after ``after_s``."""

    name, rate_hz = "raiser", 50.0

    def __init__(self, after_s: float) -> None:
        self.after_s = after_s

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate):
        if t > self.after_s:
            raise RuntimeError("planted failure")
        return ControlOutput(np.array([0.0, 0.0, 0.0, 14.1]), CommandKind.ATTITUDE_THRUST, {})


@pytest.fixture
def raiser_label():
    """Register the run label ``test-raiser`` (a controller raising after ``after_s``, default
    0.5 s); call the fixture's value with another time to re-register it. Yields the label."""

    def register(after_s: float = 0.5) -> str:
        @dataclass(frozen=True)
        class RaiserRecipe:
            description: str = "raises (tests)"

            def build(self, label, setting, settings) -> Built:
                return Built(_Raiser(after_s))

        register_label("test-raiser", RaiserRecipe(), replace_existing=True)
        return "test-raiser"

    register()
    return register
