"""Reference trajectories (position, velocity, acceleration, yaw) and horizon windows.

Every reference implements :class:`Reference` (``duration``, ``evaluate(t)``,
``window(t0, dt, n)``); see :mod:`aerolearn.references.trajectories`, :mod:`aerolearn.references.circles` and
:mod:`aerolearn.references.paths` for the thesis scenarios and :func:`reference_from_config` to pick
one from a configuration table.
"""

from __future__ import annotations

from aerolearn.interfaces import Reference, RefSample
from aerolearn.references.circles import (
    Circle,
    FigureEight,
    HeightSection,
    SlantedCircle,
    TwoHeightCircle,
)
from aerolearn.references.factory import REFERENCE_CLASSES, ReferenceKind, reference_from_config
from aerolearn.references.filters import FilteredVelocity, filtered_velocity
from aerolearn.references.paths import Square, WallSurvey
from aerolearn.references.trajectories import (
    Hover,
    MoveToSetpoint,
    SequentialSetpoints,
    SinusoidalHover,
    random_setpoints,
)

__all__ = [
    "REFERENCE_CLASSES",
    "Circle",
    "FigureEight",
    "FilteredVelocity",
    "HeightSection",
    "Hover",
    "MoveToSetpoint",
    "RefSample",
    "Reference",
    "ReferenceKind",
    "SequentialSetpoints",
    "SinusoidalHover",
    "SlantedCircle",
    "Square",
    "TwoHeightCircle",
    "WallSurvey",
    "filtered_velocity",
    "random_setpoints",
    "reference_from_config",
]
