"""Small protocols through which the runner drives controllers and estimators.

The simulator imports no controller or estimator: anything that satisfies :class:`Controller` or
:class:`Estimator` can be flown. Data passed through the loop is typed:

* measurements are the 12-state vector ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]``
  (world position in m, body velocity in m/s, ZYX Euler angles in rad, body rates in rad/s);
* a controller returns a :class:`ControlOutput`: a command of kind :class:`CommandKind` and a
  flat info record of floats (solve status, times, cost, adapted gains...);
* an estimator returns an :class:`EstimateOutput`: parameter estimates with names and an info record.

Info records must have the same keys at every step (the runner turns each key into a log column).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from aerolearn.errors import ShapeError
from aerolearn.references.base import Reference


class CommandKind(enum.Enum):
    """What a controller's command vector means."""

    #: ``[phi_des, theta_des, psi_des, F_z]`` (rad, rad, rad, N) for the low-level attitude loop.
    ATTITUDE_THRUST = "attitude-thrust"
    #: actuator commands sent straight to the rotors: ``[Omega_1..Omega_4]`` (rad/s) for a
    #: quadrotor, ``[Omega_1, Omega_2, Omega_3, mu]`` (rad/s, rad) for a tricopter.
    ACTUATORS = "actuators"


def state_measurement(measurement: np.ndarray, who: str = "measurement") -> np.ndarray:
    """``measurement`` as a float 12-state vector (m, m/s, rad, rad/s; see :mod:`aerolearn.models`).

    Raises :class:`~aerolearn.errors.ShapeError` naming ``who`` when it does not have shape
    ``(12,)`` (a programming error, not a sensor fault: non-finite entries pass through).
    """
    x = np.asarray(measurement, dtype=float)
    if x.shape != (12,):
        raise ShapeError(f"{who}: expected a 12-state of shape (12,), got shape {x.shape}")
    return x


@dataclass(frozen=True)
class ControlOutput:
    """A controller's answer for one step."""

    command: np.ndarray
    kind: CommandKind = CommandKind.ATTITUDE_THRUST
    info: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class EstimateOutput:
    """An estimator's answer for one step: estimated parameters (and optionally states)."""

    params: np.ndarray
    names: tuple[str, ...]
    info: Mapping[str, float] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """A feedback controller driven by the runner at ``rate_hz``."""

    name: str
    rate_hz: float

    def reset(self) -> None:
        """Forget all internal state (warm starts, integrators, adapted gains)."""

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """Compute the command at time ``t`` (s) from the 12-state ``measurement``."""


@runtime_checkable
class Estimator(Protocol):
    """An online estimator driven by the runner at ``rate_hz``."""

    name: str
    rate_hz: float

    def reset(self) -> None:
        """Forget all internal state."""

    def update(self, t: float, measurement: np.ndarray, command: np.ndarray) -> EstimateOutput:
        """Fold in the measurement at ``t`` and the last command applied; return the estimate."""
