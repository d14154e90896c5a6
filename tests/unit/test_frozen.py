"""Frozen measurements (#23.4): detection, the estimators' distrust and the controllers' hover hold."""

from __future__ import annotations

import numpy as np
import pytest
from test_nmhe import TRUE
from test_nmhe_gating import _fly

from aerolearn.control.hold import FrozenHold
from aerolearn.errors import ConfigError
from aerolearn.estimation.gating import FreezeDetector
from aerolearn.estimation.nmhe import Nmhe
from aerolearn.interfaces import CommandKind, ControlOutput
from aerolearn.models import GRAVITY
from aerolearn.references import Hover

RATE = 50.0


def _noisy(n: int, sigma: float = 0.002, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    base = np.column_stack([np.sin(0.3 * t + i) for i in range(12)])
    return base + sigma * rng.standard_normal((n, 12))


def test_noise_and_a_noise_free_convergence_are_never_frozen():
    det = FreezeDetector()
    for k, z in enumerate(_noisy(2000)):
        assert not det.update(k / RATE, z).any()
    # a noise-free state that settles to rest (changes shrink to nothing, then none at all)
    det.reset()
    for k in range(3000):
        z = np.full(12, 1.0) + np.exp(-k / 50.0) * np.ones(12)
        assert not det.update(k / RATE, z).any()
    assert det.detections == 0


def test_a_stuck_group_is_frozen_after_the_window_and_released_when_it_moves():
    det = FreezeDetector(window_s=0.15, min_samples=4)
    zs = _noisy(300)
    zs[100:200, 0:3] = zs[99, 0:3]  # the position repeats its last value, the rest is fresh
    flags = [det.update(k / RATE, z).copy() for k, z in enumerate(zs)]
    frozen = [k for k, f in enumerate(flags) if f[0]]
    assert frozen[0] == 100 + round(0.15 * RATE) and frozen[-1] == 199
    assert not any(f[1:].any() for f in flags)  # velocity, attitude, rates stayed fresh
    assert det.detections == 1 and det.since(0) != det.since(0)  # NaN: moving again
    with pytest.raises(ConfigError, match="freeze_ratio"):
        FreezeDetector(ratio=2.0)


def test_the_nmhe_distrusts_a_frozen_sample_and_restarts_after_it():
    held: dict[str, np.ndarray] = {}

    def freeze(k, meas):
        if 150 <= k < 200:
            held.setdefault("z", meas.copy())
            return held["z"].copy()
        return meas

    outs = _fly(Nmhe(), 260, freeze)
    frozen = [k for k, o in enumerate(outs) if o.info["frozen"]]
    assert frozen and frozen[0] <= 150 + 6 and frozen[-1] == 199
    assert all(outs[k].info["trusted"] == 0.0 and outs[k].info["skipped"] for k in frozen)
    assert outs[-1].info["frozen_detections"] == 1.0
    # the freeze (1.7 s) outlasted max_age_s: the window restarted, then trusted again
    assert outs[-1].info["resets"] >= 1 and outs[-1].info["trusted"] == 1.0
    assert np.allclose(outs[-1].params, TRUE, rtol=0.15)  # refilling from its prior


class _Recorder:
    """A controller that commands a fixed tilt and records what it is stepped with."""

    name = "rec"
    rate_hz = RATE

    def __init__(self) -> None:
        self.steps: list[float] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1

    def step(self, t, measurement, reference, estimate):
        self.steps.append(t)
        return ControlOutput(
            np.array([0.0, 0.2, 0.0, 20.0]), CommandKind.ATTITUDE_THRUST, {"fallback": 0.0}
        )


def test_the_hold_stops_stepping_the_controller_and_brakes_to_a_hover():
    inner = _Recorder()
    hold = FrozenHold(inner, mass=1.5, phi_trim=-0.05)  # resets the inner controller
    ref = Hover(point=(0.0, 0.0, 1.0), duration=10.0)
    zs = _noisy(400)
    zs[:, 3:6] = 0.0
    zs[:, 3] = 1.0 + 0.01 * np.random.default_rng(1).standard_normal(400)  # 1 m/s forward
    zs[:, 6:9] = 0.0
    zs[150:300, 0:6] = zs[149, 0:6]  # position and velocity stuck
    outs = [hold.step(k / RATE, z, ref, None) for k, z in enumerate(zs)]
    held = [k for k, o in enumerate(outs) if o.info["frozen"]]
    assert held[0] == 150 + round(0.15 * RATE) and held[-1] == 299
    assert all(outs[k].info["fallback"] == 1.0 for k in held)
    assert not any(inner.steps[i] in [k / RATE for k in held] for i in range(len(inner.steps)))
    first, last = outs[held[0]].command, outs[held[-1]].command
    assert first[1] < -0.05  # pitched back: braking the 1 m/s it last trusted
    assert last[0] == pytest.approx(-0.05, abs=0.02) and abs(last[1]) < 0.03  # trim, near level
    assert last[3] == pytest.approx(1.5 * GRAVITY, rel=0.03)  # the hover thrust of its mass
    assert inner.resets == 2  # once when built, once when the measurements came back
    assert outs[-1].info["frozen_detections"] == 1.0 and not outs[-1].info["frozen"]


class _Resumable(_Recorder):
    def __init__(self) -> None:
        super().__init__()
        self.resumed = 0

    def resume(self) -> None:
        self.resumed += 1


def test_after_the_hold_a_controller_that_can_resume_keeps_what_it_learned():
    inner = _Resumable()
    hold = FrozenHold(inner, mass=1.5)
    zs = _noisy(300)
    zs[100:200, 0:3] = zs[99, 0:3]
    ref = Hover(point=(0.0, 0.0, 1.0), duration=10.0)
    for k, z in enumerate(zs):
        hold.step(k / RATE, z, ref, None)
    assert inner.resumed == 1 and inner.resets == 1  # resumed, not reset, after the freeze


def test_the_gp_nmpc_resumes_with_its_gp_and_without_its_last_sample():
    from aerolearn.control.gp_nmpc import GpNmpc, GpNmpcConfig, chapter5_nmpc

    gp = GpNmpc(GpNmpcConfig(nmpc=chapter5_nmpc(1.442)))
    ref = Hover(point=(0.0, 0.0, 1.0), duration=10.0)
    x = np.zeros(12)
    x[2] = 1.0
    for k in range(5):
        gp.step(k / 50.0, x, ref, None)
    mixture = gp.mixture
    assert gp._prev is not None
    gp.resume()
    assert gp.mixture is mixture and gp._prev is None and gp.nmpc._cold
