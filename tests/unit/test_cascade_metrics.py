"""The coefficient-error metric of ``nmhe/cascade-square`` on a hand-made log."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.experiments.nmhe.cascade_square import band_entry_s, coefficient_errors, switch_times
from aerolearn.log import TRUTH_NAMES, Log


def coefficient_log() -> Log:
    """5 s at 100 Hz: K_F jumps at 0 -> 2 s, K_tau at 1 s and 3 s; estimates exact except a 10 %
    K_F error during the 0.5 s after the K_tau switch at 1 s and a 3 % K_F error from 2.5 s on."""
    t = np.arange(500) * 0.01
    kf = np.where(t < 2.0, 8e-6, 5e-6)
    kt = np.where((t >= 1.0) & (t < 3.0), 2.7e-7, 4.0e-7)
    kf_est = kf.copy()
    kf_est[(t >= 1.0) & (t < 1.5)] *= 1.10
    kf_est[t >= 2.5] *= 1.03
    n = len(t)
    truth = np.column_stack([np.full(n, 1.4), np.zeros((n, 3)), kf, kt])
    return Log(
        t=t,
        state=np.zeros((n, 12)),
        meas=np.zeros((n, 12)),
        ref_pos=np.zeros((n, 3)),
        ref_vel=np.zeros((n, 3)),
        ref_yaw=np.zeros(n),
        command=np.zeros((n, 4)),
        actuators=np.zeros((n, 4)),
        truth=truth,
        estimate=np.column_stack([kf_est, kt]),
        ctrl={},
        meta={"truth_names": list(TRUTH_NAMES), "estimate_names": ["KF", "Ktau"]},
    )


def test_switch_times() -> None:
    log = coefficient_log()
    np.testing.assert_allclose(switch_times(log, ("KF",)), [0.0, 2.0])
    np.testing.assert_allclose(switch_times(log, ("KF", "Ktau")), [0.0, 1.0, 2.0, 3.0])


def test_a_slow_drift_of_the_truth_is_no_switch() -> None:
    # the flight profile's battery sag: K_F falls by 15 % over 600 s, a little at every sample
    log = coefficient_log()
    sag = 1.0 - 0.15 * log.t / 600.0
    log.truth[:, TRUTH_NAMES.index("KF")] *= sag
    log.estimate[:, 0] *= sag
    np.testing.assert_allclose(switch_times(log, ("KF",)), [0.0, 2.0])
    err = coefficient_errors(log, "KF", settle_s=0.6)
    assert err["own"]["mean"] == pytest.approx(
        coefficient_errors(coefficient_log(), "KF", 0.6)["own"]["mean"], rel=1e-6
    )


def test_own_and_any_switch_readings() -> None:
    e = coefficient_errors(coefficient_log(), "KF", settle_s=1.0)
    # own switches (0 s, 2 s): samples 1.0-2.0 s and 3.0-5.0 s; the 10 % transient counts
    own = e["own"]
    assert own["max"] == pytest.approx(0.10)
    assert own["outside_band"] == pytest.approx(50 / 300)
    assert own["mean"] == pytest.approx((50 * 0.10 + 200 * 0.03) / 300)
    # any switch (0, 1, 2, 3 s): only 4.0-5.0 s is 1 s after the last switch
    anyr = e["any"]
    assert anyr["max"] == pytest.approx(0.03)
    assert anyr["outside_band"] == 0.0
    # a constant (nominal) estimate is scored the same way
    nom = coefficient_errors(coefficient_log(), "KF", 1.0, estimate=np.asarray(6.5e-6))
    assert nom["own"]["max"] == pytest.approx(0.3)
    assert nom["own"]["mean"] == pytest.approx((0.1875 + 2 * 0.3) / 3)


def test_band_entry_time() -> None:
    log = coefficient_log()
    # K_F switches once (2 s) and is within 5 % from then until the K_tau switch at 3 s
    assert band_entry_s(log, "KF") == 0.0
    # K_tau's switches at 1 s and 3 s: exact estimates
    assert band_entry_s(log, "Ktau") == 0.0
    late = log.estimate_of("KF").copy()
    late[(log.t >= 2.0) & (log.t < 2.3)] *= 1.2  # 20 % off for 0.3 s after the switch
    assert band_entry_s(log, "KF", late) == pytest.approx(0.3)
    never = np.full_like(late, 6.5e-6)  # the nominal value never enters the band
    assert band_entry_s(log, "KF", never) == np.inf
