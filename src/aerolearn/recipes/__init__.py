"""Run labels as typed recipes: one registry of controllers (and their estimators).

A *run label* (``pid``, ``flc``, ``flc-i``, ``sl-flc``, ``nmpc``, ``nmpc-nmhe``, or a user's
``package.module:Class``) names one :class:`Recipe`. A recipe turns the flown vehicle and the
scenario's known facts (:class:`FlightSetting`) plus the experiment's typed overrides
(:class:`LabelSettings`) into a :class:`Built`: the controller, its estimator, and the bounds the
metrics check. The same label is the same recipe wherever it flies.

Rules that depend on the vehicle or the scenario live here and only here:

* NMPC thrust bounds come from the flown vehicle (:func:`nmpc_thrust_bounds`): the upper one is
  (3.6)'s ``1.7 bound_mass g`` with ``bound_mass = 1.9 kg * m / 1.442 kg`` (the thesis's maximum
  take-off mass for its tricopter, :func:`mass_scale`), no higher than the rotors' total thrust
  ``VehicleParams.max_thrust`` (capped, with a :class:`ThrustBoundWarning` and a note); the lower
  one is (3.6)'s factor 0.5 times the weight of the *lightest* mass the scenario reaches (after
  every payload drop), so that it stays below the hover thrust of any mass down to half of it
  (the thesis's ``0.5 * 1.9 kg * g`` is above the hover thrust of a vehicle that lost 40 %).
* NMHE mass bounds (``learning.mass_bounds`` unset) are the thesis's (3.7) 1.35-2.0 kg scaled by
  the take-off mass (:data:`THESIS_NMHE_MASS`, :func:`mass_scale`) and widened to cover 95-105 % of the
  scenario's known mass range (the mass after every payload drop, the apparent mass in ground
  effect). Bounds an experiment sets explicitly are
  kept; when they do not cover that range the run warns and its report names the bound.
* The NMHE force bound (``learning.force_bound`` unset) is (3.7)'s 4 N scaled the same way, and
  so is the NMHE's arrival prior of the mass (1.85 kg for the thesis's tricopter).

* Every label declares its computation latency (:data:`COMPUTE_LATENCY`, one table with its
  sources): the time from a measurement until the command computed from it reaches the plant in
  the simulator's default ``ComputeTiming.DECLARED`` (:mod:`aerolearn.sim.runner`). A user's
  ``package.module:Class`` declares 0 unless its class has a ``compute_latency_s`` attribute (s).
  ``aerolearn show labels`` prints the table.

Controllers know no experiment: the recipes import controllers, never the other way round.

Modules: :mod:`~aerolearn.recipes.settings` (the thesis's scaled values, :class:`FlightSetting`,
:class:`LabelSettings`), :mod:`~aerolearn.recipes.latency` (:data:`COMPUTE_LATENCY`),
:mod:`~aerolearn.recipes.labels` (the shipped recipes, :class:`Built`),
:mod:`~aerolearn.recipes.registry` (the label registry, user labels, :func:`build`) and
:mod:`~aerolearn.recipes.cascade` (the cascade labels). Every public name is importable from
``aerolearn.recipes``.
"""

from __future__ import annotations

from aerolearn.recipes.cascade import (
    CASCADE_LABELS,
    LoopDelays,
    build_cascade,
    declared_delays,
)
from aerolearn.recipes.labels import (
    Built,
    FlcKind,
    FlcRecipe,
    GpNmpcRecipe,
    NmpcRecipe,
    PidRecipe,
    Recipe,
)
from aerolearn.recipes.latency import (
    COMPUTE_LATENCY,
    MEASURED_ON,
    USER_LATENCY_SOURCE,
    USER_NO_LATENCY_SOURCE,
    ComputeLatency,
    compute_latency,
)
from aerolearn.recipes.registry import (
    ENTRY_POINT_GROUP,
    KNOWN_LABELS,
    MAX_IXZ_RATIO,
    PROTOCOL_HELP,
    CheckedController,
    ClassRecipe,
    attitude_loop_problem,
    build,
    check_controller,
    check_labels,
    describe_labels,
    describe_latencies,
    recipe_for,
    register_label,
    registered_labels,
)
from aerolearn.recipes.settings import (
    FLCI_GAIN_RATIO,
    THESIS_BOUND_MASS,
    THESIS_MASS,
    THESIS_NMHE_FORCE,
    THESIS_NMHE_MASS,
    BoundsWarning,
    FlcOptions,
    FlightSetting,
    GpOptions,
    LabelSettings,
    LearningOptions,
    NmheParams,
    NmpcWeights,
    default_backend,
    mass_scale,
    nmpc_thrust_bounds,
)

__all__ = [
    "CASCADE_LABELS",
    "COMPUTE_LATENCY",
    "ENTRY_POINT_GROUP",
    "FLCI_GAIN_RATIO",
    "KNOWN_LABELS",
    "MAX_IXZ_RATIO",
    "MEASURED_ON",
    "PROTOCOL_HELP",
    "THESIS_BOUND_MASS",
    "THESIS_MASS",
    "THESIS_NMHE_FORCE",
    "THESIS_NMHE_MASS",
    "USER_LATENCY_SOURCE",
    "USER_NO_LATENCY_SOURCE",
    "BoundsWarning",
    "Built",
    "CheckedController",
    "ClassRecipe",
    "ComputeLatency",
    "FlcKind",
    "FlcOptions",
    "FlcRecipe",
    "FlightSetting",
    "GpNmpcRecipe",
    "GpOptions",
    "LabelSettings",
    "LearningOptions",
    "LoopDelays",
    "NmheParams",
    "NmpcRecipe",
    "NmpcWeights",
    "PidRecipe",
    "Recipe",
    "attitude_loop_problem",
    "build",
    "build_cascade",
    "check_controller",
    "check_labels",
    "compute_latency",
    "declared_delays",
    "default_backend",
    "describe_labels",
    "describe_latencies",
    "mass_scale",
    "nmpc_thrust_bounds",
    "recipe_for",
    "register_label",
    "registered_labels",
]
