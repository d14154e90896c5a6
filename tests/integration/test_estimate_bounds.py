"""Every estimating label keeps its estimates off their bounds on every experiment's scenario."""

from __future__ import annotations

import pytest

from aerolearn.experiments import catalog
from aerolearn.experiments.estimation_stats import estimate_at_bound_fraction
from aerolearn.experiments.flight import fly_scenario
from aerolearn.recipes import FlightSetting, LabelSettings, LearningOptions, build
from aerolearn.scenarios import mass_range, with_profile
from aerolearn.sim.profile import PlantProfile

#: run labels that fly an estimator
ESTIMATING = ("nmpc-nmhe",)


def _experiments_with_scenarios() -> list[str]:
    """Experiments that fly the registry's labels on a scenario (the cascade has labels of its own,
    whose estimates are K_F and K_tau)."""
    from aerolearn.recipes import registered_labels

    out = []
    for n in catalog.names():
        exp = catalog.get(n)
        labels = getattr(exp.default_config(), "controllers", ())
        if hasattr(exp, "scenario") and set(labels) <= set(registered_labels()):
            out.append(n)
    return out


def test_the_estimating_labels_are_the_ones_with_an_estimator():
    from aerolearn.models import load_vehicle
    from aerolearn.recipes import registered_labels

    setting = FlightSetting(load_vehicle("tricopter-3dp"))
    for label in registered_labels():
        assert (build(label, setting).estimator is not None) == (label in ESTIMATING), label


def _case(name: str, quick: bool):
    """The scenario (the ideal plant) and label settings of experiment ``name``, default or quick."""
    exp = catalog.get(name)
    cfg = exp.default_config()
    if quick:
        cfg = exp.quick_config(cfg)
    # the ideal plant: on flight the mass estimate also absorbs the thrust-map error (5 %), which
    # the bound rule's 5 % margin does not cover (docs/world.md)
    cfg = with_profile(cfg, PlantProfile.IDEAL)
    scenario = exp.scenario(cfg)
    learning = getattr(cfg, "learning", None)
    if hasattr(learning, "settings"):  # an experiment family's own options (chapter 5)
        settings = learning.settings(scenario.flight.load_vehicle().mass)
    elif isinstance(learning, LearningOptions):
        settings = LabelSettings(learning=learning)
    else:
        settings = LabelSettings()
    return scenario, settings


def _built_bounds(label: str, scenario, settings) -> tuple[float, float]:
    """The mass bounds ``label`` is built with for ``scenario``, as a flight builds it (no flight)."""
    vehicle = scenario.flight.load_vehicle()
    setting = FlightSetting(
        vehicle,
        mass_range(vehicle, scenario.disturbances, scenario.reference, scenario.flight_time),
        measurement_delay_s=scenario.flight.declared_delay_s,
    )
    return tuple(build(label, setting, settings).estimate_bounds["m"])


def _fly_and_check(name: str, label: str, quick: bool):
    scenario, settings = _case(name, quick)
    log = fly_scenario(label, scenario, seed=0, settings=settings)
    assert log.meta["exit_status"] == "ok"
    lo, hi = log.meta["estimate_bounds"]["m"]
    m_lo, m_hi = scenario.mass_range()
    assert lo <= m_lo and m_hi <= hi  # the bounds cover what the scenario is known to do
    frac = estimate_at_bound_fraction(log, "m")
    assert frac is not None and frac < 0.05, f"{name}: mass at a bound {100 * frac:.1f} %"
    return scenario, settings, log


@pytest.mark.parametrize("name", _experiments_with_scenarios())
@pytest.mark.parametrize("label", ESTIMATING)
def test_mass_bounds_cover_the_default_scenario_and_its_estimate_stays_off_them_quick(name, label):
    # the default scenario's bounds, as its flight builds them (no flight: the full flights are
    # the release check below)
    scenario, settings = _case(name, quick=False)
    lo, hi = _built_bounds(label, scenario, settings)
    m_lo, m_hi = scenario.mass_range()
    assert lo <= m_lo and m_hi <= hi
    # the quick scenario flown: the estimate stays off the bounds it was built with
    quick, q_settings, log = _fly_and_check(name, label, quick=True)
    assert tuple(log.meta["estimate_bounds"]["m"]) == _built_bounds(label, quick, q_settings)


@pytest.mark.slow
@pytest.mark.parametrize("name", _experiments_with_scenarios())
@pytest.mark.parametrize("label", ESTIMATING)
def test_mass_estimate_is_off_its_bounds_on_the_default_scenario(name, label):
    # release only (make test-slow): nine full-length flights (30-62 s each); the default suite
    # checks these bounds without flying and flies each quick scenario above
    _fly_and_check(name, label, quick=False)
