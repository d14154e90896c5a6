"""Reference trajectories: derivatives, geometry, holds, windows, validation, configuration."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aerolearn.config import from_mapping, to_mapping
from aerolearn.errors import ConfigError, ShapeError
from aerolearn.references import (
    REFERENCE_CLASSES,
    Circle,
    FigureEight,
    HeightSection,
    Hover,
    MoveToSetpoint,
    Reference,
    ReferenceKind,
    SequentialSetpoints,
    SinusoidalHover,
    SlantedCircle,
    Square,
    TwoHeightCircle,
    WallSurvey,
    filtered_velocity,
    random_setpoints,
    reference_from_config,
)

# references with non-trivial options (ramps, starts, tilts); all are smooth inside (t_start, duration)
CASES = {
    "hover": Hover(point=(0.3, -0.2, 1.1), duration=5.0, yaw=0.4),
    "move": MoveToSetpoint(start=(0, 0, 1), goal=(1.0, -0.5, 1.6), duration=6.0, t_start=1.0),
    "seq": SequentialSetpoints(
        points=((0, 0, 1), (1, 0, 1), (1, 1, 1.5)), dwell=3.0, transition=1.5
    ),
    "sinus": SinusoidalHover(
        point=(0, 0, 1.3), amplitude=0.5, period=4.0, duration=10.0, t_start=1.0
    ),
    "circle": Circle(radius=1.5, speed=1.0, laps=1.5, ramp=2.0, t_start=0.5, start_angle=0.3),
    "circle-cw": Circle(radius=1.0, speed=0.7, center=(1.0, -1.0), clockwise=True, laps=1.0),
    "two-height": TwoHeightCircle(),
    "two-height-lap": TwoHeightCircle.chapter4(section="lap", n_low=1, transition=3.0),
    "slanted": SlantedCircle(tilt=0.4, tilt_azimuth=0.7, ramp=1.0, laps=1.0),
    "eight": FigureEight(period=10.0, laps=2.0, ramp=1.5, t_start=0.5),
    "square": Square(side=1.5, speed=0.5, ramp=1.0, laps=2),
    "square-cw": Square(side=1.0, speed=0.8, ramp=0.5, clockwise=True, center=(0.5, 0.5)),
    "wall": WallSurvey(width=3.0, z_min=1.0, z_max=3.0, wall_yaw=0.6),
}


def _cross_z(p: np.ndarray, v: np.ndarray) -> np.ndarray:
    return p[:, 0] * v[:, 1] - p[:, 1] * v[:, 0]


def _interior(ref, n: int = 400, seed: int = 0) -> np.ndarray:
    t0 = getattr(ref, "t_start", 0.0)
    rng = np.random.default_rng(seed)
    return np.sort(rng.uniform(t0 + 1e-3, ref.duration - 1e-3, n))


@pytest.mark.parametrize("name", CASES)
def test_velocity_and_acceleration_are_derivatives(name: str) -> None:
    ref = CASES[name]
    t = _interior(ref)
    h = 1e-5
    a, b, c = ref.evaluate(t - h), ref.evaluate(t), ref.evaluate(t + h)
    np.testing.assert_allclose((c.pos - a.pos) / (2 * h), b.vel, atol=2e-5)
    np.testing.assert_allclose((c.vel - a.vel) / (2 * h), b.acc, atol=2e-4)
    assert b.pos.shape == b.vel.shape == b.acc.shape == (len(t), 3)
    assert b.yaw.shape == (len(t),)
    assert np.all(np.isfinite(b.acc))


@pytest.mark.parametrize("name", CASES)
def test_protocol_hold_and_window(name: str) -> None:
    ref = CASES[name]
    assert isinstance(ref, Reference)
    end = ref.evaluate(ref.duration)
    after = ref.evaluate([ref.duration + 0.5, ref.duration + 100.0])
    np.testing.assert_allclose(after.pos, np.vstack([end.pos, end.pos]))
    np.testing.assert_array_equal(after.vel, 0.0)
    np.testing.assert_array_equal(after.acc, 0.0)
    t_start = getattr(ref, "t_start", 0.0)
    before = ref.evaluate([t_start - 0.3, -5.0])
    np.testing.assert_allclose(before.pos, np.vstack([ref.evaluate(t_start).pos] * 2))
    np.testing.assert_array_equal(before.vel, 0.0)
    w = ref.window(1.234, 0.02, 30)
    e = ref.evaluate(1.234 + 0.02 * np.arange(30))
    for f in ("t", "pos", "vel", "acc", "yaw"):
        np.testing.assert_array_equal(getattr(w, f), getattr(e, f))
    assert ref.evaluate(0.7).pos.shape == (1, 3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.yaw = 1.0  # type: ignore[misc]


def test_circle_geometry_speed_and_laps() -> None:
    ref = Circle()  # thesis: r = 1.5 m, 1 m/s, z = 1.5 m, one lap
    assert ref.duration == pytest.approx(2 * math.pi * 1.5)
    s = ref.evaluate(np.linspace(0, ref.duration, 500))
    np.testing.assert_allclose(np.linalg.norm(s.pos[:, :2], axis=1), 1.5)
    np.testing.assert_allclose(s.pos[:, 2], 1.5)
    np.testing.assert_allclose(np.linalg.norm(s.vel, axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(s.acc, axis=1), 1.0**2 / 1.5)
    np.testing.assert_allclose(s.pos[-1], s.pos[0], atol=1e-12)  # closed lap
    # counter-clockwise: angular momentum about z is positive
    assert np.all(_cross_z(s.pos, s.vel) > 0)
    cw = Circle(clockwise=True).evaluate(np.linspace(0, 5, 50))
    assert np.all(_cross_z(cw.pos, cw.vel) < 0)


def test_circle_ramp_starts_and_ends_at_rest_and_covers_the_laps() -> None:
    ref = Circle(radius=1.0, speed=0.8, laps=2.0, ramp=2.0, start_angle=0.5, center=(1.0, 2.0))
    assert ref.duration == pytest.approx(2 * 2 * math.pi / 0.8 + 2.0)
    s = ref.evaluate([0.0, 1.0, 5.0, ref.duration])
    np.testing.assert_allclose(s.vel[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(s.acc[[0, -1]], 0.0, atol=1e-12)
    assert 0.0 < np.linalg.norm(s.vel[1]) < 0.8
    assert np.linalg.norm(s.vel[2]) == pytest.approx(0.8)
    start = np.array([1.0 + math.cos(0.5), 2.0 + math.sin(0.5), 1.5])
    np.testing.assert_allclose(s.pos[0], start)
    np.testing.assert_allclose(s.pos[-1], start, atol=1e-9)  # exactly two laps
    # duration given instead of laps
    d = Circle(radius=1.0, speed=0.8, duration=ref.duration, ramp=2.0)
    assert d.laps == pytest.approx(2.0)
    with pytest.raises(ConfigError, match="laps/duration"):
        Circle(laps=2.0, duration=3.0)


def test_two_height_circle_sections() -> None:
    ref = TwoHeightCircle()  # ch. 3: r = 1 m, 0.7 m <-> 0.15 m, half-lap sections, 2 low
    half = math.pi * 1.0 / 0.42
    assert ref.section_time == pytest.approx(half)
    # the climbs end areas II and IV near 15 s and 30 s, as in Fig. 3.9
    assert 2 * half == pytest.approx(15.0, abs=0.1) and 4 * half == pytest.approx(30.0, abs=0.2)
    assert ref.duration == pytest.approx(5 * half)
    lows = ref.low_sections()
    assert len(lows) == 2
    assert lows[0] == pytest.approx((half + 1.0, 2 * half - 1.0))
    assert lows[1] == pytest.approx((3 * half + 1.0, 4 * half - 1.0))
    t = np.linspace(0, ref.duration, 4001)
    s = ref.evaluate(t)
    np.testing.assert_allclose(np.linalg.norm(s.pos[:, :2], axis=1), 1.0)
    in_low = np.zeros_like(t, dtype=bool)
    for a, b in lows:
        in_low |= (t >= a) & (t <= b)
    np.testing.assert_allclose(s.pos[in_low, 2], 0.15)
    wide = np.zeros_like(t, dtype=bool)
    for a, b in ref.low_sections(include_transitions=True):
        wide |= (t >= a) & (t <= b)
    np.testing.assert_allclose(s.pos[~wide, 2], 0.7)
    assert np.all((s.pos[:, 2] >= 0.15 - 1e-12) & (s.pos[:, 2] <= 0.7 + 1e-12))
    ch4 = TwoHeightCircle.chapter4(section=HeightSection.LAP, n_low=1)
    assert (ch4.z_high, ch4.z_low) == (0.8, 0.125)
    assert ch4.duration == pytest.approx(3 * 2 * math.pi / 0.42)


def test_slanted_circle_lies_in_a_tilted_plane() -> None:
    ref = SlantedCircle(radius=1.0, center=(0.5, 0.0, 1.2), tilt=0.3)
    s = ref.evaluate(np.linspace(0, ref.duration, 300))
    c = np.array([0.5, 0.0, 1.2])
    np.testing.assert_allclose(np.linalg.norm(s.pos - c, axis=1), 1.0)
    e1, e2 = ref.basis()
    normal = np.cross(e1, e2)
    np.testing.assert_allclose((s.pos - c) @ normal, 0.0, atol=1e-12)
    assert np.ptp(s.pos[:, 2]) == pytest.approx(2 * math.sin(0.3), rel=1e-3)
    np.testing.assert_allclose(np.linalg.norm(s.vel, axis=1), ref.speed)


def test_figure_eight_extent_and_crossing() -> None:
    ref = FigureEight(length=2.6, width=1.3, z=1.1)
    s = ref.evaluate(np.linspace(0, ref.duration, 4001))
    assert np.ptp(s.pos[:, 0]) == pytest.approx(2.6, rel=1e-6)
    assert np.ptp(s.pos[:, 1]) == pytest.approx(1.3, rel=1e-5)
    np.testing.assert_allclose(s.pos[0], [0.0, 0.0, 1.1], atol=1e-12)
    np.testing.assert_allclose(s.pos[2000], [0.0, 0.0, 1.1], atol=1e-12)  # half lap: the crossing


def test_square_visits_corners_with_finite_velocity() -> None:
    ref = Square(side=1.5, speed=0.5, ramp=1.0, z=1.2)
    assert ref.duration == pytest.approx(4 * (1.5 / 0.5 + 1.0))
    corners = ref.corners
    assert corners.shape == (5, 3)
    times = np.arange(5) * 4.0
    s = ref.evaluate(times)
    np.testing.assert_allclose(s.pos, corners, atol=1e-12)
    np.testing.assert_allclose(s.vel, 0.0, atol=1e-12)  # stops at each corner
    dense = ref.evaluate(np.linspace(0, ref.duration, 4001))
    speed = np.linalg.norm(dense.vel, axis=1)
    assert speed.max() == pytest.approx(0.5)
    # on the square's boundary
    d = np.abs(dense.pos[:, :2])
    np.testing.assert_allclose(np.max(d, axis=1), 0.75, atol=1e-12)


def test_wall_survey_faces_the_wall_at_constant_distance() -> None:
    ref = WallSurvey(wall_yaw=0.6, width=4.0, z_min=1.0, z_max=3.0, row_spacing=1.0)
    s = ref.evaluate(np.linspace(0, ref.duration, 3001))
    np.testing.assert_allclose(s.yaw, 0.6)
    dist = (ref.wall_point - s.pos) @ ref.facing
    np.testing.assert_allclose(dist, 4.5, atol=1e-12)
    assert np.max(np.linalg.norm(s.vel, axis=1)) == pytest.approx(0.5)
    assert s.pos[:, 2].min() == pytest.approx(1.0)
    assert s.pos[:, 2].max() == pytest.approx(3.0)
    assert ref.vertices.shape == (6, 3)  # three passes
    assert ref.duration == pytest.approx(3 * (4.0 / 0.5 + 1.0) + 2 * (1.0 / 0.5 + 1.0))


def test_setpoints_and_moves() -> None:
    pts = random_setpoints(8, seed=3)
    steps = np.linalg.norm(np.diff(np.asarray(pts), axis=0), axis=1)
    assert np.all((steps >= 0.6 - 1e-12) & (steps <= 1.2 + 1e-12))
    assert random_setpoints(8, seed=3) == pts
    seq = SequentialSetpoints(points=pts, dwell=4.0)  # steps, as in the thesis
    assert seq.duration == 32.0
    s = seq.evaluate(np.arange(8) * 4.0 + 2.0)
    np.testing.assert_allclose(s.pos, np.asarray(pts))
    np.testing.assert_array_equal(s.vel, 0.0)
    mv = MoveToSetpoint(start=(0, 0, 1), goal=(1, 0, 1), duration=5, t_start=1, move_time=2)
    s = mv.evaluate([1.0, 2.0, 3.0])
    np.testing.assert_allclose(s.pos[:, 0], [0.0, 0.5, 1.0])
    assert s.vel[1, 0] == pytest.approx(15 / 8 / 2)  # quintic peak: 15/8 * distance / time
    step = MoveToSetpoint(start=(0, 0, 1), goal=(1, 0, 1), duration=5, t_start=1, move_time=0)
    np.testing.assert_allclose(step.evaluate([0.5, 1.0, 1.01]).pos[:, 0], [0.0, 0.0, 1.0])


def test_sinusoidal_hover() -> None:
    ref = SinusoidalHover(point=(0, 0, 1.3), amplitude=0.5, period=8.0, duration=16.0)
    s = ref.evaluate([0.0, 2.0, 6.0])
    np.testing.assert_allclose(s.pos[:, 2], [1.3, 1.8, 0.8])
    np.testing.assert_allclose(s.pos[:, :2], 0.0)


def test_filtered_velocity_lags_and_smooths() -> None:
    base = MoveToSetpoint(start=(0, 0, 1), goal=(2, 0, 1), duration=8, t_start=1, move_time=3)
    f = filtered_velocity(base, tau=0.2, dt=0.005)
    t = np.linspace(0, 8, 801)
    sf, sb = f.evaluate(t), base.evaluate(t)
    np.testing.assert_array_equal(sf.pos, sb.pos)
    # equals the continuous first-order filter of the true velocity (fine explicit Euler)
    h = 1e-4
    tf = np.arange(0.0, 8.0 + h, h)
    u = base.evaluate(tf).vel[:, 0]
    y = np.zeros_like(u)
    for k in range(1, len(tf)):
        y[k] = y[k - 1] + h / 0.2 * (u[k - 1] - y[k - 1])
    np.testing.assert_allclose(sf.vel[:, 0], np.interp(t, tf, y), atol=5e-3)
    assert np.max(np.abs(sf.vel[:, 0] - sb.vel[:, 0])) > 0.05  # but it does lag
    # it integrates to the same displacement and settles after the move
    assert np.trapezoid(sf.vel[:, 0], t) == pytest.approx(2.0, abs=1e-3)
    assert abs(f.evaluate(7.9).vel[0, 0]) < 1e-3
    fast = filtered_velocity(base, tau=0.0, dt=1e-3).evaluate(t)
    np.testing.assert_allclose(fast.vel, sb.vel, atol=2e-3)


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (Hover, {"point": (0, 0)}, "point"),
        (Hover, {"duration": -1.0}, "duration"),
        (Hover, {"point": (0, float("nan"), 1)}, "point[1]"),
        (Circle, {"radius": 0.0}, "radius"),
        (Circle, {"speed": -1.0}, "speed"),
        (Circle, {"laps": 1.0, "ramp": 10.0}, "ramp"),
        (Circle, {"center": (0, 0, 0)}, "center"),
        (TwoHeightCircle, {"z_low": 0.9}, "z_low"),
        (TwoHeightCircle, {"transition": 100.0}, "transition"),
        (TwoHeightCircle, {"n_low": 0}, "n_low"),
        (TwoHeightCircle, {"section": "quarter"}, "section"),
        (SlantedCircle, {"tilt": 2.0}, "tilt"),
        (FigureEight, {"width": 0.0}, "width"),
        (Square, {"laps": 0}, "laps"),
        (Square, {"ramp": -1.0}, "ramp"),
        (WallSurvey, {"z_max": 0.5, "z_min": 1.0}, "z_max"),
        (SequentialSetpoints, {"points": ()}, "points"),
        (SequentialSetpoints, {"dwell": 1.0, "transition": 2.0}, "transition"),
        (MoveToSetpoint, {"duration": 2.0, "t_start": 1.0, "move_time": 2.0}, "duration"),
        (SinusoidalHover, {"amplitude": "big"}, "amplitude"),
    ],
)
def test_validation_names_the_field(cls, kwargs, field) -> None:
    with pytest.raises(ConfigError, match=rf"^{__import__('re').escape(field)}"):
        cls(**kwargs)


def test_bad_times_and_windows() -> None:
    ref = Circle()
    with pytest.raises(ShapeError):
        ref.evaluate(np.zeros((2, 2)))
    with pytest.raises(ShapeError):
        ref.evaluate([0.0, float("nan")])
    with pytest.raises(ConfigError, match="dt"):
        ref.window(0.0, 0.0, 3)
    with pytest.raises(ConfigError, match="n"):
        ref.window(0.0, 0.1, 0)


def test_reference_from_config() -> None:
    for kind in ReferenceKind:
        ref = reference_from_config(kind, {})
        assert isinstance(ref, REFERENCE_CLASSES[kind])
        again = from_mapping(type(ref), to_mapping(ref))  # TOML round trip
        assert again.duration == pytest.approx(ref.duration)
    ref = reference_from_config("two-height-circle", {"section": "lap", "center": [0.5, 0.0]})
    assert ref.section is HeightSection.LAP and ref.center == (0.5, 0.0)
    seq = reference_from_config("sequential-setpoints", {"points": [[0, 0, 1], [1, 0, 1]]})
    assert seq.points == ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0))
    f = reference_from_config("circle", {"laps": 2, "velocity_filter_tau": 0.1})
    assert f.duration == pytest.approx(2 * 2 * math.pi * 1.5)
    with pytest.raises(ConfigError, match="not one of"):
        reference_from_config("spiral", {})
    with pytest.raises(ConfigError, match="radiuss"):
        reference_from_config("circle", {"radiuss": 1.0})
    with pytest.raises(ConfigError, match="radius"):
        reference_from_config(ReferenceKind.CIRCLE, {"radius": -1.0})
