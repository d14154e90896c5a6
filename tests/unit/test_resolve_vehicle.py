"""models.resolve_vehicle: the one name-or-path vehicle lookup."""

from __future__ import annotations

import shutil
from importlib import resources

import pytest

from aerolearn.errors import ConfigError
from aerolearn.models import load_vehicle, resolve_vehicle
from aerolearn.scenarios import FlightConfig


def _shipped_toml(tmp_path, name="quad-micro", as_name="my-drone.toml"):
    src = resources.files("aerolearn.models") / "vehicles" / f"{name}.toml"
    with resources.as_file(src) as p:
        return shutil.copy(p, tmp_path / as_name)


def test_a_name_is_a_shipped_vehicle_and_a_path_a_file(tmp_path):
    shipped = resolve_vehicle("quad-micro")
    assert shipped == load_vehicle("quad-micro")
    mine = resolve_vehicle(_shipped_toml(tmp_path), mass=0.05)
    assert mine.name == "my-drone" and mine.mass == 0.05
    # an existing file is read even without the .toml suffix
    bare = resolve_vehicle(_shipped_toml(tmp_path, as_name="drone-params"))
    assert bare.name == "drone-params" and bare.mass == shipped.mass


def test_an_unknown_name_is_refused_with_the_available_ones():
    with pytest.raises(
        ConfigError, match=r"unknown vehicle 'no-such-drone'; available: .*quad-micro"
    ):
        resolve_vehicle("no-such-drone")


def test_a_scenario_flies_the_vehicle_of_a_path(tmp_path):
    path = _shipped_toml(tmp_path)
    assert FlightConfig(vehicle=str(path), mass=0.06).load_vehicle().mass == 0.06
