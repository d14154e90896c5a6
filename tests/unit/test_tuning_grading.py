"""Grading of ch. 6 on hand-made flights whose grades are known: (6.5), (6.6), (6.8)."""

import math

import numpy as np
import pytest

from aerolearn.tuning.grading import (
    TABLE_6_1,
    FlightCharacter,
    FlightMode,
    GradingConfig,
    RunningCheck,
    character_weights,
    criteria,
    decayed_tolerances,
    grade,
    grade_mode,
    sub_grades,
)

DT = 0.02


def test_sub_grade_cases_of_6_5():
    ti = np.array([0.15, 0.15, 0.15, 0.15])
    g = sub_grades(np.array([0.05, 0.0, 0.001, 0.2]), ti, ti, 100.0)
    assert g == pytest.approx([3.0, 100.0, 100.0, -100.0])  # ratio, c = 0, capped, beyond tol


def test_grade_6_6_mean_over_13_or_minus_gmax():
    subs = np.full(13, 10.0)
    subs[0] = 36.0
    assert grade(subs) == pytest.approx((36 + 12 * 10) / 13)
    subs[5] = -100.0
    assert grade(subs) == -100.0


def test_tolerance_decay_6_8():
    tol = decayed_tolerances(np.array([0.15, 4.5]), 50)
    assert tol == pytest.approx(np.array([0.15, 4.5]) / math.e)
    assert decayed_tolerances(np.array([1.0]), 0) == pytest.approx([1.0])


def _hover(n=250, off=(0.01, 0.0, 0.0)):
    pos = np.tile([0.0, 0.0, 1.2], (n, 1)) + np.asarray(off)
    return pos, np.zeros((n, 3)), np.tile([0.0, 0.0, 1.2], (n, 1)), np.zeros((n, 3))


def test_hand_made_hover_grade_and_its_decay():
    pos, vel, rp, rv = _hover()
    c = criteria(DT, pos, vel, rp, rv)
    assert c[0] == pytest.approx(0.01) and c[9] == pytest.approx(0.01)
    assert np.all(c[[1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12]] == 0)
    g = grade_mode(FlightMode.HOVER, c, 0)
    # e_x and ess_x: 0.15 / 0.01 = 15; the other 11 sub-grades are capped at G_max = 100
    assert g.grade == pytest.approx((15 + 15 + 11 * 100) / 13)
    # the tolerance decays below 0.01 m once exp(-N_w / 50) 0.15 < 0.01: N_w > 50 ln 15 = 135.4
    assert grade_mode(FlightMode.HOVER, c, 135).grade > 0
    assert grade_mode(FlightMode.HOVER, c, 136).grade == -100.0
    assert grade_mode(FlightMode.HOVER, c, 136).reason == "tolerance"


def test_jerk_of_a_known_motion():
    t = np.arange(300) * DT
    a = 0.4  # m/s^3
    vel = np.column_stack([a * t**2 / 2, np.zeros_like(t), -a * t**2 / 2])
    pos = np.zeros((300, 3))
    c = criteria(DT, pos, vel, pos, vel)
    assert c[6:9] == pytest.approx([a, 0.0, a], rel=1e-6)


def test_settling_time_and_steady_state_error():
    n = 300
    pos, vel, rp, rv = _hover(n, off=(0, 0, 0))
    pos[:100, 0] += 0.5  # outside the 0.1 m band for the first 2 s
    pos[100:, 1] += 0.03  # then a 3 cm steady error in y
    c = criteria(DT, pos, vel, rp, rv, settle_band_m=0.1)
    assert c[12] == pytest.approx(2.0)
    assert c[10] == pytest.approx(0.03)
    # sequential: the first segment (at rest) does not count for t_s
    c2 = criteria(DT, pos, vel, rp, rv, segment_starts=(0, 150), settle_band_m=0.1)
    assert c2[12] == 0.0


def test_never_settling_is_negative():
    pos, vel, rp, rv = _hover(off=(0, 0, 0))
    pos[-1, 0] += 0.5
    c = criteria(DT, pos, vel, rp, rv)
    assert math.isinf(c[12])
    assert grade_mode(FlightMode.HOVER, c, 0).grade == -100.0


def test_running_check_stops_once_the_mean_must_exceed_the_tolerance():
    tol = np.asarray(TABLE_6_1[FlightMode.HOVER])
    chk = RunningCheck(tol, n_total=100, dt=DT)
    # 0.15 m tolerance over 100 samples: a 1 m error survives 15 samples, not 16
    ok = [chk.update(np.array([1.0, 0, 0]), np.zeros(3)) for _ in range(16)]
    assert all(ok[:15]) and not ok[15]


def _flight(off, amp, freq, n=250):
    t = np.arange(n) * DT
    pos, _, rp, rv = _hover(n, off=(off, 0, 0))
    vel = np.zeros((n, 3))
    vel[:, 0] = amp * np.sin(2 * np.pi * freq * t)
    return criteria(DT, pos, vel, rp, rv)


def test_character_reweights_and_changes_the_choice():
    # A: tight tracking with a 1.5 Hz velocity wobble (jerky); B: 3 cm off, slow and smooth;
    # both have the same mean velocity error
    ca, cb = _flight(0.005, 0.004, 1.5), _flight(0.03, 0.004, 0.1)
    assert ca[3] == pytest.approx(cb[3], rel=1e-2)
    assert ca[6] > 50 * cb[6] and ca[0] < cb[0]
    chosen = {}
    for ch in FlightCharacter:
        g = GradingConfig(character=ch)
        ga = grade_mode(FlightMode.HOVER, ca, 0, g).grade
        gb = grade_mode(FlightMode.HOVER, cb, 0, g).grade
        assert ga > 0 and gb > 0
        chosen[ch] = "A" if ga > gb else "B"
    assert chosen[FlightCharacter.AGILE] == "A"
    assert chosen[FlightCharacter.SMOOTH] == "B"
    assert character_weights(FlightCharacter.NEUTRAL) == pytest.approx(np.ones(13))
    assert np.mean(character_weights(FlightCharacter.AGILE)) == pytest.approx(1.0)


def test_world_velocity_of_one_state_is_the_batch_one():
    from aerolearn.tuning.grading import world_velocity, world_velocity_row

    x = np.random.default_rng(3).uniform(-1.5, 1.5, size=(200, 12))
    rows = np.array([world_velocity_row(r) for r in x])
    np.testing.assert_array_equal(rows, world_velocity(x))
    # a pure yaw of 90 deg turns body u into world y
    one = np.zeros(12)
    one[3], one[8] = 1.0, np.pi / 2
    assert world_velocity_row(one) == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_kappa_scales_every_tolerance_of_table_6_1():
    from aerolearn.tuning.grading import table_tolerances

    tol = np.asarray(TABLE_6_1[FlightMode.MOVE])
    np.testing.assert_allclose(table_tolerances(FlightMode.MOVE, GradingConfig(kappa=0.5)), tol / 2)
    vals = 0.7 * tol  # inside Table 6.1, outside half of it
    assert grade_mode(FlightMode.MOVE, vals, 0).grade > 0
    assert grade_mode(FlightMode.MOVE, vals, 0, GradingConfig(kappa=0.5)).grade == -100.0
    with pytest.raises(ValueError, match="kappa"):
        GradingConfig(kappa=0.0)
