"""Chapter-3 experiments in quick mode: the direction of every effect the thesis reports."""

import numpy as np
import pytest

from aerolearn.experiments import base
from aerolearn.experiments.base import RunContext
from aerolearn.models import rotation_zyx
from aerolearn.models.dynamics import attitude_from_thrust_vector

CTX = RunContext(seed=0, quick=True, progress=False)


def _run(name):
    exp = base.get(name)
    return exp.run(exp.quick_config(exp.default_config()), CTX)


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


def test_payload_drop_learning_cuts_z_error_and_tracks_mass():
    res = _run("nmhe/payload-drop")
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
    res = _run("nmhe/ground-effect")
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

    exp = base.get("nmhe/wind-hover")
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
