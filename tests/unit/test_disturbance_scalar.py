"""The fans' scalar per-event evaluation against the array form it replaced, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from aerolearn.models.dynamics import rotation_zyx
from aerolearn.sim.disturbances import AIR_DENSITY, Effect, Fan, FanGust, thesis_fans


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
