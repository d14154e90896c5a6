"""Chapter-3 experiments in quick mode: the direction of every effect the thesis reports."""

import numpy as np
import pytest

from aerolearn.experiments import catalog
from aerolearn.experiments.base import RunContext
from aerolearn.log import TRUTH_NAMES
from aerolearn.models import rotation_zyx
from aerolearn.models.dynamics import attitude_from_thrust_vector
from aerolearn.scenarios import with_profile
from aerolearn.sim.profile import PlantProfile

CTX = RunContext(seed=0, quick=True, progress=False)


def _run(name, profile=PlantProfile.FLIGHT):
    exp = catalog.get(name)
    return exp.run(with_profile(exp.quick_config(exp.default_config()), profile), CTX)


def _check_common(res):
    for label, run in res.runs.items():
        assert run["exit_status"] == "ok", label
        assert run["constraint_violations"]["count"] == 0, label
        assert run["constraint_violations"]["nonfinite"] == 0, label


def test_attitude_from_thrust_vector_inverts_the_rotation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        f = rng.normal(size=3) + np.array([0.0, 0.0, 12.0])
        yaw = rng.uniform(-3, 3)
        phi, theta, thrust = attitude_from_thrust_vector(f, yaw)
        np.testing.assert_allclose(rotation_zyx(phi, theta, yaw) @ [0, 0, thrust], f, atol=1e-9)


def test_payload_drop_on_flight_cuts_z_error_and_tracks_the_apparent_mass():
    """On the flight profile the NMHE's mass absorbs the thrust-map error and the battery sag:
    it tracks the apparent mass ``m K_F,model / K_F,true`` (what the thrust it sees implies)."""
    res = _run("nmhe/payload-drop")
    _check_common(res)
    assert res.logs["nmpc"].meta["plant"]["profile"] == "flight"
    nmpc, learn = res.runs["nmpc"], res.runs["nmpc-nmhe"]
    assert learn["z_error_mean_m"] < 0.6 * nmpc["z_error_mean_m"]
    log = res.logs["nmpc-nmhe"]
    truth = dict(zip(TRUTH_NAMES, log.truth.T, strict=True))
    kf_model = catalog.get("nmhe/payload-drop").scenario(
        catalog.get("nmhe/payload-drop").default_config()
    )
    kf_model = kf_model.flight.load_vehicle().KF
    apparent = truth["m"] * kf_model / truth["KF"]
    late = log.t > 5.0
    rel = np.abs(log.estimate_of("m")[late] / apparent[late] - 1.0)
    assert np.median(rel) < 0.02
    # and against the true mass, the thrust-map error shows (5 % in the flight profile)
    rel_true = np.abs(log.estimate_of("m")[late] / truth["m"][late] - 1.0)
    assert np.median(rel_true) > 0.03


def test_payload_drop_learning_cuts_z_error_and_tracks_mass():
    res = _run("nmhe/payload-drop", PlantProfile.IDEAL)
    _check_common(res)
    nmpc, learn = res.runs["nmpc"], res.runs["nmpc-nmhe"]
    assert learn["z_error_mean_m"] < 0.6 * nmpc["z_error_mean_m"]
    assert learn["mass_rel_error_max_3s_after_drops"] < 0.03
    assert learn["estimation"]["m"]["at_bound_fraction"] == 0.0
    assert learn["nmhe_solve_time_ms"]["median"] > 0
    log = res.logs["nmpc-nmhe"]
    lo, hi = log.meta["estimate_bounds"]["m"]
    assert np.all((log.estimate_of("m") >= lo - 1e-9) & (log.estimate_of("m") <= hi + 1e-9))


def test_ground_effect_learning_cuts_z_error_in_the_low_sections():
    # on the ideal plant (thesis case 2); on flight the cut does not hold (docs/world.md)
    res = _run("nmhe/ground-effect", PlantProfile.IDEAL)
    _check_common(res)
    nmpc, learn = res.runs["nmpc"], res.runs["nmpc-nmhe"]
    assert learn["z_error_mean_low_m"] < 0.6 * nmpc["z_error_mean_low_m"]
    assert (
        1.0
        < res.extra["thrust_ratio_at_0_15_m_cheeseman_bennett"]
        < res.extra["thrust_ratio_at_0_15_m"]
        < 1.5
    )


@pytest.mark.parametrize("name", ["nmhe/wind-hover", "nmhe/wind-circle"])
def test_wind_learning_cuts_euclidean_error(name):
    res = _run(name)
    _check_common(res)
    assert (
        res.runs["nmpc-nmhe"]["euclidean_error_mean_m"]
        < 0.85 * res.runs["nmpc"]["euclidean_error_mean_m"]
    )


def test_wind_level_study_error_grows_less_with_learning():
    res = _run("nmhe/wind-levels")
    slopes = res.extra["slopes_m_per_level"]
    assert slopes["nmpc"] > 0
    assert slopes["nmpc-nmhe"] < slopes["nmpc"]
    assert "levels_boxplot" in res.figures


def test_sl_flc_and_nmpc_nmhe_fly_the_identical_scenario():
    """The comparison the thesis leaves as future work (§7.2): same scenario, same seed."""
    from dataclasses import replace

    exp = catalog.get("nmhe/wind-hover")
    cfg = replace(exp.quick_config(exp.default_config()), controllers=("sl-flc", "nmpc-nmhe"))
    res = exp.run(cfg, CTX)
    _check_common(res)
    a, b = res.logs["sl-flc"], res.logs["nmpc-nmhe"]
    common, ia, ib = np.intersect1d(a.t, b.t, return_indices=True)
    assert len(common) > 100  # the two controllers log at their own rates (100 and 50 Hz)
    np.testing.assert_array_equal(a.ref_pos[ia], b.ref_pos[ib])
    np.testing.assert_array_equal(a.truth[:1], b.truth[:1])
    assert a.meta["seed"] == b.meta["seed"]
    # the check has power: another seed draws other fan speeds, so another force at t = 0
    other = replace(cfg, controllers=("sl-flc",))
    c = exp.run(other, RunContext(seed=CTX.seed + 1, quick=True, progress=False)).logs["sl-flc"]
    assert not np.allclose(c.truth[0, 1:4], a.truth[0, 1:4])
