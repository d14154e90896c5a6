"""The fault campaign's configuration and the constants its flights and report share."""

from __future__ import annotations

import math
from dataclasses import dataclass

from aerolearn.config import require
from aerolearn.recipes import CASCADE_LABELS, check_labels
from aerolearn.sim.faults import FaultKind
from aerolearn.sim.profile import PlantProfile

#: the campaign's registry name (``aerolearn run faults/campaign``), also in every flight's meta
NAME = "faults/campaign"

#: channel groups a sensor fault may hit (name -> state indices)
CHANNEL_GROUPS = {
    "all": tuple(range(12)),
    "position": (0, 1, 2),
    "velocity": (3, 4, 5),
    "attitude": (6, 7, 8),
    "rates": (9, 10, 11),
}


#: the status of a run that raised
EXCEPTION = "exception"


#: labels that take a declared measurement delay (the NMPC recipes)
DELAY_LABELS = ("nmpc", "nmpc-nmhe")


def delay_rows(delay_s: float) -> tuple[str, str]:
    """The table rows of the fixed-delay check: (undeclared, declared)."""
    return f"late-{delay_s:g}s", f"late-{delay_s:g}s-declared"


@dataclass(frozen=True)
class FaultCampaignConfig:
    """``faults/campaign``.

    Attributes
    ----------
    scenario : shipped scenario name or TOML path flown by ``labels``
    labels : run labels (recipes) flown on every fault type
    kinds : fault types (:class:`~aerolearn.sim.faults.FaultKind` values; ``none`` is the baseline)
    runs : randomized runs per fault type and label
    gp_runs : runs of ``gp-nmpc`` per fault type (None, the default: ``runs``, N = 10 per cell
        like every label); its one-time GP hyperparameter fit costs 5-20 s of CPU per run, ten
        times a whole NMPC-NMHE flight, so a shorter campaign may set fewer
    gp_long_s : seconds of data in ``gp-nmpc``'s sub-GP1 (the recipe's ``gp.long_s``, thesis 15):
        the GP predicts from then on, so it is short enough for the faults to meet an active GP
    flight_time : flight length, s (the scenario's reference is cut there)
    cascade_labels : cascade labels flown on ``cascade_kinds`` (empty: none)
    cascade_kinds : fault types the cascade flies (the model mismatches and the baseline)
    cascade_laps : laps of the cascade's square (its flight is the square's whole duration)
    settle_s : the maximum excursion is measured from this time on, s (before it the vehicle
        takes off or joins the reference; every fault's onset is later, and the whole-flight
        model mismatches are measured from then on too)
    onset_fraction : (lo, hi) onset of a fault as a fraction of the flight
    duration_fraction : (lo, hi) duration of a transient fault as a fraction of the flight
    outlier_sigma : size of an outlier, multiples of the channel's noise sigma
    mass_change : relative mass change (random sign), to the end of the flight
    inertia_change : relative inertia mismatch (random sign), whole flight
    jump_m : reference jump, m (random horizontal direction), to the end of the flight
    wind_factor : (lo, hi) wind force as a multiple of the NMHE's force bound
    drag_range : (lo, hi) unmodelled linear drag coefficient, N s/m
    saturation_range : (lo, hi) thrust cap as a fraction of the hover thrust
    late_range : (lo, hi) extra measurement delay, s
    rate_range : (lo, hi) per-sample probability of NaN, drop and solver-failure faults
    outlier_rate_range : (lo, hi) per-sample probability of an outlier
    delay_check_s : extra measurement delay of the two fixed-delay rows, s (0: no such rows):
        ``late-<d>s`` (the delay over the whole flight, not declared to the controller) and
        ``late-<d>s-declared`` (the same delay declared: the NMPC predicts the state forward)
    delay_labels : labels flown on the fixed-delay rows (those that take a declared delay), where
        they are among ``labels``
    tilt_max_deg : the tilt limit of every recipe label, deg (one for all, so that a wind beyond
        ``m g tan(tilt)`` is beyond every label's authority alike; the recipes' own: 20, and 40
        for ``gp-nmpc``)
    profile : the simulated world every flight of the campaign flies in (the faults come on top)
    """

    scenario: str = "circle"
    profile: PlantProfile = PlantProfile.FLIGHT
    labels: tuple[str, ...] = ("pid", "sl-flc", "nmpc-nmhe", "gp-nmpc")
    kinds: tuple[str, ...] = tuple(k.value for k in FaultKind)
    runs: int = 10
    gp_runs: int | None = None
    gp_long_s: float = 3.0
    flight_time: float = 20.0
    cascade_labels: tuple[str, ...] = CASCADE_LABELS
    cascade_kinds: tuple[str, ...] = (
        "none",
        "mass-change",
        "inertia-mismatch",
        "unmodelled-drag",
    )
    cascade_laps: int = 1
    settle_s: float = 4.0
    onset_fraction: tuple[float, float] = (0.25, 0.5)
    duration_fraction: tuple[float, float] = (0.05, 0.25)
    outlier_sigma: float = 10.0
    mass_change: float = 0.4
    inertia_change: float = 0.2
    jump_m: float = 5.0
    wind_factor: tuple[float, float] = (1.25, 2.0)
    drag_range: tuple[float, float] = (0.3, 1.0)
    saturation_range: tuple[float, float] = (0.8, 1.2)
    late_range: tuple[float, float] = (0.05, 0.3)
    rate_range: tuple[float, float] = (0.3, 1.0)
    outlier_rate_range: tuple[float, float] = (0.05, 0.3)
    delay_check_s: float = 0.3
    delay_labels: tuple[str, ...] = ("nmpc-nmhe",)
    tilt_max_deg: float = 20.0

    def __post_init__(self) -> None:
        check_labels(self.labels)
        require(0 < self.tilt_max_deg < 90, "tilt_max_deg", "must be in (0, 90) deg")
        require(0 <= self.delay_check_s <= 1.0, "delay_check_s", "must be in [0, 1] s")
        if self.delay_check_s > 0:
            check_labels(self.delay_labels, DELAY_LABELS)
        if self.cascade_labels:
            check_labels(self.cascade_labels, CASCADE_LABELS)
        known = {k.value for k in FaultKind}
        for name in ("kinds", "cascade_kinds"):
            bad = [k for k in getattr(self, name) if k not in known]
            require(
                not bad, name, f"unknown fault type(s) {bad}; known: {', '.join(sorted(known))}"
            )
        require(
            len(self.kinds) > 0 or bool(self.cascade_labels and self.cascade_kinds),
            "kinds",
            "needs at least one fault type",
        )
        require(isinstance(self.runs, int) and self.runs >= 1, "runs", "must be an integer >= 1")
        require(
            self.gp_runs is None or (isinstance(self.gp_runs, int) and self.gp_runs >= 1),
            "gp_runs",
            "must be an integer >= 1 or unset",
        )
        require(self.gp_long_s > 0, "gp_long_s", "must be positive (s)")
        require(
            math.isfinite(self.flight_time) and self.flight_time > 1.0,
            "flight_time",
            "must be > 1 s",
        )
        require(self.cascade_laps >= 1, "cascade_laps", "must be >= 1")
        require(self.settle_s >= 0, "settle_s", "must be >= 0 (s)")
        for name in (
            "onset_fraction",
            "duration_fraction",
            "wind_factor",
            "drag_range",
            "saturation_range",
            "late_range",
            "rate_range",
            "outlier_rate_range",
        ):
            lo, hi = getattr(self, name)
            require(
                0 <= lo <= hi and math.isfinite(hi), name, "must be (lo, hi) with 0 <= lo <= hi"
            )
        require(self.onset_fraction[1] < 1, "onset_fraction", "the onset must be inside the flight")
        for name in ("rate_range", "outlier_rate_range"):
            require(getattr(self, name)[1] <= 1, name, "probabilities are <= 1")
        require(0 <= self.mass_change < 1, "mass_change", "must be in [0, 1)")
        require(0 <= self.inertia_change < 1, "inertia_change", "must be in [0, 1)")
        require(self.jump_m >= 0 and self.outlier_sigma >= 0, "jump_m", "sizes must be >= 0")
