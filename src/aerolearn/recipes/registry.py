"""The run-label registry: the shipped labels, labels registered at run time or by entry point,
a user's ``package.module:Class`` checked against the controller protocol, and :func:`build`."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import metadata
from typing import Any

import numpy as np

from aerolearn.config import require
from aerolearn.control.hold import FrozenHold
from aerolearn.errors import ConfigError
from aerolearn.interfaces import ControlOutput, EstimateOutput, Reference
from aerolearn.models.params import VehicleParams
from aerolearn.models.trim import hover_trim
from aerolearn.recipes.labels import (
    Built,
    FlcKind,
    FlcRecipe,
    GpNmpcRecipe,
    NmpcRecipe,
    PidRecipe,
    Recipe,
)
from aerolearn.recipes.latency import COMPUTE_LATENCY, ComputeLatency, compute_latency
from aerolearn.recipes.settings import FlightSetting, LabelSettings

#: entry-point group through which installed packages add run labels
ENTRY_POINT_GROUP = "aerolearn.controllers"


# ----------------------------------------------------------------------------- registry
_RECIPES: dict[str, Recipe] = {
    "pid": PidRecipe(),
    "flc": FlcRecipe(FlcKind.FLC, "FLC with the thesis's fixed gains (4.40)"),
    "flc-i": FlcRecipe(FlcKind.FLC_I, "FLC with integral action (4.8)-(4.9)"),
    "sl-flc": FlcRecipe(FlcKind.SL_FLC, "simple-learning FLC (4.41)-(4.42)"),
    "nmpc": NmpcRecipe(False, "position NMPC (3.1), (3.6)"),
    "nmpc-nmhe": NmpcRecipe(True, "position NMPC fed by the NMHE (3.2), (3.7)"),
    "gp-nmpc": GpNmpcRecipe(),
}

#: the labels shipped with aerolearn (a user label is ``package.module:Class``)
KNOWN_LABELS = tuple(_RECIPES)


def register_label(label: str, recipe: Recipe, replace_existing: bool = False) -> None:
    """Add a run label to the registry.

    Parameters
    ----------
    label : the name used in ``controllers`` and ``--controllers``
    recipe : anything with ``description`` and ``build(label, setting, settings) -> Built``
    replace_existing : allow replacing a registered label
    """
    require(
        isinstance(label, str) and bool(label) and "," not in label, "label", "a non-empty name"
    )
    if label in _RECIPES and not replace_existing:
        raise ConfigError(f"label {label!r} is already registered")
    if not callable(getattr(recipe, "build", None)):
        raise ConfigError(f"label {label!r}: a recipe needs a build(label, setting, settings)")
    _RECIPES[label] = recipe


def registered_labels() -> tuple[str, ...]:
    """Every registered label, including those of installed entry points."""
    _load_entry_points()
    return tuple(_RECIPES)


_ENTRY_POINTS_LOADED = False


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name not in _RECIPES:
            _RECIPES[ep.name] = _LazyEntryPoint(ep)


@dataclass(frozen=True)
class _LazyEntryPoint:
    ep: Any
    description: str = "controller from an installed package"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        obj = self.ep.load()
        return _as_recipe(obj, self.ep.value).build(label, setting, settings)


def _is_user_label(label: str) -> bool:
    return ":" in label


def recipe_for(label: str) -> Recipe:
    """The recipe of ``label``: a registered name, an entry point or ``package.module:Class``.

    Raises
    ------
    ConfigError
        for an unknown label (the known ones are listed) or a ``module:Class`` that does not
        import or is not a controller.
    """
    if label in _RECIPES:
        return _RECIPES[label]
    _load_entry_points()
    if label in _RECIPES:
        return _RECIPES[label]
    if _is_user_label(label):
        module, _, attr = label.partition(":")
        try:
            obj = importlib.import_module(module)
        except ImportError as exc:
            raise ConfigError(
                f"controllers: cannot import {module!r} for {label!r}: {exc}"
            ) from None
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise ConfigError(f"controllers: {module!r} has no {attr!r} (label {label!r})")
            obj = getattr(obj, part)
        return _as_recipe(obj, label)
    raise ConfigError(
        f"controllers: unknown run label {label!r}; known: {', '.join(registered_labels())}, "
        "or package.module:Class"
    )


def check_labels(labels: Sequence[str], allowed: Sequence[str] | None = None) -> tuple[str, ...]:
    """Validate a list of run labels; unknown ones raise a :class:`ConfigError` naming them.

    ``allowed`` restricts the labels to a fixed set (an experiment with labels of its own);
    by default every registered label and any ``package.module:Class`` is accepted.
    """
    require(len(labels) > 0, "controllers", "needs at least one run label")
    require(len(set(labels)) == len(labels), "controllers", "labels must be unique")
    if allowed is not None:
        bad = [lab for lab in labels if lab not in allowed]
        require(not bad, "controllers", f"unknown run label(s) {bad}; known: {', '.join(allowed)}")
        return tuple(labels)
    known = registered_labels()
    bad = [lab for lab in labels if lab not in known and not _is_user_label(lab)]
    require(
        not bad,
        "controllers",
        f"unknown run label(s) {bad}; known: {', '.join(known)}, or package.module:Class",
    )
    return tuple(labels)


#: largest ``|Ixz| / Ixx`` the low-level attitude loop is known to fly (between the 3D-printed
#: tricopter's 0.19, which flies every shipped label, and the Talon's 1.36, which flies none)
MAX_IXZ_RATIO = 0.5


def attitude_loop_problem(vehicle: VehicleParams) -> str | None:
    """Why the low-level attitude loop cannot fly ``vehicle`` (None: it can).

    The loop scales its PX4-normalized rate gains per axis by ``I_ii`` and ignores the product of
    inertia ``Ixz``; where ``|Ixz|`` is comparable to ``Ixx`` a roll command drives the yaw and the
    roll does not follow it. Measured on ``tricopter-talon`` (``Ixz / Ixx = 1.36``): the PID in
    hover at 1 m rolls +1 deg against a -20 deg command and flies away after 5.6 s, and so does
    every attitude-thrust label on ``talon-square`` (pid, sl-flc, nmpc, nmpc-nmhe); with ``Ixz =
    0`` the same hover tracks within 8 cm. The Talon flies with the cascade labels, which command
    the rotors directly.
    """
    if vehicle.Ixx > 0 and abs(vehicle.Ixz) > MAX_IXZ_RATIO * vehicle.Ixx:
        return (
            f"its product of inertia |Ixz| = {abs(vehicle.Ixz):.4g} kg m^2 is "
            f"{abs(vehicle.Ixz) / vehicle.Ixx:.2f} x Ixx (more than {MAX_IXZ_RATIO:g}): the "
            "low-level attitude loop (per-axis torque scaling by I_ii) does not track roll "
            "commands on it and every attitude-thrust label flies away; fly it with the cascade "
            "labels (nmhe/cascade-square), which command the rotors"
        )
    return None


def build(label: str, setting: FlightSetting, settings: LabelSettings | None = None) -> Built:
    """Build the controller (and estimator) of run label ``label`` for the flight ``setting``.

    A shipped label refuses a vehicle that its low-level attitude loop cannot fly
    (:func:`attitude_loop_problem`, :class:`~aerolearn.errors.ConfigError` with the reason).

    A shipped label's controller flies inside :class:`aerolearn.control.hold.FrozenHold`: on
    frozen measurements it holds a hover on its last trusted estimate (a user's label flies as
    its class is written).
    """
    if label in KNOWN_LABELS:
        problem = attitude_loop_problem(setting.vehicle)
        if problem is not None:
            raise ConfigError(f"{label} cannot fly {setting.vehicle.name}: {problem}")
    built = recipe_for(label).build(label, setting, settings or LabelSettings())
    if label not in KNOWN_LABELS:
        return built
    lat = compute_latency(label)
    built = replace(built, compute_latency_s=lat.seconds, compute_latency_source=lat.source)

    vehicle = setting.vehicle
    hold = FrozenHold(
        built.controller, vehicle.mass, float(hover_trim(vehicle).phi), built.command_bounds
    )
    return replace(built, controller=hold)


# ----------------------------------------------------------------------------- user controllers
PROTOCOL_HELP = (
    "the controller protocol needs a `name` (str), a `rate_hz` (float, Hz, > 0), `reset()` and "
    "`step(t, measurement, reference, estimate) -> aerolearn.interfaces.ControlOutput` "
    "(see docs/experiments.md, 'Plug in a controller')"
)


def check_controller(ctrl: Any, where: str) -> None:
    """Check that ``ctrl`` follows the controller protocol; a :class:`ConfigError` says what is missing."""
    missing = []
    if not isinstance(getattr(ctrl, "name", None), str):
        missing.append("name")
    rate = getattr(ctrl, "rate_hz", None)
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0:
        missing.append("rate_hz")
    for meth in ("reset", "step"):
        if not callable(getattr(ctrl, meth, None)):
            missing.append(f"{meth}()")
    if missing:
        raise ConfigError(f"{where}: missing or invalid {', '.join(missing)}; {PROTOCOL_HELP}")


class CheckedController:
    """Wraps a user's controller and checks every answer against the protocol.

    A ``step`` that returns anything but a :class:`~aerolearn.interfaces.ControlOutput` with a
    finite 4-vector command raises a :class:`ConfigError` that says what the protocol wants.
    """

    def __init__(self, inner: Any, where: str) -> None:
        check_controller(inner, where)
        self.inner = inner
        self.where = where
        self.name: str = inner.name
        self.rate_hz = float(inner.rate_hz)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.inner.reset()

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """The wrapped controller's step, checked."""
        out = self.inner.step(t, measurement, reference, estimate)
        if not isinstance(out, ControlOutput):
            raise ConfigError(
                f"{self.where}: step() returned {type(out).__name__}, not a ControlOutput; "
                f"{PROTOCOL_HELP}"
            )
        cmd = np.asarray(out.command, dtype=float)
        if cmd.shape != (4,):
            raise ConfigError(
                f"{self.where}: step() returned a command of shape {cmd.shape}; expected (4,) "
                "([phi, theta, psi, F_z] in rad, rad, rad, N, or four actuator commands)"
            )
        return out


@dataclass(frozen=True)
class ClassRecipe:
    """A user's controller class as a recipe, checked each step.

    Built as ``cls(vehicle=...)`` when it takes a ``vehicle`` argument, else ``cls(vehicle)`` when
    it needs one positional argument, else ``cls()``.

    The class may define ``command_bounds`` (lower, upper), ``estimator`` and
    ``compute_latency_s`` (its declared computation latency, s; 0 without) attributes on its
    instances; they are used when present.

    Attributes
    ----------
    cls : the class (or factory)
    where : how the user named it, for error messages
    description : one line for listings
    """

    cls: Callable[..., Any]
    where: str
    description: str = "user controller"

    def build(self, label: str, setting: FlightSetting, settings: LabelSettings) -> Built:
        """Construct the class for the flown vehicle and wrap it in :class:`CheckedController`."""
        params: Mapping[str, inspect.Parameter]
        try:
            params = inspect.signature(self.cls).parameters
        except (TypeError, ValueError):
            params = {}
        required = [
            p
            for p in params.values()
            if p.default is inspect.Parameter.empty
            and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
        ]
        if "vehicle" in params:
            ctrl = self.cls(vehicle=setting.vehicle)
        elif required:
            ctrl = self.cls(setting.vehicle)
        else:
            ctrl = self.cls()
        bounds = getattr(ctrl, "command_bounds", None)
        if callable(bounds):
            bounds = bounds()
        est = getattr(ctrl, "estimator", None)
        lat = compute_latency(label, ctrl)
        return Built(
            CheckedController(ctrl, f"controller {self.where}"),
            est,
            bounds,
            compute_latency_s=lat.seconds,
            compute_latency_source=lat.source,
        )


def _as_recipe(obj: Any, where: str) -> Recipe:
    if callable(getattr(obj, "build", None)) and not inspect.isclass(obj):
        return obj  # already a recipe
    if inspect.isclass(obj) or callable(obj):
        return ClassRecipe(obj, where)
    raise ConfigError(f"controllers: {where!r} is neither a controller class nor a recipe")


def describe_labels() -> list[tuple[str, str]]:
    """``(label, description)`` of every registered label."""
    return [(k, getattr(_RECIPES[k], "description", "")) for k in registered_labels()]


def describe_latencies() -> list[tuple[str, ComputeLatency]]:
    """``(label, declared latency)`` of every registered label and of the cascade labels."""
    labels = [*registered_labels(), *(k for k in COMPUTE_LATENCY if k not in _RECIPES)]
    other = ComputeLatency(
        0.0, "declared when built (its class's compute_latency_s attribute), else 0"
    )
    return [(k, COMPUTE_LATENCY.get(k, other)) for k in labels]
