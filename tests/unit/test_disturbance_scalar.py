"""Per-event scalar evaluations of the disturbances against the array forms they replaced,
bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerolearn.models.dynamics import rotation_zyx
from aerolearn.sim.disturbances import AIR_DENSITY, Effect
from aerolearn.sim.wind import Fan, FanGust, OutdoorWind, thesis_fans


def _array_wind(fan: FanGust, t: float, p: np.ndarray) -> np.ndarray:
    """The array form of the fans' wind (as it was before the scalar rewrite)."""
    run = fan._run
    if t < fan.t_start:
        return np.zeros(3)
    k = min(int(t / run["gust_dt"]), run["gust"].shape[0] - 1)
    rel = p[None, :] - run["pos"]
    axial = np.einsum("ij,ij->i", rel, run["dir"])
    radial = np.linalg.norm(rel - axial[:, None] * run["dir"], axis=1)
    speed = run["speeds"] * run["gust"][k] * fan.reference_distance / np.maximum(axial, 0.5)
    speed *= np.exp(-((radial / fan.jet_radius) ** 2)) * (axial > 0)
    return (speed[:, None] * run["dir"]).sum(axis=0)


def _array_force(fan: FanGust, t: float, x: np.ndarray) -> np.ndarray:
    v_rel = _array_wind(fan, t, x[0:3]) - rotation_zyx(*(float(v) for v in x[6:9])) @ x[3:6]
    return 0.5 * AIR_DENSITY * fan.cda * np.linalg.norm(v_rel) * v_rel


@pytest.mark.parametrize(
    "fan",
    [
        FanGust(),
        FanGust(fans=thesis_fans(2.2, chapter=4), t_start=1.0),
        FanGust(fans=(*thesis_fans(), Fan((1.0, 2.0, 0.5), (0.3, -0.2, 0.9)))),
        FanGust(fans=thesis_fans()[:1], turbulence=0.0),
    ],
)
def test_scalar_fans_equal_array_form_bitwise(fan):
    fan.reset(np.random.default_rng(3), 30.0)
    rng = np.random.default_rng(1)
    scale = np.array([3, 3, 1, 2, 2, 2, 0.3, 0.3, 3, 1, 1, 1])
    nonzero = 0
    for _ in range(3000):
        t = rng.uniform(0.0, 30.0)
        x = rng.standard_normal(12) * scale
        eff = Effect(1.0, 1.0, 1.0)
        start = rng.standard_normal(3)
        eff.force[:] = start
        fan.apply(t, x, eff)
        want = start + _array_force(fan, t, x)
        assert eff.force.tobytes() == want.tobytes()
        assert fan.wind_velocity(t, x[0:3]).tobytes() == _array_wind(fan, t, x[0:3]).tobytes()
        nonzero += bool(np.any(_array_wind(fan, t, x[0:3]) != 0))
    assert nonzero > 100  # the samples reach the jets


def _array_outdoor(w: OutdoorWind, t: float) -> np.ndarray:
    """The outdoor wind (5.22) as it was computed before (NumPy scalar noise, array delta)."""
    T = w.period
    shape = (
        0.5 * math.sin(4 * math.pi * t / T) ** 4
        + math.cos(math.pi * t / T) ** 3
        + math.sin(2 * math.pi * t / T) ** 2
        + math.sin(2 * math.pi * t / T)
    )
    noise = w._run["noise"][min(int(t / 0.01), len(w._run["noise"]) - 1)]
    return np.asarray(w.delta) * (w.f_m * shape + noise)


def test_outdoor_wind_per_component_equals_array_form_bitwise():
    wind = OutdoorWind(delta=(0.5, -0.3, 0.1))
    wind.reset(np.random.default_rng(2), 40.0)
    rng = np.random.default_rng(5)
    for _ in range(3000):
        t = rng.uniform(0.0, 40.0)
        eff = Effect(1.0, 1.0, 1.0)
        start = rng.standard_normal(3)
        eff.force[:] = start
        wind.apply(t, np.zeros(12), eff)
        want = start + _array_outdoor(wind, t)
        assert eff.force.tobytes() == want.tobytes()
        assert wind.force(t).tobytes() == _array_outdoor(wind, t).tobytes()
