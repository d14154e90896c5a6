"""A report's opening sentence and its bound notes follow the configuration that flew.

Before, the descriptions were constants: ``nmhe/wind-circle`` at fan level 3 still said "level 2",
``slflc/mass-variation`` with other drops still listed 86 -> 114 -> 114 -> 143 g, and
``gp/wind-wall`` always said that no tilt bound was active.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest

from aerolearn.experiments import catalog
from aerolearn.experiments.flight import FlightConfig
from aerolearn.experiments.run import run_experiment
from aerolearn.log import Log
from aerolearn.sim.wind import WindLevel


def _changed(name: str):
    """``(config, phrases)``: a non-default configuration and what its description must say."""
    exp = catalog.get(name)
    cfg = exp.default_config()
    changes: dict = {}
    phrases: list[str] = []
    if hasattr(cfg, "controllers"):
        labels = ("nmpc",) if "nmpc" in cfg.controllers else cfg.controllers[:1]
        changes["controllers"] = labels
        phrases.append(f"{labels[0]} on the ")
    if hasattr(cfg, "flight"):
        changes["flight"] = replace(cfg.flight, vehicle="quad-micro")
        phrases.append("quad-micro")
    if name == "nmhe/wind-circle" or name == "nmhe/wind-hover":
        changes["level"] = WindLevel.LEVEL_3
        phrases += ["level 3", "3.8-4.2 m/s"]
    if name in ("nmhe/payload-drop", "slflc/mass-variation"):
        changes["drops"] = (0.05, 0.07)
        phrases += ["two payload drops of 50 -> 70 g"]
    if name == "pid/circle":
        changes["radius"] = 2.25
        phrases.append("2.25 m circle")
    if name in ("nmhe/ground-effect", "slflc/ground-effect"):
        changes["z_low"] = 0.2
        phrases.append("and 0.2 m in ground effect")
    if name == "slflc/wind-hover":
        changes["speed_range"] = (3.0, 3.5)
        phrases.append("3-3.5 m/s")
    if name in ("gp/wind-wall", "gp/quarry-switch"):
        changes["wind"] = replace(cfg.wind, f_m=5.5)
        phrases.append("f_m = 5.5 N")
    if name == "gp/quarry-switch":
        changes.pop("controllers", None)
        phrases = [p for p in phrases if not p.endswith(" on the ")]
        changes["switch_s"] = 17.0
        phrases.append("data for 17 s")
    if name == "nmhe/cascade-square":
        changes = {"vehicle": "tricopter-3dp", "side": 2.5, "drift_amplitude": 0.1}
        phrases = ["tricopter-3dp", "2.5 m square", "±10 %"]
    return replace(cfg, **changes), phrases


DESCRIBED = [
    "gp/quarry-switch",
    "gp/wind-wall",
    "nmhe/cascade-square",
    "nmhe/ground-effect",
    "nmhe/payload-drop",
    "nmhe/wind-circle",
    "nmhe/wind-hover",
    "pid/circle",
    "slflc/ground-effect",
    "slflc/mass-variation",
    "slflc/wind-hover",
]


@pytest.mark.parametrize("name", DESCRIBED)
def test_the_description_states_the_configured_values(name):
    exp = catalog.get(name)
    cfg, phrases = _changed(name)
    text = exp.describe(cfg)
    for p in phrases:
        assert p in text, (name, p, text)
    # the thesis's own values are named as the thesis's, not as this run's
    assert "thesis" in text or name == "pid/circle"  # pid/circle is no thesis case


def test_every_experiment_with_values_in_its_catalogue_line_describes_itself():
    # a catalogue line that names a value of a scenario (a speed, a mass, a level, a vehicle) is
    # not the report's sentence: each such experiment generates its own
    value = re.compile(r"\d+(\.\d+)? ?(m/s|m\b|g\b|kg|s\b)|level \d|M100|Talon|tricopter")
    for name in catalog.names():
        exp = catalog.get(name)
        if value.search(exp.description.split("(thesis")[0]):
            assert name in DESCRIBED, name


def _fly(tmp_path, name, toml):
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = tmp_path / f"{name.replace('/', '_')}.toml"
    cfg.write_text(toml)
    out = tmp_path / name.replace("/", "_")
    run_experiment(name, config_file=cfg, quick=True, out=out, progress=False)
    return out, (out / "report.md").read_text()


def test_reports_follow_a_changed_configuration(tmp_path):
    out, report = _fly(tmp_path, "nmhe/wind-circle", 'controllers = ["nmpc"]\nlevel = 3\n')
    head = report.splitlines()[2]
    assert "level 3 (3.8-4.2 m/s)" in head and "level 2 (" not in head
    assert json.loads((out / "metrics.json").read_text())["config"]["level"] == 3

    _, report = _fly(
        tmp_path, "slflc/mass-variation", 'controllers = ["flc"]\ndrops = [0.05, 0.07]\n'
    )
    head = report.splitlines()[2]
    assert "two payload drops of 50 -> 70 g" in head and "86 -> 114 -> 114 -> 143 g)" in head


def test_wind_wall_reports_the_tilt_it_flew(tmp_path):
    toml = 'controllers = ["nmpc", "gp-nmpc"]\nthesis_nmhe = false\n[wind]\nf_m = 6.0\n'
    out, report = _fly(tmp_path, "gp/wind-wall", toml)
    assert "neither is active" not in report
    line = next(x for x in report.splitlines() if "Tilt bounds, as flown" in x)
    for label in ("nmpc", "gp-nmpc"):
        log = Log.load(out / "logs" / f"{label}.npz")
        u = np.asarray(log.command, dtype=float)[:, :2]
        tilt = math.degrees(float(np.max(np.abs(u[np.all(np.isfinite(u), axis=1)]))))
        limit = math.degrees(float(log.meta["command_upper"][0]))
        assert f"{label} commands at most {tilt:.1f}° of tilt (limit {limit:.1f}°)" in line
    # a stronger wind asks for more tilt than a calm one (NMPC's line is compared: the calm run
    # flies NMPC alone)
    calm_toml = toml.replace("6.0", "1.0").replace('["nmpc", "gp-nmpc"]', '["nmpc"]')
    _, calm = _fly(tmp_path / "calm", "gp/wind-wall", calm_toml)
    calm_line = next(x for x in calm.splitlines() if "Tilt bounds, as flown" in x)
    strong = float(re.search(r"nmpc commands at most ([\d.]+)°", line).group(1))
    weak = float(re.search(r"nmpc commands at most ([\d.]+)°", calm_line).group(1))
    assert strong > weak


def test_flight_default_vehicle_is_named():
    # the sentence names the configured vehicle, whichever it is
    exp = catalog.get("pid/circle")
    cfg = replace(exp.default_config(), flight=FlightConfig(vehicle="quad-m100"))
    assert "on the quad-m100 tracking" in exp.describe(cfg)


def test_chapter3_notes_state_the_flown_bounds_and_vehicle():
    # the mass-bound and side-force notes follow the configuration, not the thesis's defaults
    from aerolearn.experiments.nmhe.tables import fy_notes, mass_bounds_note
    from aerolearn.models.params import load_vehicle
    from aerolearn.recipes import LearningOptions

    assert "0.9-1.7 kg here" in mass_bounds_note(LearningOptions(mass_bounds=(0.9, 1.7)))
    assert "unset" in mass_bounds_note(LearningOptions())
    assert fy_notes(load_vehicle("quad-micro")) == []  # a quadrotor has no side force at hover
    (tri,) = fy_notes(load_vehicle("tricopter-3dp"))
    assert "= -0.79 N at 1.442 kg" in tri
    (heavy,) = fy_notes(load_vehicle("tricopter-3dp", mass=2.0))
    assert "at 2 kg" in heavy
