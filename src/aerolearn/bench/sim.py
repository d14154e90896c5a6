"""``aerolearn bench sim``: real-time factor of the plant + low-level loop.

Flies a hover of the 3D-printed tricopter at a 1 kHz plant step with the 500 Hz attitude loop,
driven by a constant attitude/thrust command at 50 Hz (so the controller costs nothing), with and
without a disturbance set, and reports simulated seconds per wall-clock second on one core.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from aerolearn.models import load_vehicle
from aerolearn.references import Hover
from aerolearn.sim.disturbances import FanGust, GroundEffect, PayloadDrop
from aerolearn.sim.interfaces import CommandKind, ControlOutput
from aerolearn.sim.plant import PlantConfig
from aerolearn.sim.runner import RunnerConfig, simulate


@dataclass
class _Constant:
    command: np.ndarray
    name: str = "constant"
    rate_hz: float = 50.0

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate) -> ControlOutput:
        return ControlOutput(self.command, CommandKind.ATTITUDE_THRUST, {})


def run_sim_benchmark(quick: bool = False, vehicle: str = "tricopter-3dp") -> dict:
    """Measure the real-time factor; returns a JSON-ready dict."""
    v = load_vehicle(vehicle)
    duration = 5.0 if quick else 60.0
    ref = Hover(point=(0.0, 0.0, 1.0), duration=duration)
    ctrl = _Constant(np.array([0.0, 0.0, 0.0, v.hover_thrust]))
    cfg = RunnerConfig(plant=PlantConfig(dt=0.001), fly_away_m=1e6)
    out: dict = {
        "vehicle": vehicle,
        "plant_dt_s": 0.001,
        "low_level_rate_hz": cfg.plant.low_level.rate_hz,
    }
    cases = {
        "no disturbance": (),
        "payload + ground effect + fans": (PayloadDrop((1.0,), (0.05,)), GroundEffect(), FanGust()),
    }
    for name, dist in cases.items():
        simulate(v, ctrl, ref, 0.1, disturbances=dist, config=cfg)  # compile / warm up
        t0 = time.perf_counter()
        log = simulate(v, ctrl, ref, duration, disturbances=dist, config=cfg)
        wall = time.perf_counter() - t0
        out[name] = {
            "simulated_s": duration,
            "wall_s": wall,
            "real_time_factor": duration / wall,
            "compiled": bool(log.meta["plant_compiled"]),
        }
    return out


def format_table(d: dict) -> str:
    """A human-readable table of :func:`run_sim_benchmark`'s result."""
    lines = [
        f"plant {1 / d['plant_dt_s']:.0f} Hz + low-level loop {d['low_level_rate_hz']:.0f} Hz, vehicle {d['vehicle']}",
        f"{'case':34s} {'sim [s]':>8s} {'wall [s]':>9s} {'real-time factor':>17s}",
    ]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(
                f"{k:34s} {v['simulated_s']:8.1f} {v['wall_s']:9.3f} {v['real_time_factor']:16.0f}x"
            )
    return "\n".join(lines)
