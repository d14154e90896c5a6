"""The ch. 6 NMPC (6.2)/(6.3) on quad-micro and graded episodes on the physics plant."""

import math

import numpy as np
import pytest

from aerolearn.models.params import GRAVITY, load_vehicle
from aerolearn.references.trajectories import Hover
from aerolearn.tuning.episodes import (
    MODES,
    FlightModesConfig,
    fly_physics,
    mode_flight,
    run_episode,
)
from aerolearn.tuning.grading import FlightMode
from aerolearn.tuning.nmpc import TunedNmpc, WeightSet, nmpc_config

VEH = load_vehicle("quad-micro")
GOOD = WeightSet((100, 100, 100, 50, 50, 50), (800, 800, 800, 0.09))


@pytest.fixture(scope="module")
def tuned():
    return TunedNmpc(VEH)


def test_bounds_6_3_reference_and_terminal_weight(tuned, monkeypatch):
    c = nmpc_config(VEH, GOOD)
    assert c.N == 30 and c.Ts == pytest.approx(0.02)
    assert np.allclose(c.W_N, [1.3 * w for w in GOOD.W_x])
    ctrl = tuned.apply(GOOD)
    mg = VEH.mass * GRAVITY
    assert ctrl.lbu[3] == pytest.approx(0.5 * mg) and ctrl.ubu[3] == pytest.approx(1.8 * mg)
    assert ctrl.ubu[0] == pytest.approx(math.radians(35)) and ctrl.lbu[1] == -ctrl.ubu[1]
    assert ctrl.config.thrust_ref_factor == 1.2
    # u^r = [0, 0, 0, 1.2 m g] in the solver's stage reference
    x = np.zeros(12)
    x[2] = 1.2
    seen = {}
    orig = ctrl.solver.set_reference

    def spy(yref, yref_e):
        seen["y"] = np.asarray(yref)
        return orig(yref, yref_e)

    monkeypatch.setattr(ctrl.solver, "set_reference", spy)
    ctrl.step(0.0, x, Hover(duration=2.0), None)
    assert seen["y"].shape == (30, 10)
    assert seen["y"][:, 6:9] == pytest.approx(0.0)
    assert seen["y"][:, 9] == pytest.approx(1.2 * mg)


def test_weights_change_at_run_time_without_rebuild(tuned):
    solver = tuned.controller.solver
    x = np.zeros(12)
    x[2] = 1.0
    ref = Hover(duration=2.0)
    cmds = []
    for w in (GOOD, WeightSet((900, 900, 900, 10, 10, 10), (100, 100, 100, 0.01))):
        ctrl = tuned.apply(w)
        cmds.append(ctrl.step(0.0, x, ref, None).command)
    assert tuned.controller.solver is solver
    assert abs(cmds[0][3] - cmds[1][3]) > 0.1  # a 20 cm climb: heavier z weight, more thrust


def test_flight_modes():
    c = FlightModesConfig()
    seq = mode_flight(FlightMode.SEQUENTIAL, c)
    pts = np.asarray(seq.reference.reference.points)  # held over the horizon (HeldReference)
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.all((d >= 0.6 - 1e-9) & (d <= 1.2 + 1e-9))
    assert seq.segment_times == tuple(k * c.seq_dwell for k in range(c.seq_points))
    assert [m for m in MODES] == [FlightMode.HOVER, FlightMode.MOVE, FlightMode.SEQUENTIAL]


def test_episode_on_the_physics_plant(tuned):
    # the episode mechanics on the plant the NMPC models (the 'ideal' profile, the world this test
    # was written for); the 'flight' world is tests/unit/test_tuning_world.py's
    ideal = FlightModesConfig(profile="ideal")
    ctrl = tuned.apply(GOOD)
    res = run_episode(GOOD, lambda f, tol: fly_physics(VEH, ctrl, f, cfg=ideal), 0, ideal)
    assert res.positive and len(res.modes) == 3
    assert res.grade == pytest.approx(np.mean([m.grade for m in res.modes]))
    # a set that hovers unstably ends the episode at the first mode
    bad = WeightSet((900, 900, 900, 10, 10, 10), (10, 10, 10, 0.01))
    ctrl = tuned.apply(bad)
    res = run_episode(bad, lambda f, tol: fly_physics(VEH, ctrl, f, cfg=ideal), 0, ideal)
    assert not res.positive and res.grade == -100.0
    assert len(res.modes) < 3


def test_tuned_sets_written_as_loadable_nmpc_toml(tmp_path):
    from aerolearn.control.nmpc import PositionNmpcConfig
    from aerolearn.tuning.tune import write_sets

    sets = [(list(GOOD.vector), 12.5), ([200.0] * 3 + [20.0] * 3 + [300.0] * 3 + [0.02], 9.0)]
    paths = write_sets(VEH, sets, tmp_path / "best.toml", "agile")
    assert [p.name for p in paths] == ["best.toml", "best-2.toml"]
    c = PositionNmpcConfig.from_toml(paths[0])
    assert c.W_x == GOOD.W_x and c.W_u == GOOD.W_u
    assert c.thrust_ref_factor == 1.2 and c.bound_mass == VEH.mass and c.tilt_max_deg == 35
    assert PositionNmpcConfig.from_toml(paths[1]).W_u[3] == 0.02


def test_cli_has_tune():
    from aerolearn.cli import build_parser

    a = build_parser().parse_args(["tune", "quad-micro", "--character", "smooth", "--quick"])
    assert a.character == "smooth" and a.episodes == 500 and a.quick and a.space is None


def test_cli_tune_reads_its_search_space_and_names_a_bad_key(tmp_path, monkeypatch):
    import aerolearn.tuning.tune as tune_mod
    from aerolearn.cli import build_parser
    from aerolearn.errors import ConfigError
    from aerolearn.tuning.exploration import SearchSpace

    seen = {}
    monkeypatch.setattr(tune_mod, "tune", lambda *a, **k: seen.update(k) or [tmp_path / "x.toml"])
    good = tmp_path / "space.toml"
    good.write_text(
        "int_low = 1\nint_high = 50\nscales = [1, 1, 1, 0.1, 0.1, 0.1, 1, 1, 1, 1e-4]\n"
    )
    a = build_parser().parse_args(["tune", "quad-m100", "--space", str(good)])
    assert a.fn(a) == 0
    assert seen["space"] == SearchSpace(1, 50, (1, 1, 1, 0.1, 0.1, 0.1, 1, 1, 1, 1e-4))
    bad = tmp_path / "bad.toml"
    bad.write_text("int_lo = 1\n")
    a = build_parser().parse_args(["tune", "quad-m100", "--space", str(bad)])
    with pytest.raises(ConfigError, match="int_lo"):
        a.fn(a)


def test_cached_reference_windows_are_the_references_own():
    from aerolearn.tuning.episodes import CachedReference

    ref = mode_flight(FlightMode.SEQUENTIAL).reference
    cached = CachedReference(ref)
    for t in (0.0, 4.98, 5.0, 5.02, 19.9):
        a, b = cached.window(t, 0.02, 31), ref.window(t, 0.02, 31)
        for f in ("t", "pos", "vel", "acc", "yaw"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        assert cached.window(t, 0.02, 31) is a  # computed once
        assert not a.pos.flags.writeable
    assert cached.duration == ref.duration


def test_tune_adapts_the_thrust_weight_scale_to_the_vehicle_mass(tmp_path, monkeypatch):
    import aerolearn.tuning.tune as tune_mod
    from aerolearn.tuning.exploration import REFERENCE_MASS_KG, SearchSpace

    assert SearchSpace().for_mass(REFERENCE_MASS_KG) == SearchSpace()
    heavy = SearchSpace().for_mass(3.8)
    assert heavy.scales[:9] == SearchSpace().scales[:9]
    assert heavy.scales[9] == pytest.approx(1e-3 * (0.89 / 3.8) ** 2)
    specs = []
    monkeypatch.setattr(tune_mod, "pmap", lambda fn, s, *a, **k: specs.extend(s) or [])
    tune_mod.tune("quad-m100", tmp_path / "t.toml", model="given.pt", sessions=2, progress=False)
    assert [s.exploration.space for s in specs] == [heavy, heavy]
    given = SearchSpace(1, 50)
    specs.clear()
    tune_mod.tune("quad-m100", tmp_path / "t.toml", model="given.pt", space=given, progress=False)
    assert specs[0].exploration.space == given


def test_held_reference_holds_the_current_sample_over_the_horizon():
    """The thesis's x^r = x^r_{N_c}: the window repeats the reference at t0, even across a step."""
    from aerolearn.tuning.episodes import HeldReference

    c = FlightModesConfig()
    held = mode_flight(FlightMode.SEQUENTIAL, c).reference
    assert isinstance(held, HeldReference)
    ref = held.reference
    t0 = c.seq_dwell - 0.1  # 0.1 s before the first step: the reference's own window crosses it
    w, own = held.window(t0, 0.02, 31), ref.window(t0, 0.02, 31)
    now = ref.evaluate(t0)
    assert np.ptp(own.pos, axis=0).max() > 0.5  # the preview sees the next setpoint
    np.testing.assert_allclose(w.pos, np.repeat(np.asarray(now.pos).reshape(1, 3), 31, axis=0))
    np.testing.assert_allclose(w.t, t0 + 0.02 * np.arange(31))
    assert w.yaw.shape == (31,) and held.duration == ref.duration
    pre = FlightModesConfig(horizon_reference="preview")
    assert not isinstance(mode_flight(FlightMode.SEQUENTIAL, pre).reference, HeldReference)
    with pytest.raises(ValueError, match="horizon_reference"):
        FlightModesConfig(horizon_reference="future")


#: the thesis's tuned set of section 6.6.1
THESIS_661 = WeightSet((16, 11, 13, 2.0, 2.1, 2.3), (17, 13, 76, 0.058))


def test_a_set_that_settles_before_the_next_step_gets_a_finite_settling_time(tuned):
    """Issue #22: with the reference previewed over the horizon the NMPC leaves each setpoint
    about N dt early and the grading scored every step as never settled (t_s = inf); held
    constant, as the thesis writes it, the thesis's own set settles within a second."""
    from aerolearn.tuning.episodes import grade_trace

    seen = {}
    for hr in ("preview", "constant"):
        c = FlightModesConfig(profile="ideal", horizon_reference=hr)
        f = mode_flight(FlightMode.SEQUENTIAL, c)
        trace = fly_physics(VEH, tuned.apply(THESIS_661), f, cfg=c)
        seen[hr] = grade_trace(trace, f, 0).criteria[12]
    assert seen["preview"] == math.inf
    assert 0.0 < seen["constant"] < 4.5  # Table 6.1's sequential t_s tolerance


def test_a_weight_vector_of_the_wrong_length_is_refused():
    w = WeightSet.from_vector(np.arange(1.0, 11.0))
    assert w.W_x == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and w.W_u == (7.0, 8.0, 9.0, 10.0)
    with pytest.raises(ValueError, match="10 entries"):
        WeightSet.from_vector(np.arange(1.0, 12.0))
    with pytest.raises(ValueError, match="got 9"):
        WeightSet.from_vector(list(range(9)))
