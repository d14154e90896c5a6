"""The protocol types every layer shares: references, controllers, estimators and their outputs.

This module is in the foundation layer (see ``docs/architecture.md``): it imports only
:mod:`aerolearn.errors` and NumPy, so the models, references, controllers, estimators and the
simulator can all import it. A :class:`Reference` is any time-parametrised trajectory with a
``duration``, ``evaluate`` and ``window`` (:mod:`aerolearn.references` implements it).

The simulator imports no controller or estimator: anything that satisfies :class:`Controller` or
:class:`Estimator` can be flown. Data passed through the loop is typed:

* measurements are the 12-state vector ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]``
  (world position in m, body velocity in m/s, ZYX Euler angles in rad, body rates in rad/s);
* a controller returns a :class:`ControlOutput`: a command of kind :class:`CommandKind` and a
  flat info record of floats (solve status, times, cost, adapted gains...);
* an estimator returns an :class:`EstimateOutput`: parameter estimates with names and an info record.

Info records must have the same keys at every step (the runner turns each key into a log column).
Two info keys mean something to the runner: ``offloop_wait_ms`` (ms the step spent blocked on work
done off the control loop, such as the GP's background hyperparameter fit; subtracted from the
step's measured computation time) and, in the log, ``compute_ms`` (written by the runner).

A controller may define ``use_compute_timing(mode: ComputeTiming)``; the runner calls it after
``reset()`` with the flight's :class:`ComputeTiming` (the GP-NMPC then takes its background fit as
soon as it finishes in ``REALTIME``, at its declared latency in ``DECLARED``).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from aerolearn.errors import ShapeError

#: no multirotor flies at the speed of sound (its rotor tips would be supersonic long before), m/s;
#: a reference asking for it is refused before any flight
MAX_REFERENCE_SPEED_M_S = 343.0


@dataclass(frozen=True)
class RefSample:
    """A reference evaluated at ``n`` times.

    Attributes
    ----------
    t : (n,) s
    pos : (n, 3) world position, m
    vel : (n, 3) world velocity, m/s
    acc : (n, 3) world acceleration, m/s^2
    yaw : (n,) rad
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray


@runtime_checkable
class Reference(Protocol):
    """A time-parametrised reference trajectory."""

    @property
    def duration(self) -> float:
        """Total duration of the reference, s (a field or a value derived at construction)."""

    def evaluate(self, t: np.ndarray | float) -> RefSample:
        """Evaluate at times ``t`` (s); scalars give ``n = 1``."""

    def window(self, t0: float, dt: float, n: int) -> RefSample:
        """Evaluate at ``t0 + k*dt`` for ``k = 0..n-1`` (a predictive controller's horizon)."""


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


class ComputeTiming(enum.Enum):
    """How long the runner takes a controller step to compute (when its command reaches the plant).

    A command computed from the measurement at tick ``k`` applies at tick
    ``k + ceil(latency / tick)`` (plus any :class:`~aerolearn.sim.disturbances.CommandDelay`).
    """

    #: the latency the flight declares (a run label's :data:`aerolearn.recipes.COMPUTE_LATENCY`,
    #: ``simulate(..., compute_latency_s=...)``): deterministic, the same on every machine
    DECLARED = "declared"
    #: the step's measured wall time (``time.perf_counter`` around ``controller.step``, less its
    #: ``offloop_wait_ms``): what this machine computes, not reproducible bit for bit
    REALTIME = "realtime"


#: info key of the ms a step spent blocked on work done off the loop (not computation time)
OFFLOOP_WAIT_KEY = "offloop_wait_ms"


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
