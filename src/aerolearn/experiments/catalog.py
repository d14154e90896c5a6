"""Every experiment, imported so that it registers, and the lookups of the registry.

``aerolearn list`` prints :func:`describe`; ``aerolearn run NAME`` runs :func:`get` ``(NAME)``.
An experiment module registers its classes with :func:`aerolearn.experiments.base.register` when
it is imported; this module imports them all at its top, so whoever looks a name up here finds
every experiment (and no experiment module imports this one: the registry has no cycle).
"""

from __future__ import annotations

import aerolearn.experiments.adhoc
import aerolearn.experiments.faults.campaign
import aerolearn.experiments.gp.quarry_switch
import aerolearn.experiments.gp.wind_sweep
import aerolearn.experiments.gp.wind_wall
import aerolearn.experiments.nmhe.cascade_square
import aerolearn.experiments.nmhe.ground_effect
import aerolearn.experiments.nmhe.levels
import aerolearn.experiments.nmhe.payload_drop
import aerolearn.experiments.nmhe.wind
import aerolearn.experiments.pid.circle
import aerolearn.experiments.slflc.ground_effect
import aerolearn.experiments.slflc.levels
import aerolearn.experiments.slflc.mass_variation
import aerolearn.experiments.slflc.second_order
import aerolearn.experiments.slflc.wind_hover
import aerolearn.experiments.tuning.benchmark
import aerolearn.experiments.tuning.calibrate
import aerolearn.experiments.tuning.evaluate
import aerolearn.experiments.tuning.fine_tune
import aerolearn.experiments.tuning.train_model
from aerolearn.errors import UnknownExperimentError
from aerolearn.experiments.base import _REGISTRY, Experiment

#: the modules that register experiments, by chapter (imported above for that)
MODULES = (
    aerolearn.experiments.pid.circle,
    aerolearn.experiments.nmhe.payload_drop,
    aerolearn.experiments.nmhe.ground_effect,
    aerolearn.experiments.nmhe.wind,
    aerolearn.experiments.nmhe.levels,
    aerolearn.experiments.nmhe.cascade_square,
    aerolearn.experiments.slflc.second_order,
    aerolearn.experiments.slflc.mass_variation,
    aerolearn.experiments.slflc.ground_effect,
    aerolearn.experiments.slflc.wind_hover,
    aerolearn.experiments.slflc.levels,
    aerolearn.experiments.gp.wind_wall,
    aerolearn.experiments.gp.quarry_switch,
    aerolearn.experiments.gp.wind_sweep,
    aerolearn.experiments.tuning.train_model,
    aerolearn.experiments.tuning.calibrate,
    aerolearn.experiments.tuning.benchmark,
    aerolearn.experiments.tuning.fine_tune,
    aerolearn.experiments.tuning.evaluate,
    aerolearn.experiments.faults.campaign,
    aerolearn.experiments.adhoc,
)


def names() -> list[str]:
    """All registered experiment names, sorted."""
    return sorted(_REGISTRY)


def get(name: str) -> Experiment:
    """An instance of the experiment registered as ``name``."""
    if name not in _REGISTRY:
        raise UnknownExperimentError(
            f"no experiment {name!r}; available: {', '.join(sorted(_REGISTRY))}"
        )
    return _REGISTRY[name]()


def describe() -> list[tuple[str, str]]:
    """``(name, description)`` of every experiment."""
    return [(n, get(n).description) for n in names()]
