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
