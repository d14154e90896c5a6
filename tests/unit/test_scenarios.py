"""Scenarios as data: shipped files in sync with the experiments, TOML round trips, clear errors."""

from __future__ import annotations

import pytest

from aerolearn.errors import ConfigError
from aerolearn.experiments import catalog
from aerolearn.models import VehicleKind
from aerolearn.references import Circle
from aerolearn.scenarios import (
    FlightConfig,
    Scenario,
    load_scenario,
    load_shipped,
    scenario_from_mapping,
    shipped_scenarios,
)
from aerolearn.sim.disturbances import PayloadDrop
from aerolearn.sim.wind import FanGust


def test_every_experiment_scenario_ships_in_sync():
    checked = 0
    for name in catalog.names():
        exp = catalog.get(name)
        file = getattr(exp, "scenario_file", None)
        if file is None:
            continue
        assert file in shipped_scenarios(), name
        assert load_shipped(file) == exp.scenario(exp.default_config()), name
        checked += 1
    assert checked >= 8


def test_round_trip_and_relative_vehicle_path(tmp_path, user_quad_toml):
    (tmp_path / "myquad.toml").write_text(user_quad_toml)
    sc = Scenario(
        name="figure of my own",
        flight=FlightConfig(vehicle=str(tmp_path / "myquad.toml"), mass=1.1),
        reference=Circle(radius=1.0, speed=0.5, z=1.0, laps=1.0),
        disturbances=(PayloadDrop(times=(3.0,), drops=(0.1,)), FanGust()),
        x0=(1.0, 0.0, 1.0),
    )
    path = sc.save(tmp_path / "s.toml")
    back = load_scenario(path)
    assert back == sc
    vehicle = back.flight.load_vehicle()
    assert vehicle.kind is VehicleKind.QUADROTOR and vehicle.mass == 1.1
    assert vehicle.l3 == 0.0 and vehicle.Ixz == 0.0  # unused quadrotor fields default
    assert back.mass_range() == pytest.approx((1.0, 1.1))
    # a relative vehicle path is taken from the scenario file's folder
    text = path.read_text().replace(str(tmp_path / "myquad.toml"), "myquad.toml")
    (tmp_path / "rel.toml").write_text(text)
    assert load_scenario(tmp_path / "rel.toml").flight.load_vehicle().mass == 1.1


def _base() -> dict:
    return {"reference": {"kind": "hover", "point": [0.0, 0.0, 1.0], "duration": 5.0}}


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"speed": 3.0}, "speed"),
        ({"duration": -1.0}, "duration"),
        ({"flight": {"vehicel": "x"}}, "flight.vehicel"),
        ({"disturbances": [{"kind": "payload-drop", "times": [1.0], "drops": [2.0]}]}, "drops"),
        ({"disturbances": [{"kind": "hail"}]}, "disturbances.kind"),
        ({"disturbances": [{"kind": "fan-gust", "cda": 0.2, "colour": 1}]}, "colour"),
        ({"reference": {"kind": "circle", "radius": -1.0}}, "radius"),
        ({"x0": [0.0, 1.0]}, "x0"),
    ],
)
def test_bad_scenarios_name_the_field(patch, field):
    data = {**_base(), **patch}
    with pytest.raises(ConfigError, match=field):
        scenario_from_mapping(data)


def test_a_drop_heavier_than_the_vehicle_is_rejected_before_flight():
    data = {
        **_base(),
        "disturbances": [{"kind": "payload-drop", "times": [1.0, 2.0], "drops": [1.0, 1.0]}],
    }
    with pytest.raises(ConfigError, match=r"payload-drop\.drops"):
        scenario_from_mapping(data)
