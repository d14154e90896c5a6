"""The tuned NMPC of thesis §6.3: the weight set it is tuned over and the controller built once.

The NMPC is :class:`~aerolearn.control.nmpc.PositionNmpc` on the 6-state model (6.2) with
``u^r = [0, 0, 0, 1.2 m g]``, bounds (6.3) ``0.5 m g <= F_z <= 1.8 m g``, ``|phi|, |theta| <= 35 deg``
(``m``: the vehicle's mass), ``W_N = 1.3 W_x`` and ``N = 30`` at 50 Hz. It is built once; each
weight set is applied with :meth:`~aerolearn.control.nmpc.PositionNmpc.set_weights`. The graded
flights that the tuner flies with it are :mod:`aerolearn.tuning.episodes`'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aerolearn.config import require
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.models.params import VehicleParams
from aerolearn.ocp import Backend


@dataclass(frozen=True)
class WeightSet:
    """Diagonal NMPC weights of one trial.

    Attributes
    ----------
    W_x : (6,) state weights ``[x, y, z, u, v, w]`` (1/m^2, s^2/m^2)
    W_u : (4,) input weights ``[phi, theta, psi, F_z]`` (1/rad^2, 1/N^2)
    """

    W_x: tuple[float, ...]
    W_u: tuple[float, ...]

    def __post_init__(self) -> None:
        require(len(self.W_x) == 6 and min(self.W_x) > 0, "W_x", "6 positive weights")
        require(len(self.W_u) == 4 and min(self.W_u) > 0, "W_u", "4 positive weights")

    @property
    def vector(self) -> np.ndarray:
        """``[W_x, W_u]`` as a (10,) array."""
        return np.array([*self.W_x, *self.W_u], dtype=float)

    @classmethod
    def from_vector(cls, v: Sequence[float] | np.ndarray) -> WeightSet:
        """From a (10,) ``[W_x, W_u]`` vector; any other length is an error."""
        w = [float(a) for a in v]
        if len(w) != 10:
            raise ValueError(f"a weight vector has 10 entries [W_x (6), W_u (4)], got {len(w)}")
        return cls(tuple(w[:6]), tuple(w[6:10]))


@dataclass(frozen=True)
class TunedNmpcConfig:
    """The ch. 6 NMPC's fixed design (everything except the tuned weights).

    Attributes
    ----------
    backend : OCP backend (acados; casadi-rti works too, slower)
    N : horizon (thesis 30); rate_hz : control rate, Hz (the DNN model's 50 Hz)
    thrust_ref_factor : ``u^r`` thrust as a multiple of ``m g`` (thesis 1.2)
    fz_min, fz_max : thrust bounds as multiples of ``m g`` (thesis 0.5, 1.8)
    tilt_max_deg : roll/pitch bound, deg (thesis 35)
    terminal_factor : ``W_N = terminal_factor * W_x`` (thesis 1.3)
    """

    backend: Backend = Backend.ACADOS
    N: int = 30
    rate_hz: float = 50.0
    thrust_ref_factor: float = 1.2
    fz_min: float = 0.5
    fz_max: float = 1.8
    tilt_max_deg: float = 35.0
    terminal_factor: float = 1.3

    def __post_init__(self) -> None:
        require(self.N >= 1, "N", "must be >= 1")
        require(self.rate_hz > 0, "rate_hz", "must be positive (Hz)")
        require(self.terminal_factor > 0, "terminal_factor", "must be positive")


def nmpc_config(
    vehicle: VehicleParams, weights: WeightSet, design: TunedNmpcConfig | None = None
) -> PositionNmpcConfig:
    """The :class:`PositionNmpcConfig` of the ch. 6 NMPC for ``vehicle`` with ``weights``."""
    d = design or TunedNmpcConfig()
    lo, hi = 0.5 * vehicle.mass, max(5.0, 2.0 * vehicle.mass)
    return PositionNmpcConfig(
        backend=d.backend,
        N=d.N,
        Ts=1.0 / d.rate_hz,
        W_x=tuple(weights.W_x),
        W_u=tuple(weights.W_u),
        W_N=tuple(d.terminal_factor * w for w in weights.W_x),
        phi_ref=0.0,
        mass=vehicle.mass,
        bound_mass=vehicle.mass,
        fz_min=d.fz_min,
        fz_max=d.fz_max,
        tilt_max_deg=d.tilt_max_deg,
        mass_range=(min(lo, 0.3), hi),
        thrust_ref_factor=d.thrust_ref_factor,
    )


#: a flyable starting weight set (used to build the solver and to collect flight data)
DEFAULT_WEIGHTS = WeightSet((30.0, 30.0, 40.0, 3.0, 3.0, 4.0), (30.0, 30.0, 30.0, 0.005))


class TunedNmpc:
    """The ch. 6 NMPC, built once; :meth:`apply` changes its weights at run time.

    Parameters
    ----------
    vehicle : the flown vehicle (mass for ``u^r`` and the bounds)
    design : fixed design
    """

    def __init__(self, vehicle: VehicleParams, design: TunedNmpcConfig | None = None) -> None:
        self.design = design or TunedNmpcConfig()
        self.vehicle = vehicle
        self.controller = PositionNmpc(nmpc_config(vehicle, DEFAULT_WEIGHTS, self.design))
        self.weights = DEFAULT_WEIGHTS

    def apply(self, weights: WeightSet) -> PositionNmpc:
        """Set ``weights`` (and ``W_N = 1.3 W_x``) without rebuilding; returns the controller."""
        self.weights = weights
        self.controller.set_weights(
            W_x=weights.W_x,
            W_u=weights.W_u,
            W_N=[self.design.terminal_factor * w for w in weights.W_x],
        )
        self.controller.reset()
        return self.controller
