"""The §4.5.3 aerial SL-FLC experiments on the plant simulator (quick mode unless named full)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from aerolearn.control.flc import FlcMode
from aerolearn.control.flc_aerial import AerialFlc, ThesisCase
from aerolearn.control.hold import FrozenHold
from aerolearn.errors import ConfigError
from aerolearn.experiments import base, catalog
from aerolearn.experiments.base import RunContext
from aerolearn.experiments.flight import FlightConfig, fly
from aerolearn.experiments.slflc.aerial import InitialDisturbance, flc_trim_disturbance
from aerolearn.experiments.slflc.ground_effect import GroundEffectConfig, GroundEffectExperiment
from aerolearn.experiments.slflc.levels import MassLevelsExperiment, WindLevelsExperiment
from aerolearn.experiments.slflc.mass_variation import MassVariationConfig, MassVariationExperiment
from aerolearn.experiments.slflc.wind_hover import WindHoverExperiment
from aerolearn.models import GRAVITY, load_vehicle
from aerolearn.recipes import FlcOptions, FlightSetting, LabelSettings, build
from aerolearn.references import Hover
from aerolearn.scenarios import with_profile
from aerolearn.sim.disturbances import GroundEffect
from aerolearn.sim.profile import PlantProfile
from aerolearn.sim.runner import initial_state

CTX = RunContext(seed=0, quick=True, progress=False)


def run_quick(name: str, profile: PlantProfile = PlantProfile.FLIGHT):
    exp = catalog.get(name)
    return exp.run(with_profile(exp.quick_config(exp.default_config()), profile), CTX)


@pytest.fixture(scope="module")
def mass_variation():
    # the thesis's mechanism, on the ideal plant: the learned d_hat_w is the lost weight alone
    # (on flight it also holds the thrust-map error and the battery sag, which pull it down)
    return run_quick("slflc/mass-variation", PlantProfile.IDEAL)


#: the §4.5.3 experiments and the classes that fly them
AERIAL = {
    "slflc/mass-variation": MassVariationExperiment,
    "slflc/ground-effect": GroundEffectExperiment,
    "slflc/wind-hover": WindHoverExperiment,
    "slflc/mass-levels": MassLevelsExperiment,
    "slflc/wind-levels": WindLevelsExperiment,
}


def _flown_seconds(exp: base.Experiment, cfg) -> float:
    """Simulated seconds an experiment's configuration flies per label (no flight)."""
    if hasattr(exp, "scenario"):
        return exp.scenario(cfg).flight_time
    return cfg.duration * cfg.repeats * len(cfg.levels)


def test_all_aerial_experiments_are_registered():
    assert set(AERIAL) <= set(catalog.names())
    for name, cls in AERIAL.items():
        exp = catalog.get(name)
        assert type(exp) is cls and exp.name == name
        cfg = exp.default_config()
        assert isinstance(cfg, exp.config_cls)
        # the thesis's comparison on the thesis's tricopter
        assert cfg.controllers == ("flc", "sl-flc") and cfg.flight.vehicle == "tricopter-3dp"
        assert exp.describe(cfg).lower().startswith("flc vs sl-flc"), name
        # --quick flies the same labels, a valid and shorter configuration
        quick = exp.quick_config(cfg)
        assert isinstance(quick, exp.config_cls) and quick.controllers == cfg.controllers
        assert 0 < _flown_seconds(exp, quick) < _flown_seconds(exp, cfg), name


def test_flc_recipes_map_labels_and_validate_options():
    veh = load_vehicle("tricopter-3dp")
    opts = LabelSettings(flc=FlcOptions(case=ThesisCase.WIND_GUST, d_hat0=(0, 0, 0)))
    built = build("sl-flc", FlightSetting(veh), opts)
    assert isinstance(built.controller, FrozenHold)  # the frozen-measurement hold around it
    ctl = built.controller.inner
    assert isinstance(ctl, AerialFlc) and ctl.name == "sl-flc"
    assert ctl.config.mode is FlcMode.SL_FLC and ctl.config.z.alpha_d == 0.4
    assert ctl.config.mass == veh.mass  # the flown vehicle's mass, not the thesis's 1.410
    lo, hi = built.command_bounds
    assert hi[3] == pytest.approx(1.7 * veh.mass * GRAVITY) and lo[0] == -math.radians(20)
    assert build("flc", FlightSetting(veh)).controller.config.mode is FlcMode.FLC
    with pytest.raises(ConfigError, match=r"flc\.case"):
        FlcOptions(case="storm")
    with pytest.raises(ConfigError, match="unknown run label"):
        build("flc-x", FlightSetting(veh))


def test_flc_trim_disturbance_makes_the_flc_hover_offset_free():
    flight = FlightConfig(noise_std=(0.0,) * 12)
    trim = flc_trim_disturbance(flight, 10.0)
    assert trim[1] < -0.2  # the tilted tail rotor pushes the tricopter sideways
    ref = Hover(point=(0.0, 0.0, 1.5), duration=8.0)
    x0 = initial_state((0.0, 0.0, 1.5))
    with_trim = fly(
        "flc", flight, ref, 8.0, (), 0, x0=x0, settings=LabelSettings(flc=FlcOptions(d_hat0=trim))
    )
    without = fly(
        "flc",
        flight,
        ref,
        8.0,
        (),
        0,
        x0=x0,
        settings=LabelSettings(flc=FlcOptions(d_hat0=(0, 0, 0))),
    )
    err_trim = np.abs(with_trim.pos[-1] - ref.point)
    err_zero = np.abs(without.pos[-1] - ref.point)
    assert np.all(err_trim < 0.01)
    # without trim (4.6) predicts the lateral offset d/k_y
    assert err_zero[1] == pytest.approx(abs(trim[1]) / 4.7, rel=0.1)


def test_on_flight_sl_flc_still_cuts_the_z_error_of_the_mass_variation():
    r = run_quick("slflc/mass-variation")
    assert r.logs["flc"].meta["plant"]["profile"] == "flight"
    flc, sl = r.runs["flc"], r.runs["sl-flc"]
    assert flc["exit_status"] == sl["exit_status"] == "ok"
    assert sl["z_error_mean_m"] < 0.6 * flc["z_error_mean_m"]


def test_mass_variation_sl_flc_removes_the_z_offset(mass_variation):
    r = mass_variation
    flc, sl = r.runs["flc"], r.runs["sl-flc"]
    assert flc["exit_status"] == sl["exit_status"] == "ok"
    assert sl["z_error_mean_m"] < 0.6 * flc["z_error_mean_m"]
    assert sl["euclidean_error_mean_m"] < flc["euclidean_error_mean_m"]
    assert r.extra["final_mass_kg"] == pytest.approx(1.442 - 0.086 - 0.114)
    # the FLC settles at (4.6)'s offset g (1 - m/m0) / k_z above the reference
    flc_log = r.logs["flc"]
    dz = flc_log.pos[-1, 2] - flc_log.ref_pos[-1, 2]
    assert dz == pytest.approx(r.extra["flc_predicted_final_z_offset_m"], rel=0.15)
    # SL-FLC learned the lost weight as an upward acceleration disturbance d_hat_w > 0
    assert r.logs["sl-flc"].ctrl["d_hat_w"][-1] > 1.0
    assert {"z_error", "adaptation"} <= set(r.figures)
    assert any("z tracking improvement" in row.quantity for row in r.thesis)
    json.dumps(r.extra, allow_nan=False)


def test_ground_effect_raises_thrust_and_sl_flc_tracks_z_closer():
    r = run_quick("slflc/ground-effect")
    radius = load_vehicle("tricopter-3dp").rotor_radius
    cb = 1 / (1 - (radius / 0.6) ** 2)
    assert r.extra["thrust_ratio_z_0.15_cheeseman_bennett"] == pytest.approx(cb)
    assert r.extra["thrust_ratio_z_0.15"] > cb  # the multirotor model adds the rotor interactions
    for lab in ("flc", "sl-flc"):
        assert r.runs[lab]["exit_status"] == "ok"
        assert r.runs[lab]["z_error_max_low_m"] > 0.0
    assert r.runs["sl-flc"]["z_error_mean_low_m"] < r.runs["flc"]["z_error_mean_low_m"]
    # in ground effect the FLC is pushed above the reference
    log = r.logs["flc"]
    t0, t1 = r.extra["low_sections_s"][0]
    inside = (log.t > t0) & (log.t < t1)
    assert np.mean(log.pos[inside, 2] - log.ref_pos[inside, 2]) > 0.005
    # --quick flies one K_b alternative (0.2 against 0.1): a stronger ground effect lifts the FLC
    sens = r.extra["sensitivity"]
    kb = next(a for a in sens["assumptions"] if a["key"] == "K_b")
    assert [alt["value"] for alt in kb["alternatives"]] == [0.2]
    assert kb["alternatives"][0]["flc_z_offset_low_m"] > sens["used"]["flc_z_offset_low_m"]
    # SL-FLC is better than FLC at the alternative too, overall and in ground effect
    alt = kb["alternatives"][0]
    assert alt["sl-flc_z_error_mean_m"] < alt["flc_z_error_mean_m"]
    assert alt["sl-flc_z_error_mean_low_m"] < alt["flc_z_error_mean_low_m"]
    assert next(a for a in sens["assumptions"] if a["key"] == "speed")["skipped"]
    # without flying: a stronger body term raises the thrust ratio (K_b = 0, 0.1, 0.2), and the
    # full path's areas II and IV end with the climbs at about 15 s and 30 s (Fig. 3.9)
    vehicle = load_vehicle("tricopter-3dp")
    ratios = [float(GroundEffect(body_factor=k).ratio(0.125, vehicle)) for k in (0.0, 0.1, 0.2)]
    assert ratios == sorted(ratios) and ratios[0] < ratios[-1]
    exp = catalog.get("slflc/ground-effect")
    (_, a), (_, b) = exp.scenario(exp.default_config()).reference.low_sections()
    assert a + 1.0 == pytest.approx(15.0, abs=0.2) and b + 1.0 == pytest.approx(30.0, abs=0.3)


@pytest.mark.slow
def test_ground_effect_full_length_physics_and_direction():
    # release only (make test-slow): the full flight and its sensitivity flights (about 20 s of
    # CPU); the quick test above checks the same directions at K_b = 0.1 and 0.2, the thrust
    # ratio's order in K_b and the full path's section times. Physics and direction only:
    # the headline's value (the thesis's 30 % target) and the airframe's calibration belong to
    # the report, whose sensitivity table shows the headline at every value considered
    exp = catalog.get("slflc/ground-effect")
    r = exp.run(exp.default_config(), RunContext(seed=0, quick=False, progress=False))
    flc, sl = r.runs["flc"], r.runs["sl-flc"]
    assert r.extra["z_improvement_pct"] == pytest.approx(
        100 * (1 - sl["z_error_mean_m"] / flc["z_error_mean_m"])
    )
    # SL-FLC tracks z closer than FLC, overall and most of all in ground effect
    assert sl["z_error_mean_m"] < flc["z_error_mean_m"]
    assert sl["z_error_mean_low_m"] < 0.5 * flc["z_error_mean_low_m"]
    sens = r.extra["sensitivity"]
    used = sens["used"]
    assert used["headline"] == pytest.approx(r.extra["z_improvement_pct"])
    # in ground effect the extra thrust lifts the FLC above its reference
    assert used["flc_z_offset_low_m"] > 0.01
    by = {a["key"]: a for a in sens["assumptions"]}
    assert by["speed"]["used"] == pytest.approx(0.42) and by["K_b"]["used"] == pytest.approx(0.1)
    # monotone in K_b: a stronger body term raises the thrust ratio and lifts the FLC higher
    kb = sorted([(0.1, used)] + [(alt["value"], alt) for alt in by["K_b"]["alternatives"]])
    assert [k for k, _ in kb] == [0.0, 0.1, 0.2]
    vehicle = exp.default_config().flight.load_vehicle()
    ratios = [float(GroundEffect(body_factor=k).ratio(0.125, vehicle)) for k, _ in kb]
    offsets = [f["flc_z_offset_low_m"] for _, f in kb]
    assert ratios == sorted(ratios) and ratios[0] < ratios[-1]
    assert offsets == sorted(offsets) and offsets[0] < offsets[-1]
    # SL-FLC is better than FLC at every value considered (its margin is the report's)
    for a in sens["assumptions"]:
        for alt in a["alternatives"]:
            assert alt["sl-flc_z_error_mean_m"] < alt["flc_z_error_mean_m"]
            assert alt["sl-flc_z_error_mean_low_m"] < alt["flc_z_error_mean_low_m"]
    # areas II and IV end with the climbs at about 15 s and 30 s (Fig. 3.9)
    (_, a), (_, b) = r.extra["low_sections_s"]
    assert a + 1.0 == pytest.approx(15.0, abs=0.2) and b + 1.0 == pytest.approx(30.0, abs=0.3)


def test_wind_hover_flc_is_pushed_downwind_and_sl_flc_compensates():
    r = run_quick("slflc/wind-hover")
    flc, sl = r.runs["flc"], r.runs["sl-flc"]
    ox, oy = flc["mean_offset_xy_m"]
    assert ox < -0.05 and oy > 0.05  # fans blow along -x and +y
    assert sl["euclidean_error_mean_m"] < 0.7 * flc["euclidean_error_mean_m"]
    fx, fy, _ = r.extra["wind_force_mean_N"]
    assert fx < 0 < fy
    # --quick flies one drag area (0.3 against 0.2 m^2): more drag pushes the FLC further off
    sens = r.extra["sensitivity"]
    (cda,) = sens["assumptions"]
    assert cda["used"] == pytest.approx(0.2) and [x["value"] for x in cda["alternatives"]] == [0.3]
    alt = cda["alternatives"][0]
    assert alt["flc_euclidean_error_mean_m"] > sens["used"]["flc_euclidean_error_mean_m"]
    assert alt["sl-flc_euclidean_error_mean_m"] < alt["flc_euclidean_error_mean_m"]


def test_mass_levels_statistics():
    r = run_quick("slflc/mass-levels")
    assert set(r.runs) == {"flc@86 g", "flc@457 g", "sl-flc@86 g", "sl-flc@457 g"}
    agg = r.runs["flc@457 g"]["metrics"]["euclidean_error_mean_m"]
    assert len(agg["values"]) == 2
    raw = r.extra["values"]
    flc_small = np.mean(raw["euclidean_error_mean_m"]["86 g"]["flc"])
    flc_big = np.mean(raw["euclidean_error_mean_m"]["457 g"]["flc"])
    assert flc_big > 2 * flc_small  # the FLC's error grows with the drop
    sl_big = np.mean(raw["euclidean_error_steady_m"]["457 g"]["sl-flc"])
    assert sl_big < 0.5 * np.mean(raw["euclidean_error_steady_m"]["457 g"]["flc"])
    assert isinstance(r.figures["fig4-6a"], Figure) and isinstance(r.figures["fig4-6b"], Figure)
    assert r.logs == {}


def test_wind_levels_statistics():
    r = run_quick("slflc/wind-levels")
    assert set(r.runs) == {
        "flc@2.4-3 m/s",
        "flc@3.8-4.2 m/s",
        "sl-flc@2.4-3 m/s",
        "sl-flc@3.8-4.2 m/s",
    }
    raw = r.extra["values"]["euclidean_error_mean_m"]
    assert np.mean(raw["3.8-4.2 m/s"]["flc"]) > np.mean(raw["2.4-3 m/s"]["flc"])
    assert np.mean(raw["3.8-4.2 m/s"]["sl-flc"]) < np.mean(raw["3.8-4.2 m/s"]["flc"])
    assert "fig4-9" in r.figures


def test_configs_validate_labels_and_drops():
    with pytest.raises(ConfigError, match="controllers"):
        MassVariationConfig(controllers=("flc", "magic"))
    with pytest.raises(ConfigError, match="drops"):
        MassVariationConfig(laps=2)
    cfg = GroundEffectConfig(initial_disturbance=InitialDisturbance.THESIS)
    assert cfg.initial_disturbance.value == "thesis"
