"""Choose a reference by name from a configuration table (e.g. ``[reference]`` in a TOML file)."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from typing import Any

from aerolearn.config import from_mapping
from aerolearn.errors import ConfigError
from aerolearn.interfaces import Reference
from aerolearn.references.circles import (
    Circle,
    FigureEight,
    SlantedCircle,
    TwoHeightCircle,
)
from aerolearn.references.filters import filtered_velocity
from aerolearn.references.paths import Square, WallSurvey
from aerolearn.references.trajectories import (
    Hover,
    MoveToSetpoint,
    SequentialSetpoints,
    SinusoidalHover,
)


class ReferenceKind(enum.Enum):
    """The reference trajectories that an experiment can name in its configuration."""

    HOVER = "hover"
    MOVE_TO_SETPOINT = "move-to-setpoint"
    SEQUENTIAL_SETPOINTS = "sequential-setpoints"
    SINUSOIDAL_HOVER = "sinusoidal-hover"
    CIRCLE = "circle"
    TWO_HEIGHT_CIRCLE = "two-height-circle"
    SLANTED_CIRCLE = "slanted-circle"
    FIGURE_EIGHT = "figure-eight"
    SQUARE = "square"
    WALL_SURVEY = "wall-survey"


REFERENCE_CLASSES: Mapping[ReferenceKind, type] = {
    ReferenceKind.HOVER: Hover,
    ReferenceKind.MOVE_TO_SETPOINT: MoveToSetpoint,
    ReferenceKind.SEQUENTIAL_SETPOINTS: SequentialSetpoints,
    ReferenceKind.SINUSOIDAL_HOVER: SinusoidalHover,
    ReferenceKind.CIRCLE: Circle,
    ReferenceKind.TWO_HEIGHT_CIRCLE: TwoHeightCircle,
    ReferenceKind.SLANTED_CIRCLE: SlantedCircle,
    ReferenceKind.FIGURE_EIGHT: FigureEight,
    ReferenceKind.SQUARE: Square,
    ReferenceKind.WALL_SURVEY: WallSurvey,
}

#: optional key of the parameter table: wrap the reference with :func:`filtered_velocity` (s)
FILTER_KEY = "velocity_filter_tau"


def reference_from_config(
    kind: ReferenceKind | str, params: Mapping[str, Any] | None = None
) -> Reference:
    """Build the reference ``kind`` from a parameter table.

    Parameters
    ----------
    kind : a :class:`ReferenceKind` or its value (e.g. ``"circle"``)
    params : the constructor arguments of the class (e.g. ``{"radius": 1.5, "laps": 3}``); lists
        become tuples and enums are parsed from their values. The extra key
        ``velocity_filter_tau`` (s) wraps the result with :func:`filtered_velocity`.

    Returns
    -------
    Reference

    Raises
    ------
    ConfigError
        for an unknown kind, an unknown key (named) or an invalid value (field named).

    Examples
    --------
    >>> ref = reference_from_config("circle", {"radius": 1.5, "speed": 1.0, "laps": 2})
    >>> round(ref.duration, 3)
    18.85
    """
    if not isinstance(kind, ReferenceKind):
        try:
            kind = ReferenceKind(kind)
        except ValueError:
            allowed = ", ".join(repr(k.value) for k in ReferenceKind)
            raise ConfigError(f"reference.kind: {kind!r} is not one of {allowed}") from None
    table = dict(params or {})
    tau = table.pop(FILTER_KEY, None)
    ref: Reference = from_mapping(REFERENCE_CLASSES[kind], table, where=f"reference.{kind.value}")
    if tau is not None:
        if isinstance(tau, bool) or not isinstance(tau, int | float):
            raise ConfigError(f"reference.{FILTER_KEY}: expected a number, got {tau!r}")
        return filtered_velocity(ref, tau=float(tau))
    return ref
