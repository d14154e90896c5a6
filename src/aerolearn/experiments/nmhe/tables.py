"""Chapter 3's shared pieces: Table 3.2, the thesis rows beside ours, and the notes on the NMHE's
mass bounds and F_y estimate."""

from __future__ import annotations

import math
from typing import Any

from aerolearn.experiments import metrics
from aerolearn.experiments.base import ThesisRow
from aerolearn.experiments.flight import improvement
from aerolearn.models import GRAVITY, VehicleKind, VehicleParams, hover_trim
from aerolearn.recipes import LearningOptions

#: Table 3.2 (cm): case -> (Euclidean NMPC, Euclidean NMPC-NMHE, z NMPC, z NMPC-NMHE)
TABLE_3_2 = {
    "1": (17.72, 15.93, 5.61, 1.09),
    "2": (18.52, 13.80, 10.91, 4.59),
    "3a": (20.78, 15.15, None, None),
    "3b": (17.70, 10.47, None, None),
}


PAYLOAD_DROPS = (0.086, 0.114, 0.114, 0.143)


def _improvement(
    runs: dict[str, dict[str, Any]], key: str, a: str = "nmpc", b: str = "nmpc-nmhe"
) -> float | None:
    imp = improvement(runs, key, a, b)
    return None if imp is None else imp[1]


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.1f} %"


def _cm(runs: dict[str, dict[str, Any]], label: str, key: str) -> str:
    v = runs.get(label, {}).get(key)
    return "–" if v is None else f"{100 * v:.2f}"


def _table_rows(case: str, runs: dict[str, dict[str, Any]], z: bool = True) -> list[ThesisRow]:
    e0, e1, z0, z1 = TABLE_3_2[case]
    rows = [
        ThesisRow(
            f"case {case}: Euclidean error NMPC [cm]",
            f"{e0}",
            _cm(runs, "nmpc", "euclidean_error_mean_m"),
        ),
        ThesisRow(
            f"case {case}: Euclidean error NMPC-NMHE [cm]",
            f"{e1}",
            _cm(runs, "nmpc-nmhe", "euclidean_error_mean_m"),
        ),
        ThesisRow(
            f"case {case}: Euclidean improvement",
            _pct(metrics.improvement_pct(e0, e1)),
            _pct(_improvement(runs, "euclidean_error_mean_m")),
        ),
    ]
    if z and z0 is not None and z1 is not None:
        rows += [
            ThesisRow(
                f"case {case}: z error NMPC [cm]", f"{z0}", _cm(runs, "nmpc", "z_error_mean_m")
            ),
            ThesisRow(
                f"case {case}: z error NMPC-NMHE [cm]",
                f"{z1}",
                _cm(runs, "nmpc-nmhe", "z_error_mean_m"),
            ),
            ThesisRow(
                f"case {case}: z improvement",
                _pct(metrics.improvement_pct(z0, z1)),
                _pct(_improvement(runs, "z_error_mean_m")),
            ),
        ]
    learn = runs.get("nmpc-nmhe", {})
    if "solve_time_ms" in learn:
        rows.append(
            ThesisRow(
                "NMPC step, median [ms] (thesis: ACADO C code on a Raspberry Pi 3)",
                "4.3",
                f"{learn['solve_time_ms']['median']:.2f}",
            )
        )
    if "nmhe_solve_time_ms" in learn:
        rows.append(
            ThesisRow(
                "NMHE step, median [ms]", "6.2", f"{learn['nmhe_solve_time_ms']['median']:.2f}"
            )
        )
    return rows


def mass_bounds_note(learning: LearningOptions) -> str:
    """The NMHE mass bounds the run flew with (``learning.mass_bounds``), beside the thesis's."""
    if learning.mass_bounds is None:
        return "NMHE mass bounds: (3.7)'s rule, scaled to the vehicle (learning.mass_bounds unset)."
    lo, hi = learning.mass_bounds
    return (
        f"NMHE mass bounds are {lo:g}-{hi:g} kg here: the thesis's (3.7) 1.35 kg lower bound is "
        "above its own final mass of 0.985 kg."
    )


def fy_notes(vehicle: VehicleParams) -> list[str]:
    """The chapter-3 reports' note on the tricopter's side force, for the flown ``vehicle``.

    Empty for a quadrotor (no side force at hover); for a tricopter the force is measured from its
    hover trim, ``m g sin(phi_trim)`` (N).
    """
    if vehicle.kind is not VehicleKind.TRICOPTER:
        return []
    fy = vehicle.mass * GRAVITY * math.sin(hover_trim(vehicle).phi)
    return [
        "The 6-state model has no side force, but the tricopter's tilted tail rotor pushes "
        f"sideways (m g sin(phi_trim) = {fy:.2f} N at {vehicle.mass:g} kg): the NMHE's Fy estimate "
        "carries it, while the 'truth' columns hold only the external forces, so Fy's estimation "
        "error includes that bias."
    ]
