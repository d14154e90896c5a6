"""How a flight ended and what the vehicle can give: the exit statuses, the rotors' thrust limit
and the tracking figures (:func:`aerolearn.sim.runner.simulate` sets the status from them; its
module gives the thresholds)."""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import numpy as np

from aerolearn.interfaces import (
    CommandKind,
)
from aerolearn.models.params import VehicleParams


class ExitStatus(enum.Enum):
    """How a run ended."""

    OK = "ok"
    FLY_AWAY = "fly-away"
    CRASH = "crash"
    NON_FINITE = "non-finite"
    #: flew to the end without tracking (see :class:`~aerolearn.sim.settings.RunnerConfig`'s ``diverged_*`` thresholds)
    DIVERGED = "diverged"


def thrust_bound_problem(vehicle: VehicleParams, kind: str, upper: Sequence[float]) -> str | None:
    """Where an attitude-thrust command's upper thrust bound ``upper[3]`` (N) exceeds the rotors'
    total thrust :func:`max_total_thrust`: the sentence that says so (None otherwise, and for an
    actuator command)."""
    if kind != CommandKind.ATTITUDE_THRUST.value or len(upper) != 4:
        return None
    hi, cap = float(upper[3]), max_total_thrust(vehicle)
    if not math.isfinite(hi) or hi <= cap * (1.0 + 1e-9):
        return None
    return (
        f"the configured bound {hi:.1f} N exceeds the rotors' {cap:.1f} N "
        f"(n K_F omega_max^2 of {vehicle.name}): commands above it are not delivered"
    )


def max_total_thrust(vehicle: VehicleParams) -> float:
    """The rotors' maximum total thrust ``n KF omega_max^2``, N (tail tilt ignored)."""
    return vehicle.n_rotors * vehicle.KF * vehicle.omega_max**2


def tracking_figures(log_pos: np.ndarray, ref_pos: np.ndarray) -> dict[str, float]:
    """Mean and peak position error and the altitude excursion ``max |z - z_ref|`` (m).

    Rows with a non-finite value are skipped; without any row every figure is NaN.
    """
    ok = np.all(np.isfinite(log_pos), axis=1) & np.all(np.isfinite(ref_pos), axis=1)
    if not np.any(ok):
        return {
            "mean_error_m": math.nan,
            "peak_error_m": math.nan,
            "altitude_excursion_m": math.nan,
        }
    e = log_pos[ok] - ref_pos[ok]
    n = np.linalg.norm(e, axis=1)
    return {
        "mean_error_m": float(np.mean(n)),
        "peak_error_m": float(np.max(n)),
        "altitude_excursion_m": float(np.max(np.abs(e[:, 2]))),
    }
