"""The disturbances evaluated inside the compiled plant step against their Python evaluation:
the effects bit for bit (the fans to rounding of their relative velocity), and whole flights
identical whether the C loop or the Python loop updates the effects and checks the exits."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import hover_trim, load_vehicle
from aerolearn.references import Hover
from aerolearn.sim.disturbances import (
    BatterySag,
    CoefficientDrift,
    ConstantForce,
    Disturbance,
    Effect,
    GroundEffect,
    PayloadDrop,
    ThrustMapError,
    has_compiled_form,
)
from aerolearn.sim.effects import CompiledEffect, compilable, run_inputs
from aerolearn.sim.plant import EXT_SIZE, ChunkEvents, PlantConfig, PlantModel
from aerolearn.sim.runner import simulate
from aerolearn.sim.sensors import SensorConfig
from aerolearn.sim.settings import RunnerConfig
from aerolearn.sim.wind import Fan, FanGust, OutdoorWind, thesis_fans

V = load_vehicle("tricopter-3dp")
CFG = PlantConfig()
TICK = CFG.tick


@dataclass(frozen=True)
class PythonOnly(Disturbance):
    """A time-varying disturbance with no compiled form and no effect: its flight evaluates every
    disturbance in Python, at loop events, as before the compiled effects."""

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        pass


@dataclass(frozen=True)
class FanOverride(FanGust):
    """A subclass that overrides ``apply`` alone: no compiled form."""

    def apply(self, t: float, x: np.ndarray, eff: Effect) -> None:
        super().apply(t, x, eff)


def _python_effects(dists, t, x) -> np.ndarray:
    eff = Effect(V.mass, V.KF, V.Ktau)
    for d in dists:
        d.apply(t, x, eff)
    return np.array([eff.mass, eff.KF, eff.Ktau, *eff.force, *eff.torque])


def _compiled(dists, duration=30.0, seed=4):
    for i, d in enumerate(dists):
        d.reset(np.random.default_rng(seed + i), duration)
    model = PlantModel.get(V, CFG, None, 0.0)
    effect = CompiledEffect.get(dists)
    assert model.compiled and effect is not None
    params, tables = run_inputs(dists)
    events = ChunkEvents(1, TICK, 2.5, 1.4, effect, (V.mass, V.KF, V.Ktau), params, tables)
    return model, events


TIME_ONLY = [
    (PayloadDrop((1.0, 2.5, 2.5), (0.05, 0.1, 0.02)),),
    (OutdoorWind(),),
    (OutdoorWind(delta=(0.5, -0.3, 0.1), f_m=4.0, period=3.0),),
    (CoefficientDrift(),),
    (CoefficientDrift(phase_ktau=-0.6, t_start=3.0, period=2.0),),
    (BatterySag(loss=0.2, duration=20.0),),
    (ThrustMapError(0.1),),
    (ConstantForce((0.3, -1.0, 2.0), t_start=4.0),),
    (
        PayloadDrop((1.0,), (0.05,)),
        GroundEffect(),
        OutdoorWind(),
        CoefficientDrift(),
        ConstantForce((0.1, 0.2, 0.3)),
        BatterySag(),
        ThrustMapError(-0.05),
        OutdoorWind(f_m=1.0),
    ),
]


@pytest.mark.parametrize("dists", TIME_ONLY, ids=lambda ds: "+".join(type(d).__name__ for d in ds))
def test_compiled_effects_equal_python_bitwise(dists):
    model, events = _compiled(dists)
    rng = np.random.default_rng(1)
    z, vec, seen = np.zeros(EXT_SIZE), np.zeros(9), set()
    for _ in range(600):
        k = int(rng.integers(0, 15_000))
        z[0:12] = rng.standard_normal(12)
        model.effect_at(z, vec, k, events)
        want = _python_effects(dists, k * TICK, z[0:12].copy())
        assert vec.tobytes() == want.tobytes(), (k, vec - want)
        seen.add(want.tobytes())
    if not isinstance(dists[0], ThrustMapError):
        assert len(seen) > 1  # the samples see the effect change over time


FANS = [
    FanGust(),
    FanGust(fans=thesis_fans(2.2, chapter=4), t_start=1.0, speed_range=(4.2, 4.8)),
    FanGust(fans=(*thesis_fans(), Fan((1.0, 2.0, 0.5), (0.3, -0.2, 0.9)))),
    FanGust(fans=thesis_fans()[:1], turbulence=0.0),
]


@pytest.mark.parametrize("fan", FANS)
def test_compiled_fans_equal_python(fan):
    """Bit for bit at rest in the body frame (the relative velocity is the wind's); otherwise to
    the rounding of NumPy's BLAS product R @ v (a few 1e-16 of the force)."""
    dists = (fan, OutdoorWind())
    model, events = _compiled(dists)
    rng = np.random.default_rng(2)
    scale = np.array([3, 3, 1, 2, 2, 2, 0.3, 0.3, 3, 1, 1, 1])
    z, vec, nonzero, worst = np.zeros(EXT_SIZE), np.zeros(9), 0, 0.0
    for i in range(2000):
        k = int(rng.integers(0, 15_000))
        z[0:12] = rng.standard_normal(12) * scale
        if i % 2 == 0:
            z[3:6] = 0.0
        model.effect_at(z, vec, k, events)
        want = _python_effects(dists, k * TICK, z[0:12].copy())
        if i % 2 == 0:
            assert vec.tobytes() == want.tobytes(), (k, vec - want)
        else:
            worst = max(worst, float(np.max(np.abs(vec - want)) / (1.0 + np.max(np.abs(want)))))
        nonzero += bool(np.any(fan.wind_velocity(k * TICK, z[0:3]) != 0))
    assert worst < 1e-14
    assert nonzero > 100  # the samples reach the jets


def test_compiled_form_detection():
    assert all(has_compiled_form(d) for ds in TIME_ONLY for d in ds)
    assert has_compiled_form(FanGust()) and has_compiled_form(GroundEffect())
    assert not has_compiled_form(PythonOnly()) and not has_compiled_form(FanOverride())
    assert compilable((GroundEffect(), FanGust())) and not compilable((FanGust(), PythonOnly()))


@dataclass
class Const:
    command: np.ndarray
    name: str = "const"
    rate_hz: float = 50.0

    def reset(self):
        pass

    def step(self, t, measurement, reference, estimate):
        return ControlOutput(np.array(self.command), CommandKind.ATTITUDE_THRUST, {})


def _fly(dists, duration=3.0, z0=1.0, sensors=None, scale=1.0, rate_hz=50.0):
    trim = hover_trim(V)
    cmd = np.array([trim.phi, trim.theta, 0.0, V.hover_thrust * math.cos(trim.phi) * scale])
    cfg = RunnerConfig(fly_away_m=100.0, sensors=sensors or SensorConfig())
    return simulate(
        V,
        Const(cmd, rate_hz=rate_hz),
        Hover(point=(0, 0, z0), duration=duration),
        duration,
        x0=trim.state((0.0, 0.0, z0)),
        disturbances=dists,
        seed=3,
        config=cfg,
    )


def _same_logs(a, b, exact=True):
    for name in ("t", "state", "meas", "command", "actuators", "truth", "ref_pos"):
        x, y = getattr(a, name), getattr(b, name)
        if exact:
            assert x.tobytes() == y.tobytes(), name
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=name)
    for key in ("exit_status", "exit_time"):
        assert a.meta[key] == b.meta[key], key


FLIGHTS = {
    "clean": (),
    "payload+ground+wind+drift": (
        PayloadDrop((0.7, 1.9), (0.05, 0.03)),
        GroundEffect(),
        OutdoorWind(),
        CoefficientDrift(period=1.0),
    ),
}


@pytest.mark.parametrize("name", list(FLIGHTS))
@pytest.mark.parametrize("delayed", [False, True])
def test_flight_in_the_c_loop_equals_the_python_loop(name, delayed):
    """The C loop's effect updates and exit checks at the disturbance ticks, without loop events
    there, fly the same flight bit for bit (a delayed sensor keeps the events; 30 Hz controller
    events fall between the disturbance ticks)."""
    sensors = SensorConfig(delay_s=0.013) if delayed else None
    dists = FLIGHTS[name]
    c_loop = _fly(dists, z0=0.3, sensors=sensors, rate_hz=30.0)
    python = _fly((*dists, PythonOnly()), z0=0.3, sensors=sensors, rate_hz=30.0)
    assert c_loop.meta["plant_compiled"]
    _same_logs(c_loop, python)


def test_crash_between_controller_events_stops_at_the_same_tick():
    """A push down that crashes the vehicle: the C loop finds the exit at the disturbance tick
    where the Python loop found it (between two 5 Hz controller events)."""
    push = (ConstantForce((0.0, 0.0, -60.0), t_start=0.33),)
    c_loop = _fly(push, duration=3.0, z0=0.5, rate_hz=5.0)
    python = _fly((*push, PythonOnly()), duration=3.0, z0=0.5, rate_hz=5.0)
    assert c_loop.meta["exit_status"] == "crash"
    assert round(c_loop.meta["exit_time"] / 0.2, 6) % 1 != 0  # not at a controller event
    _same_logs(c_loop, python)


def test_fan_flight_in_the_c_loop_close_to_the_python_loop():
    """With fans the compiled relative velocity rounds differently from NumPy's BLAS product:
    the flights agree to rounding, not to the bit."""
    dists = (FanGust(), GroundEffect(), PayloadDrop((1.0,), (0.05,)))
    c_loop = _fly(dists)
    python = _fly((*dists, PythonOnly()))
    override = _fly((FanOverride(), GroundEffect(), PayloadDrop((1.0,), (0.05,))))
    _same_logs(python, override)  # the subclass without a compiled form runs in Python
    _same_logs(c_loop, python, exact=False)
    assert np.ptp(c_loop.truth[:, 1]) > 0.1  # the fans push


def test_meta_says_where_the_effects_ran():
    four = (PayloadDrop((1.0,), (0.05,)), GroundEffect(), FanGust(), OutdoorWind())
    assert _fly(four, duration=0.2).meta["effects_compiled"]
    assert _fly((), duration=0.2).meta["effects_compiled"]
    assert not _fly((*four, PythonOnly()), duration=0.2).meta["effects_compiled"]
