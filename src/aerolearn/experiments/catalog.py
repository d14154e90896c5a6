"""Imports every experiment module so that they register themselves."""

from __future__ import annotations

import importlib

MODULES = (
    "aerolearn.experiments.pid",
    "aerolearn.experiments.slflc",
    "aerolearn.experiments.slflc_aerial",
    "aerolearn.experiments.nmhe",
    "aerolearn.experiments.cascade",
    "aerolearn.experiments.gp",
    "aerolearn.experiments.adhoc",
    "aerolearn.experiments.tuning",
    "aerolearn.experiments.faults",
)

for _m in MODULES:
    importlib.import_module(_m)
