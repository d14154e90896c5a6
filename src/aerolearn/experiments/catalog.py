"""Imports every experiment module so that they register themselves."""

from __future__ import annotations

import importlib
import warnings

_MODULES = (
    "aerolearn.experiments.pid",
    "aerolearn.experiments.slflc",
    "aerolearn.experiments.nmhe",
)

for _m in _MODULES:
    try:
        importlib.import_module(_m)
    except ModuleNotFoundError as exc:  # a module not written yet
        if exc.name != _m:
            warnings.warn(f"experiments in {_m} unavailable: {exc}", stacklevel=2)
