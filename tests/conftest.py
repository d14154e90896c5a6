"""Shared test configuration."""

import os

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("AEROLEARN_NO_PROGRESS", "1")

try:  # tests convert CasADi DMs with numpy freely; keep casadi's legacy conversion, silently
    import casadi as _ca

    _ca.GlobalOptions.setNumpyMode(-1)
except AttributeError:
    pass


import pytest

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
