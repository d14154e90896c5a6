"""``aerolearn bench sim``: real-time factor of the plant + low-level loop.

Flies a hover of the 3D-printed tricopter at a 1 kHz plant step with the 500 Hz attitude loop,
driven by a constant attitude/thrust command at 50 Hz (so the controller costs nothing), with and
without disturbances, and reports simulated seconds per wall-clock second on one core. Each case
is flown ``repeats`` times, the cases interleaved, and the shortest wall time counts (on a shared
machine the others include time slices of other processes). ``disturbed_over_clean`` is the wall
time with every disturbance (payload drop, ground effect, fans, outdoor wind) over the clean
flight's; each case's ``over_clean`` is its own ratio; ``effects_compiled`` says whether the
disturbances ran inside the compiled plant step (:mod:`aerolearn.sim.effects`) or in Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import load_vehicle
from aerolearn.references import Hover
from aerolearn.sim.disturbances import GroundEffect, PayloadDrop
from aerolearn.sim.plant import PlantConfig
from aerolearn.sim.runner import simulate
from aerolearn.sim.settings import RunnerConfig
from aerolearn.sim.wind import FanGust, OutdoorWind


@dataclass
class _Constant:
    command: np.ndarray
    name: str = "constant"
    rate_hz: float = 50.0

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate) -> ControlOutput:
        return ControlOutput(self.command, CommandKind.ATTITUDE_THRUST, {})


def run_sim_benchmark(
    quick: bool = False, vehicle: str = "tricopter-3dp", repeats: int = 3
) -> dict:
    """Measure the real-time factors; returns a JSON-ready dict (see the module docstring)."""
    v = load_vehicle(vehicle)
    duration = 5.0 if quick else 60.0
    ref = Hover(point=(0.0, 0.0, 1.0), duration=duration)
    ctrl = _Constant(np.array([0.0, 0.0, 0.0, v.hover_thrust]))
    cfg = RunnerConfig(plant=PlantConfig(dt=0.001), fly_away_m=1e6)
    out: dict = {
        "vehicle": vehicle,
        "plant_dt_s": 0.001,
        "low_level_rate_hz": cfg.plant.low_level.rate_hz,
        "repeats": repeats,
    }
    cases = {
        "no disturbance": (),
        "payload + ground effect + fans": (PayloadDrop((1.0,), (0.05,)), GroundEffect(), FanGust()),
        "all: payload + ground effect + fans + outdoor wind": (
            PayloadDrop((1.0,), (0.05,)),
            GroundEffect(),
            FanGust(),
            OutdoorWind(),
        ),
    }
    walls: dict[str, list[float]] = {name: [] for name in cases}
    compiled: dict[str, bool] = {}
    effects_compiled: dict[str, bool] = {}
    for dist in cases.values():
        simulate(v, ctrl, ref, 0.1, disturbances=dist, config=cfg)  # compile / warm up
    for _ in range(repeats):
        for name, dist in cases.items():
            t0 = time.perf_counter()
            log = simulate(v, ctrl, ref, duration, disturbances=dist, config=cfg)
            walls[name].append(time.perf_counter() - t0)
            compiled[name] = bool(log.meta["plant_compiled"])
            effects_compiled[name] = bool(log.meta["effects_compiled"])
    clean = min(walls["no disturbance"])
    for name in cases:
        wall = min(walls[name])
        out[name] = {
            "simulated_s": duration,
            "wall_s": wall,
            "wall_all_s": walls[name],
            "real_time_factor": duration / wall,
            "over_clean": wall / clean,
            "compiled": compiled[name],
            "effects_compiled": effects_compiled[name],
        }
    out["disturbed_over_clean"] = out["all: payload + ground effect + fans + outdoor wind"][
        "over_clean"
    ]
    return out


def format_table(d: dict) -> str:
    """A human-readable table of :func:`run_sim_benchmark`'s result."""
    lines = [
        f"plant {1 / d['plant_dt_s']:.0f} Hz + low-level loop {d['low_level_rate_hz']:.0f} Hz, vehicle {d['vehicle']}",
        f"{'case (shortest of the repeats)':34s} {'sim [s]':>8s} {'wall [s]':>9s} "
        f"{'real-time factor':>17s}",
    ]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(
                f"{k:34s} {v['simulated_s']:8.1f} {v['wall_s']:9.3f} {v['real_time_factor']:16.0f}x"
                f"   ({v['over_clean']:.2f}x clean)"
            )
    lines.append(f"disturbed_over_clean (all disturbances): {d['disturbed_over_clean']:.2f}")
    return "\n".join(lines)
