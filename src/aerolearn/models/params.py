"""Vehicle parameter sets: frozen, validated dataclasses loaded from TOML.

Shipped sets live in ``aerolearn/models/vehicles/*.toml``:

* ``tricopter-3dp`` — Table 3.1 (3D-printed tilt-rotor tricopter, thesis §3.4.1 and §4.5), with the
  documented correction of I_xz (0.029763 -> 0.0029763 kg m^2, a dropped zero: the table's value
  makes the inertia tensor indefinite, I_xx I_zz < I_xz^2, which no rigid body has);
* ``tricopter-talon`` — Table 3.3 (cascade study, §3.4.2). Positive definite but its principal
  moments break the triangle inequality; kept as the thesis's simulation model, with a warning;
* ``quad-m100`` — DJI Matrice 100 (§5.2), m = 3.8 kg, other values chosen and documented in the file;
* ``quad-micro`` — the ch. 6 micro quadrotor, m = 0.89 kg, l1 = 0.073 m, l2 = 0.098 m.
"""

from __future__ import annotations

import enum
import math
import warnings
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.config import from_mapping, load_toml
from aerolearn.errors import ConfigError, ParameterError

#: gravitational acceleration used throughout, m/s^2
GRAVITY = 9.81


class VehicleKind(enum.Enum):
    """Airframe type; selects the wrench map (2.31) or (2.32)."""

    QUADROTOR = "quadrotor"
    TRICOPTER = "tricopter"


class InertiaWarning(UserWarning):
    """A parameter set is accepted but physically questionable (e.g. triangle inequality)."""


@dataclass(frozen=True)
class VehicleParams:
    """Intrinsic parameters of a multirotor.

    Attributes
    ----------
    name : identifier of the set
    kind : airframe type
    mass : kg
    l1, l2, l3 : moment arms, m. Quadrotor: l1 = x-arm (pitch), l2 = y-arm (roll), l3 unused
        (default 0). Tricopter: rotor 1 at (+l3, -l2), rotor 2 at (+l3, +l2), rotor 3 at (-l1, 0).
    Ixx, Iyy, Izz, Ixz : entries of the inertia tensor [[Ixx,0,Ixz],[0,Iyy,0],[Ixz,0,Izz]], kg m^2
        (Ixz defaults to 0, a symmetric airframe)
    Jp : propeller inertia, kg m^2 (documented; not used by the rigid-body model; default 0)
    KF : rotor force coefficient, N s^2 (F_i = KF * Omega_i^2)
    Ktau : rotor drag-moment coefficient, N m s^2 (tau_i = Ktau * Omega_i^2)
    rotor_radius : m (ground-effect model)
    omega_max : maximum rotor speed, rad/s
    mu_max : maximum tilt of the tricopter's back rotor, rad
    rotor_time_constant : first-order rotor lag, s (0 = ideal rotors)
    max_torque : torque authority of the low-level attitude loop (its torque clip, and the scale of
        the Pixhawk rate-loop gains), [x, y, z] N m. Left out (None), it is derived from the rotor
        geometry, ``KF`` and ``omega_max`` (:func:`derived_max_torque`; :attr:`max_torque_note`
        says how); the shipped vehicles give it explicitly
    ground_effect_body_factor : K_b of the multirotor ground-effect model (dimensionless), the
        airframe's own contribution to the in-ground-effect thrust; 2 is the published value for a
        quadrotor with a large central body (Sanchez-Cuevas et al. 2017)
    note : free text (provenance of the values)
    """

    name: str
    kind: VehicleKind
    mass: float
    l1: float
    l2: float
    Ixx: float
    Iyy: float
    Izz: float
    KF: float
    Ktau: float
    rotor_radius: float
    omega_max: float
    l3: float = 0.0
    Ixz: float = 0.0
    Jp: float = 0.0
    mu_max: float = math.radians(30.0)
    rotor_time_constant: float = 0.0
    max_torque: tuple[float, float, float] | None = None
    ground_effect_body_factor: float = 2.0
    note: str = ""

    def __post_init__(self) -> None:
        positive = (
            "mass",
            "l1",
            "l2",
            "Ixx",
            "Iyy",
            "Izz",
            "KF",
            "Ktau",
            "rotor_radius",
            "omega_max",
        )
        for f in positive:
            v = getattr(self, f)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParameterError(
                    f"{self.name}: {f} must be a finite positive number, got {v!r}"
                )
        nonneg = ("l3", "Jp", "mu_max", "rotor_time_constant", "ground_effect_body_factor")
        for f in (*nonneg, "Ixz"):
            v = getattr(self, f)
            if not math.isfinite(v):
                raise ParameterError(f"{self.name}: {f} must be finite, got {v!r}")
        for f in nonneg:
            if getattr(self, f) < 0:
                raise ParameterError(f"{self.name}: {f} must be >= 0, got {getattr(self, f)!r}")
        if not self.mu_max < math.pi / 2:
            raise ParameterError(
                f"{self.name}: mu_max = {self.mu_max!r} rad must be below pi/2 (90 deg): it is "
                "the back rotor's tilt limit, in radians"
            )
        if self.kind is VehicleKind.TRICOPTER and self.l3 <= 0:
            raise ParameterError(f"{self.name}: l3 must be > 0 for a tricopter, got {self.l3!r}")
        if self.hover_omega() > self.omega_max:
            raise ParameterError(
                f"{self.name}: omega_max = {self.omega_max} rad/s is below the hover speed "
                f"{self.hover_omega():.1f} rad/s"
            )
        torque = self.max_torque
        if torque is None:
            torque, note = derived_max_torque(self)
            object.__setattr__(self, "max_torque", torque)
            object.__setattr__(self, "_max_torque_note", note)
        else:
            object.__setattr__(self, "_max_torque_note", "given")
        if len(torque) != 3 or any(not (t > 0 and math.isfinite(t)) for t in torque):
            raise ParameterError(f"{self.name}: max_torque must be three positive numbers")
        eig = np.linalg.eigvalsh(self.inertia)
        if eig[0] <= 0:
            raise ParameterError(
                f"{self.name}: inertia tensor is not positive definite (Ixx*Izz - Ixz^2 = "
                f"{self.Ixx * self.Izz - self.Ixz**2:.3e} kg^2 m^4, eigenvalues {eig}); "
                "check Ixz (Table 3.1 prints 0.029763, the corrected value is 0.0029763)"
            )
        a, b, c = sorted(eig)
        if a + b < c * (1 - 1e-9):
            warnings.warn(
                f"{self.name}: principal moments {eig.round(5)} violate the triangle inequality "
                "I1 + I2 >= I3 that every rigid body obeys (kept as given)",
                InertiaWarning,
                stacklevel=3,
            )

    @property
    def inertia(self) -> np.ndarray:
        """Inertia tensor (3, 3), kg m^2."""
        return np.array(
            [[self.Ixx, 0.0, self.Ixz], [0.0, self.Iyy, 0.0], [self.Ixz, 0.0, self.Izz]],
            dtype=float,
        )

    @property
    def n_rotors(self) -> int:
        """Number of rotors (4 for a quadrotor, 3 for a tricopter)."""
        return 4 if self.kind is VehicleKind.QUADROTOR else 3

    @property
    def hover_thrust(self) -> float:
        """Total thrust at hover, N."""
        return self.mass * GRAVITY

    @property
    def max_thrust(self) -> float:
        """Largest total thrust the rotors deliver, N: ``n_rotors * KF * omega_max**2``.

        For the tricopter this is the thrust with the back rotor upright (any tilt lowers the
        vertical part). A controller's upper thrust bound above it cannot be flown.
        """
        return self.n_rotors * self.KF * self.omega_max**2

    def hover_omega(self) -> float:
        """Rotor speed at hover with equal rotor thrusts, rad/s."""
        return math.sqrt(self.hover_thrust / (self.n_rotors * self.KF))

    def rotor_positions(self) -> np.ndarray:
        """Rotor hub positions in the body x-y plane, (n_rotors, 2), m (x forward, y left; see the class docstring)."""
        l1, l2, l3 = self.l1, self.l2, self.l3
        if self.kind is VehicleKind.QUADROTOR:
            return np.array([[l1, -l2], [-l1, l2], [l1, l2], [-l1, -l2]])
        return np.array([[l3, -l2], [l3, l2], [-l1, 0.0]])

    @property
    def max_torque_note(self) -> str:
        """``"given"`` (the parameter set gives ``max_torque``) or how it was derived."""
        return str(getattr(self, "_max_torque_note", "given"))

    def with_(self, **changes: Any) -> VehicleParams:
        """A copy with some fields changed (validated again; a derived ``max_torque`` is derived
        again for the changed vehicle)."""
        if self.max_torque_note != "given" and "max_torque" not in changes:
            changes = {**changes, "max_torque": None}
        return replace(self, **changes)


def derived_max_torque(v: VehicleParams) -> tuple[tuple[float, float, float], str]:
    """Torque authority ``[x, y, z]`` (N m) of ``v`` from its rotor geometry, and how it was found.

    Each rotor can move its thrust ``dF = min(F_h, KF omega_max^2 - F_h)`` either way about the
    equal hover share ``F_h = m g / n``. Roll and pitch: ``dF`` times the sum of the rotors'
    ``|y|`` and ``|x|`` arms (:meth:`VehicleParams.rotor_positions`). Yaw: a quadrotor's rotor
    drag moments, ``n dF Ktau / KF``; a tricopter's back rotor tilted to ``mu_max``,
    ``l1 F_h sin(mu_max)`` (``mu_max`` defaults to 30 deg where the parameter set gives none).
    """
    f_h = v.hover_thrust / v.n_rotors
    f_max = v.KF * v.omega_max**2
    d_f = max(min(f_h, f_max - f_h), 0.0)
    pos = v.rotor_positions()
    tau_x = d_f * float(np.sum(np.abs(pos[:, 1])))
    tau_y = d_f * float(np.sum(np.abs(pos[:, 0])))
    if v.kind is VehicleKind.QUADROTOR:
        tau_z = v.n_rotors * d_f * v.Ktau / v.KF
        how = "rotor drag moments n dF Ktau/KF"
    else:
        tau_z = v.l1 * f_h * math.sin(v.mu_max)
        how = f"back-rotor tilt l1 F_h sin(mu_max), mu_max = {math.degrees(v.mu_max):.1f} deg"
    note = (
        f"derived from the rotors: dF = {d_f:.3g} N about the hover share {f_h:.3g} N; "
        f"roll/pitch dF x arms, yaw {how}"
    )
    if d_f <= 0:
        raise ParameterError(f"{v.name}: no thrust margin about hover to derive max_torque from")
    return (tau_x, tau_y, tau_z), note


def available_vehicles() -> list[str]:
    """Names of the shipped parameter sets."""
    root = resources.files("aerolearn.models") / "vehicles"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_vehicle(name: str, **overrides: Any) -> VehicleParams:
    """Load a shipped vehicle parameter set by name (see :func:`available_vehicles`).

    ``overrides`` replace fields before validation; an unknown field raises :class:`ConfigError`.
    """
    names = available_vehicles()
    if name not in names:
        raise ConfigError(f"unknown vehicle {name!r}; available: {', '.join(names)}")
    path = resources.files("aerolearn.models") / "vehicles" / f"{name}.toml"
    with resources.as_file(path) as p:
        data = load_toml(p)
    data = {**data, **overrides}
    data.setdefault("name", name)
    return from_mapping(VehicleParams, data, where=name)


def vehicle_from_toml(path: str | Path, **overrides: Any) -> VehicleParams:
    """Load a user's vehicle parameter set from a TOML file (same fields as the shipped ones).

    Fields a vehicle kind does not use (``l3``, ``Ixz``, ``Jp`` of a quadrotor) may be left out;
    ``overrides`` (e.g. ``mass``) replace fields before validation. The name defaults to the
    file's stem. A ``[world]`` table is not a parameter: it overrides the ``flight`` plant
    profile's values for this vehicle (see :class:`aerolearn.scenarios.FlightConfig`).
    """
    data = {**load_toml(path), **overrides}
    # a [world] table overrides the plant profile's values for this vehicle
    # (aerolearn.sim.profile.WorldOverrides, read by aerolearn.scenarios.FlightConfig)
    data.pop("world", None)
    data.setdefault("name", Path(path).stem)
    return from_mapping(VehicleParams, data, where=str(path))


def resolve_vehicle(name_or_path: str | Path, **overrides: Any) -> VehicleParams:
    """A vehicle parameter set by shipped name (``quad-micro``) or from a TOML file path.

    A path ending in ``.toml``, or naming an existing file, is read by :func:`vehicle_from_toml`;
    anything else is a shipped name for :func:`load_vehicle` (an unknown one raises
    :class:`ConfigError` with the available names). ``overrides`` (e.g. ``mass`` in kg) replace
    fields before validation. The one name-or-path lookup of the package (scenarios, the replay,
    the command line).
    """
    text = str(name_or_path)
    if text.endswith(".toml") or Path(text).is_file():
        return vehicle_from_toml(text, **overrides)
    return load_vehicle(text, **overrides)
