"""The settings of one simulated flight (:class:`RunnerConfig`): read by the flight loop
(:mod:`aerolearn.sim.loop`) and by :func:`aerolearn.sim.runner.simulate`, which builds it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from aerolearn.config import require
from aerolearn.interfaces import ComputeTiming
from aerolearn.sim.plant import PlantConfig
from aerolearn.sim.sensors import SensorConfig


@dataclass(frozen=True)
class RunnerConfig:
    """Settings of one simulated flight.

    Attributes
    ----------
    plant : integrator and low-level loop
    sensors : measurement model
    disturbance_rate_hz : how often time-varying disturbance effects are re-evaluated, Hz
    fly_away_m : distance from the reference beyond which the run stops as a fly-away, m
    max_tilt_deg : roll or pitch beyond which the run stops as a crash, deg
    max_impact_speed : ground impact speed beyond which the run stops as a crash, m/s
    diverged_mean_m : mean position error over the run above which it is ``diverged``, m
    diverged_peak_m : peak position error above which the run is ``diverged``, m
    diverged_altitude_m : altitude excursion ``max |z - z_ref|`` above which it is ``diverged``, m
    feasible_speed : reference speed above which the pre-flight check warns, m/s
    feasible_tilt_deg : tilt of the required thrust vector above which the check warns, deg
    thrust_margin : fraction of the rotors' maximum total thrust the reference may require
    compute : when a controller step's command reaches the plant (:class:`ComputeTiming`):
        after the declared latency (``DECLARED``, deterministic) or after the step's measured
        wall time (``REALTIME``); see the module docstring
    """

    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    disturbance_rate_hz: float = 200.0
    fly_away_m: float = 8.0
    max_tilt_deg: float = 80.0
    max_impact_speed: float = 2.5
    diverged_mean_m: float = 1.0
    diverged_peak_m: float = 4.0
    diverged_altitude_m: float = 2.0
    feasible_speed: float = 20.0
    feasible_tilt_deg: float = 60.0
    thrust_margin: float = 0.9
    compute: ComputeTiming = ComputeTiming.DECLARED

    def __post_init__(self) -> None:
        require(self.disturbance_rate_hz > 0, "runner.disturbance_rate_hz", "must be positive")
        require(self.fly_away_m > 0, "runner.fly_away_m", "must be positive")
        require(0 < self.max_tilt_deg <= 180, "runner.max_tilt_deg", "must be in (0, 180]")
        require(self.max_impact_speed > 0, "runner.max_impact_speed", "must be positive")
        for f in (
            "diverged_mean_m",
            "diverged_peak_m",
            "diverged_altitude_m",
            "feasible_speed",
        ):
            v = getattr(self, f)
            require(v > 0 and not math.isnan(v), f"runner.{f}", "must be positive")
        require(0 < self.feasible_tilt_deg < 90, "runner.feasible_tilt_deg", "must be in (0, 90)")
        require(0 < self.thrust_margin <= 1, "runner.thrust_margin", "must be in (0, 1]")
        require(
            isinstance(self.compute, ComputeTiming),
            "runner.compute",
            "a ComputeTiming ('declared' or 'realtime')",
        )
