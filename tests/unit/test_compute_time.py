"""Computation time in the loop (issue #21, point 2): a command applies after its step's latency.

* ``DECLARED``: a command computed from the measurement at tick ``k`` applies at tick
  ``k + ceil(latency / tick)``; deterministic.
* ``REALTIME``: the latency is the step's measured wall time; a step longer than one period keeps
  the controller busy and the events that fall meanwhile are skipped (still logged).
* The GP-NMPC's hyperparameter fit runs off the loop and its wait is not computation.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest

from aerolearn.experiments import metrics
from aerolearn.interfaces import CommandKind, ComputeTiming, ControlOutput
from aerolearn.log import Log
from aerolearn.models import load_vehicle
from aerolearn.models.trim import hover_trim
from aerolearn.references.trajectories import Hover
from aerolearn.sim.runner import compute_timing, simulate, start_flight
from aerolearn.sim.settings import RunnerConfig

V = load_vehicle("tricopter-3dp")
RATE = 50.0
PERIOD = 1.0 / RATE
STEP_T = 0.2  # s: the controllers command a thrust step from this measurement on


def _hover_cmd(scale: float = 1.0) -> np.ndarray:
    trim = hover_trim(V)
    return np.array([trim.phi, trim.theta, 0.0, V.hover_thrust * math.cos(trim.phi) * scale])


class StepController:
    """Hover, then (from ``STEP_T`` on) 20 % more thrust; each step sleeps ``sleep_s``."""

    def __init__(self, sleep_s: float = 0.0, step: bool = True, rate_hz: float = RATE):
        self.name, self.rate_hz = "step", rate_hz
        self.sleep_s, self.step_on = sleep_s, step

    def reset(self) -> None:
        pass

    def step(self, t, measurement, reference, estimate):
        if self.sleep_s:
            time.sleep(self.sleep_s)
        stepped = self.step_on and t >= STEP_T - 1e-9
        cmd = _hover_cmd(1.2 if stepped else 1.0)
        return ControlOutput(cmd, CommandKind.ATTITUDE_THRUST, {"stepped": float(stepped)})


def _fly(ctrl, duration=0.6, compute=ComputeTiming.DECLARED, latency=None, seed=0) -> Log:
    return simulate(
        V,
        ctrl,
        Hover(point=(0, 0, 1.0), duration=duration),
        duration,
        x0=hover_trim(V).state((0.0, 0.0, 1.0)),
        config=RunnerConfig(fly_away_m=100.0, compute=compute),
        seed=seed,
        compute_latency_s=latency,
        initial_command=_hover_cmd(),  # the trim: a late first command changes nothing
    )


def _effect_delay(log: Log, hover: Log) -> float:
    """Seconds from the measurement of the first stepped command to the first row whose altitude
    left the hover flight's."""
    t_meas = log.t[np.flatnonzero(log.ctrl["stepped"] > 0.5)[0]]
    moved = np.flatnonzero(np.abs(log.state[:, 2] - hover.state[:, 2]) > 1e-12)
    return float(log.t[moved[0]] - t_meas)


def test_a_slow_controller_flown_realtime_applies_late_and_skips_events():
    hover = _fly(StepController(step=False))
    instant = _fly(StepController())
    slow = _fly(StepController(sleep_s=1.5 * PERIOD), compute=ComputeTiming.REALTIME)
    # the instant controller's step moves the vehicle within one row; the slow one's only after
    # its 30 ms: the plant flew on under the old command meanwhile
    assert _effect_delay(instant, hover) == pytest.approx(PERIOD)
    assert _effect_delay(slow, hover) >= 1.5 * PERIOD
    comp = metrics.summary(slow).compute
    assert comp["mode"] == "realtime" and comp["period_ms"] == pytest.approx(20.0)
    assert comp["median_ms"] >= 1.5 * PERIOD * 1e3
    assert comp["late_per_1000"] >= 900
    assert comp["skipped_events"] >= len(slow) // 3
    # a skipped event still logs its row (uniform grid) with NaN controller info
    assert len(slow) == len(instant)
    np.testing.assert_allclose(np.diff(slow.t), PERIOD)
    skipped = slow.ctrl["compute_skipped"] > 0.5
    assert np.all(np.isnan(slow.ctrl["stepped"][skipped]))
    assert np.all(np.isnan(slow.ctrl["compute_ms"][skipped]))
    assert np.all(np.isfinite(slow.meas[skipped]))
    assert slow.meta["compute"]["skipped_events"] == comp["skipped_events"]
    # the instant controller's commands are on time
    assert metrics.summary(instant).compute["late_per_1000"] == 0.0


def _applied_ticks(latency: float) -> tuple[int, int]:
    """(tick of the first stepped measurement, tick from which its command is applied)."""
    ctrl = StepController()
    flight = start_flight(
        V,
        ctrl,
        Hover(point=(0, 0, 1.0), duration=0.4),
        0.4,
        x0=hover_trim(V).state((0.0, 0.0, 1.0)),
        config=RunnerConfig(fly_away_m=100.0),
        compute_latency_s=latency,
        initial_command=_hover_cmd(),
    )
    advanced: list[tuple[int, float]] = []
    advance = flight.advance

    def spy(k: int, nxt: int) -> int:
        advanced.append((k, float(flight.applied[3])))
        return advance(k, nxt)

    flight.advance = spy  # type: ignore[method-assign]
    flight.run(None)
    k_meas = round(STEP_T / flight.sch.tick)
    high = _hover_cmd(1.2)[3]
    k_applied = next(k for k, thrust in advanced if thrust == high)
    return k_meas, k_applied


def test_declared_latency_applies_whole_ticks_later():
    # 4.3 ms at 500 Hz ticks: ceil(2.15) = 3 ticks, 6 ms
    k, k_applied = _applied_ticks(4.3e-3)
    assert k_applied == k + 3
    k, k_applied = _applied_ticks(0.0)
    assert k_applied == k
    log = _fly(StepController(), latency=4.3e-3)
    assert log.meta["compute"]["declared_ticks"] == 3
    assert np.all(log.ctrl["compute_latency_ms"] == pytest.approx(6.0))
    comp = metrics.summary(log).compute
    assert comp["declared_ms"] == pytest.approx(4.3) and comp["late_per_1000"] == 0.0


def test_declared_runs_are_bitwise_identical_even_with_a_sleeping_controller(tmp_path):
    # declared 30 ms > one period: every other event is skipped, the same way each time
    runs = [_fly(StepController(sleep_s=0.004 * (1 + i)), latency=0.03, seed=3) for i in range(2)]
    a, b = runs
    assert a.meta["compute"]["skipped_events"] > 0
    machine = ("wall_time_s", "machine", "compute_ms")
    assert a.equals(b, ignore=machine)
    # the log keeps the timing through a save and load
    back = Log.load(a.save(tmp_path / "a.npz"))
    assert back.equals(a) and back.meta["compute"] == a.meta["compute"]
    assert metrics.summary(back).compute == metrics.summary(a).compute


def test_compute_timing_context_overrides_every_flight():
    with compute_timing(ComputeTiming.REALTIME):
        log = _fly(StepController(), duration=0.2)
    assert log.meta["compute"]["mode"] == "realtime"
    assert _fly(StepController(), duration=0.2).meta["compute"]["mode"] == "declared"


class _SlowFit:
    """``fit_hyperparameters`` that first sleeps (a fit slower than its declared latency)."""

    def __init__(self, real, sleep_s: float):
        self.real, self.sleep_s, self.calls = real, sleep_s, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        time.sleep(self.sleep_s)
        return self.real(*args, **kwargs)


def test_gp_fit_runs_off_the_loop_and_its_wait_is_not_computation(monkeypatch):
    import aerolearn.learning.gp as gp_mod
    from aerolearn.experiments.flight import fly_built
    from aerolearn.ocp import Backend
    from aerolearn.recipes import FlightSetting, GpOptions, LabelSettings, LearningOptions, build
    from aerolearn.sim.disturbances import ConstantForce

    slow = _SlowFit(gp_mod.fit_hyperparameters, 0.4)  # x 3 axes: 1.2 s of wall time
    monkeypatch.setattr(gp_mod, "fit_hyperparameters", slow)
    m100 = load_vehicle("quad-m100")
    long_s, latency = 2.0, 0.3
    settings = LabelSettings(
        learning=LearningOptions(backend=Backend.CASADI_RTI),
        gp=GpOptions(long_s=long_s, fit_latency_s=latency),
    )
    built = build("gp-nmpc", FlightSetting(m100), settings)
    assert built.compute_latency_s == pytest.approx(6.3e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = fly_built(
            built,
            m100,
            Hover(point=(0, 0, 1.5), duration=3.5),
            3.5,
            (ConstantForce(force=(1.0, -0.5, 0.0)),),
            seed=0,
            label="gp-nmpc",
        )
    # the fit ran in a child process (its calls are counted there); the joining step's wait
    # below shows that its sleeps ran
    ctrl = log.ctrl
    t_c = float(np.nanmin(ctrl["gp_fit_started_s"]))
    assert t_c == pytest.approx(long_s + 0.1, abs=0.1)  # long_s after the first full input
    ready = log.t[np.flatnonzero(ctrl["gp_ready"] > 0.5)[0]]
    assert ready == pytest.approx(t_c + latency, abs=PERIOD + 1e-9)
    assert float(np.nanmin(ctrl["gp_fit_arrived_s"])) == pytest.approx(ready)
    # the step that started the fit did not fit; the one that joined it waited, off the clock
    start = np.flatnonzero(log.t >= t_c - 1e-9)[0]
    assert ctrl["compute_ms"][start] < 500.0
    join = np.flatnonzero(log.t >= ready - 1e-9)[0]
    assert ctrl["offloop_wait_ms"][join] > 300.0
    assert ctrl["compute_ms"][join] < 500.0
    comp = metrics.summary(log).compute
    assert comp["max_ms"] < 500.0
    assert comp["declared_ms"] == pytest.approx(6.3)


class LatentUserController(StepController):
    """A user's controller class that declares its computation time."""

    compute_latency_s = 0.011

    def __init__(self) -> None:
        super().__init__(step=False)


def test_labels_declare_their_latency_with_a_source():
    from aerolearn.recipes import COMPUTE_LATENCY, FlightSetting, build, describe_latencies

    setting = FlightSetting(V)
    for label, ms in (("pid", 0.3), ("flc", 0.2), ("flc-i", 0.2), ("sl-flc", 0.2)):
        built = build(label, setting)
        assert built.compute_latency_s * 1e3 == pytest.approx(ms)
        assert "AMD EPYC" in built.compute_latency_source
    assert COMPUTE_LATENCY["nmpc"].ms == pytest.approx(4.3)
    assert COMPUTE_LATENCY["nmpc-nmhe"].ms == pytest.approx(4.4)
    assert COMPUTE_LATENCY["gp-nmpc"].ms == pytest.approx(6.3)
    assert COMPUTE_LATENCY["cascade"].ms == COMPUTE_LATENCY["cascade-nmhe"].ms == pytest.approx(1.3)
    assert {label for label, _ in describe_latencies()} >= set(COMPUTE_LATENCY)
    user = build(f"{__name__}:LatentUserController", setting)
    assert user.compute_latency_s == pytest.approx(0.011)
    plain = build(f"{__name__}:StepController", setting)
    assert plain.compute_latency_s == 0.0 and "without" in plain.compute_latency_source


def test_cli_show_labels_and_run_realtime(tmp_path, capsys):
    import json

    from aerolearn.cli import main

    assert main(["show", "labels"]) == 0
    out = capsys.readouterr().out
    assert "nmpc-nmhe" in out and "4.4 ms" in out and "Fig. 3.8h" in out
    assert main(
        ["run", "pid/circle", "--quick", "--realtime", "--no-progress", "--out", str(tmp_path)]
    ) in (0, 3)
    doc = json.loads((tmp_path / "metrics.json").read_text())
    comp = doc["runs"]["pid"]["compute"]
    assert comp["mode"] == "realtime" and comp["median_ms"] > 0
    assert "late /1000" in (tmp_path / "report.md").read_text()
