"""A 0.6 kg quadrotor of the user's own, from a TOML file: every recipe is built from its values,
none of the thesis tricopter's, and ``pid``, ``sl-flc`` and ``nmpc-nmhe`` fly it through a
payload drop (the walk-through of docs/own-drone.md)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from aerolearn import recipes
from aerolearn.experiments.flight import fly_scenario
from aerolearn.experiments.metrics import euclidean_error_mean_m
from aerolearn.models import load_vehicle
from aerolearn.models.params import GRAVITY
from aerolearn.recipes import FlightSetting
from aerolearn.scenarios import load_scenario

VEHICLE = """
kind = "quadrotor"
mass = 0.6
l1 = 0.08
l2 = 0.1
Ixx = 0.0025
Iyy = 0.0025
Izz = 0.0045
KF = 7.5e-7
Ktau = 1.2e-8
rotor_radius = 0.064
omega_max = 2500.0
"""
SCENARIO = """
name = "0.6 kg quadrotor drops its payload on a circle"
x0 = [0.0, 0.0, 1.2]

[flight]
vehicle = "quad06.toml"

[reference]
kind = "circle"
radius = 1.0
speed = 0.8
z = 1.2
center = [-1.0, 0.0]
laps = 1.0
ramp = 1.0

[[disturbances]]
kind = "payload-drop"
times = [4.0]
drops = [0.1]
"""
LABELS = ("pid", "sl-flc", "nmpc-nmhe")


def _tricopter_values() -> dict[str, float]:
    """The numbers that are the thesis tricopter's own (Table 3.1 and the values from it)."""
    tri = load_vehicle("tricopter-3dp")
    out = {f: float(getattr(tri, f)) for f in ("mass", "l1", "l2", "l3", "Ixx", "Iyy", "Izz")}
    out |= {"Ixz": tri.Ixz, "KF": tri.KF, "Ktau": tri.Ktau, "omega_max": tri.omega_max}
    out["weight_N"] = tri.mass * GRAVITY
    out["ground-effect case mass"] = 1.410
    out["NMPC bound mass"] = 1.9
    return out


def _numbers(obj, path="", depth=0, seen=None):
    """(path, value) of every number reachable from ``obj``'s attributes and dataclass fields."""
    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 4:
        return
    seen.add(id(obj))
    if isinstance(obj, bool):
        return
    if isinstance(obj, int | float | np.floating | np.integer):
        yield path, float(obj)
        return
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and obj.size <= 64:
            for i, v in enumerate(obj.ravel()):
                yield f"{path}[{i}]", float(v)
        return
    if isinstance(obj, tuple | list):
        for i, v in enumerate(obj[:64]):
            yield from _numbers(v, f"{path}[{i}]", depth + 1, seen)
        return
    if isinstance(obj, dict):
        for k, v in list(obj.items())[:64]:
            yield from _numbers(v, f"{path}.{k}", depth + 1, seen)
        return
    if dataclasses.is_dataclass(obj):
        items = ((f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj))
    elif type(obj).__module__.startswith("aerolearn"):
        items = vars(obj).items() if hasattr(obj, "__dict__") else ()
    else:
        return
    for k, v in items:
        yield from _numbers(v, f"{path}.{k}", depth + 1, seen)


@pytest.fixture()
def own(tmp_path: Path):
    (tmp_path / "quad06.toml").write_text(VEHICLE)
    (tmp_path / "quad06-drop.toml").write_text(SCENARIO)
    return load_scenario(tmp_path / "quad06-drop.toml")


def test_the_recipes_for_a_06_kg_quadrotor_hold_no_value_of_the_tricopter(own):
    vehicle = own.flight.load_vehicle()
    assert vehicle.mass == 0.6 and vehicle.max_torque_note.startswith("derived")
    setting = FlightSetting(vehicle, mass_range=own.mass_range())
    tri = _tricopter_values()
    for label in LABELS:
        built = recipes.build(label, setting)
        found = list(_numbers(built.controller, label)) + list(_numbers(built.estimator, "nmhe"))
        assert len(found) > 20, label  # the walk sees the configurations
        left = [
            (p, v, name)
            for p, v in found
            for name, t in tri.items()
            if math.isclose(v, t, rel_tol=1e-6) and abs(t) > 1e-9
        ]
        assert left == [], f"{label} keeps values of the tricopter: {left}"
        masses = [v for p, v in found if p.endswith(".mass")]
        assert masses and all(m == pytest.approx(0.6) for m in masses), (label, masses)
    flc = recipes.build("sl-flc", setting).controller.config
    assert (flc.x.d_hat0, flc.y.d_hat0, flc.z.d_hat0) == (0.0, 0.0, 0.0)
    est = recipes.build("nmpc-nmhe", setting).estimate_bounds["m"]
    assert est[0] <= 0.5 and 0.6 <= est[1] < 1.442  # the drop to 0.5 kg is covered


@pytest.mark.parametrize("label", LABELS)
def test_a_06_kg_quadrotor_flies_through_its_payload_drop(own, label):
    log = fly_scenario(label, own, seed=0)
    assert log.meta["exit_status"] == "ok"
    assert log.t[-1] > 8.0  # s: the whole lap
    assert euclidean_error_mean_m(log) < 0.12  # m
    m = log.truth[:, log.meta["truth_names"].index("m")]
    assert m[0] == pytest.approx(0.6) and m[-1] == pytest.approx(0.5)  # kg: the drop happened
