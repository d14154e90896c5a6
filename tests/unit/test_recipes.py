"""The label registry: typed recipes, entry points, vehicle-scaled bounds."""

from __future__ import annotations

from importlib import metadata

import pytest

from aerolearn import recipes
from aerolearn.errors import ConfigError
from aerolearn.models import load_vehicle
from aerolearn.ocp import Backend
from aerolearn.recipes import FlightSetting, LabelSettings, LearningOptions, build, registry


def test_entry_point_labels_are_registered(monkeypatch):
    ep = metadata.EntryPoint(
        name="ep-pid", value="aerolearn.control.pid:PidController", group=recipes.ENTRY_POINT_GROUP
    )
    monkeypatch.setattr(registry, "_ENTRY_POINTS_LOADED", False)
    monkeypatch.setattr(registry.metadata, "entry_points", lambda group: [ep])
    monkeypatch.setattr(registry, "_RECIPES", dict(registry._RECIPES))
    assert "ep-pid" in recipes.registered_labels()
    recipes.check_labels(["ep-pid", "sl-flc"])
    built = build("ep-pid", FlightSetting(load_vehicle("quad-micro")))
    assert built.controller.name == "pid" and built.controller.rate_hz > 0


def test_thrust_bounds_scale_with_the_flown_vehicle():
    opts = LabelSettings(learning=LearningOptions(backend=Backend.CASADI_RTI))
    tri = build("nmpc", FlightSetting(load_vehicle("tricopter-3dp")), opts).controller
    quad = build("nmpc", FlightSetting(load_vehicle("quad-m100")), opts).controller
    assert tri.config.bound_mass == pytest.approx(1.9)  # the thesis's value for its tricopter
    assert quad.config.bound_mass == pytest.approx(3.8 * 1.9 / 1.442)
    assert quad.lbu[3] < 3.8 * 9.81 < quad.ubu[3]


def test_explicit_bounds_that_miss_the_scenario_warn_and_are_noted():
    opts = LabelSettings(
        learning=LearningOptions(backend=Backend.CASADI_RTI, mass_bounds=(1.35, 2.0))
    )
    setting = FlightSetting(load_vehicle("tricopter-3dp"), mass_range=(0.985, 1.442))
    with pytest.warns(recipes.BoundsWarning, match="mass_bounds"):
        built = build("nmpc-nmhe", setting, opts)
    assert any("0.985" in n for n in built.notes)
    # unset bounds follow the rule and cover the range
    built = build("nmpc-nmhe", setting, LabelSettings(learning=LearningOptions()))
    lo, hi = built.estimate_bounds["m"]
    assert lo <= 0.985 and hi >= 1.442


def test_unknown_labels_are_named():
    with pytest.raises(ConfigError, match="flc-x"):
        recipes.check_labels(["flc-x"])
    with pytest.raises(ConfigError, match="unique"):
        recipes.check_labels(["pid", "pid"])


def test_sl_flc_starts_from_zero_disturbance_unless_configured():
    from aerolearn.recipes import FlcOptions

    for name in ("tricopter-3dp", "quad-micro"):
        cfg = build("sl-flc", FlightSetting(load_vehicle(name))).controller.config
        assert (cfg.x.d_hat0, cfg.y.d_hat0, cfg.z.d_hat0) == (0.0, 0.0, 0.0)
        assert cfg.mass == load_vehicle(name).mass
    thesis = LabelSettings(flc=FlcOptions(d_hat0=(0.15, -0.02, -0.3)))
    cfg = build("sl-flc", FlightSetting(load_vehicle("tricopter-3dp")), thesis).controller.config
    assert (cfg.x.d_hat0, cfg.y.d_hat0, cfg.z.d_hat0) == (0.15, -0.02, -0.3)


@pytest.mark.parametrize("d_hat0", [(0.1, 0.2), (0.1, 0.2, 0.3, 0.4), (0.1, float("nan"), 0.3)])
def test_flc_options_name_a_d_hat0_that_is_not_three_numbers(d_hat0):
    # a wrong length used to pass here and fail at build time (a zip ValueError, no key named)
    from aerolearn.recipes import FlcOptions

    with pytest.raises(ConfigError, match=r"flc\.d_hat0"):
        FlcOptions(d_hat0=d_hat0)
    assert FlcOptions(d_hat0=(0.1, 0.2, 0.3)).d_hat0 == (0.1, 0.2, 0.3)
