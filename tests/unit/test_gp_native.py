"""The compiled GP mixture (aerolearn.learning.gp_native) against the NumPy reference path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aerolearn.learning import gp_native
from aerolearn.learning.gp import (
    GpNumericalWarning,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
)
from aerolearn.learning.mixture import DisturbanceMixture

pytestmark = pytest.mark.skipif(not gp_native.available(), reason="no C compiler")

HYPERS = [
    Hyperparameters(lengthscales=tuple(np.linspace(0.8, 3.0, 10)), signal_var=2.0, noise_var=0.3),
    Hyperparameters(lengthscales=(1.5,) * 10, signal_var=0.7, noise_var=0.05),
    Hyperparameters(lengthscales=tuple(np.linspace(4.0, 0.5, 10)), signal_var=1.2, noise_var=0.8),
]


def _signal(rng: np.random.Generator, n: int) -> np.ndarray:
    t = np.arange(n) * 0.02
    base = np.column_stack([np.sin(0.7 * t), np.cos(0.3 * t) * 1.5, 0.2 * np.sin(2.1 * t)])
    return base + 0.4 * rng.standard_normal((n, 3))


def _pair(**cfg) -> tuple[DisturbanceMixture, DisturbanceMixture, np.ndarray]:
    """Two mixtures with the same sub-GP1, one compiled, one on the NumPy path, and the data."""
    rng = np.random.default_rng(7)
    xi = _signal(rng, 2000)
    probe = DisturbanceMixture(MixtureConfig(**cfg), n_axes=3, dt=0.02)
    A, Y = [], []
    for k in range(6, 6 + 3 * 120, 3):  # 120 sub-GP1 points, every 3rd sample
        A.append(probe.features(xi[k - 6 : k]))
        Y.append(xi[k])
    A, Y = np.stack(A, axis=1), np.stack(Y, axis=1)
    T = np.arange(A.shape[1]) * 0.06
    out = []
    for compiled in (True, False):
        mix = DisturbanceMixture(MixtureConfig(compiled=compiled, **cfg), n_axes=3, dt=0.02)
        mix.set_long_term(HYPERS, A, Y, T)
        for k in range(6):  # the history of the first window sample
            mix.add(T[-1] + (k - 6) * 0.02, xi[400 + k])
        out.append(mix)
    assert out[0].compiled and not out[1].compiled
    return out[0], out[1], xi[406:]


@pytest.mark.parametrize("moment_matching", [True, False])
def test_compiled_mixture_agrees_with_numpy_to_1e9(moment_matching):
    # a window of 60 slides 5 times over (downdates, exact refreshes every 50 samples)
    mc, mn, xi = _pair(window=60, refresh_every=50)
    worst = 0.0
    for k in range(360):
        t = 10.0 + k * 0.02
        mc.add(t, xi[k])
        mn.add(t, xi[k])
        if k % 7 == 0 or k > 340:
            (a, va), (b, vb) = (m.predict_horizon(16, moment_matching) for m in (mc, mn))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
            np.testing.assert_allclose(va, vb, rtol=0, atol=1e-9)
            worst = max(worst, float(np.max(np.abs(a - b))))
            assert np.max(np.abs(a)) > 0.1  # a real prediction, not the nominal zero
    np.testing.assert_allclose(mc._beta, mn._beta, rtol=0, atol=1e-9 * np.max(np.abs(mn._beta)))
    # the compiled path keeps the lower triangle of the symmetric S^-1 current
    np.testing.assert_allclose(
        np.tril(mc._Sinv), np.tril(mn._Sinv), rtol=0, atol=1e-9 * np.max(np.abs(mn._Sinv))
    )
    np.testing.assert_array_equal(mc._active, mn._active)
    assert mc.jitter_count == mn.jitter_count and mc.fallback_count == mn.fallback_count == 0
    # the one-step prediction at an arbitrary input
    a = mn.features() + 0.3
    for x, y in zip(mc.predict(a, 20.0), mn.predict(a, 20.0), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9)
    assert worst < 1e-9


def test_compiled_mixture_falls_back_like_numpy():
    rng = np.random.default_rng(4)
    A = np.repeat(rng.uniform(-1, 1, (30, 10)), 4, axis=0)  # every point four times
    y = np.repeat(rng.standard_normal(30), 4)
    hyper = Hyperparameters(lengthscales=(1.0,) * 10, signal_var=1.0, noise_var=0.0)
    T = np.arange(A.shape[0]) * 0.02
    counts = []
    for compiled in (True, False):
        mix = DisturbanceMixture(MixtureConfig(jitter=(0.0,), compiled=compiled), dt=0.02)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GpNumericalWarning)
            mix.set_long_term([hyper] * 3, np.stack([A] * 3), np.stack([y] * 3), T)
            for k in range(20):
                mix.add(T[-1] + k * 0.02, np.ones(3))
        assert mix.compiled is compiled
        m, v = mix.predict_horizon(10)
        assert np.all(m == 0) and np.all(v == 0)
        counts.append(mix.fallback_count)
    assert counts == [3, 3]


def test_pseudo_periodic_kernel_stays_on_numpy_path():
    hyper = Hyperparameters(lengthscales=(1.0,) * 10, signal_var=1.0, noise_var=0.1, pp_var=0.5)
    mix = DisturbanceMixture(MixtureConfig(kernel=KernelKind.PSEUDO_PERIODIC), dt=0.02)
    rng = np.random.default_rng(0)
    mix.set_long_term(
        [hyper] * 3,
        rng.standard_normal((3, 20, 10)),
        rng.standard_normal((3, 20)),
        np.arange(20) * 0.06,
    )
    assert mix.ready and not mix.compiled


@pytest.mark.parametrize("jitter", [(0.0, 1e-4), (0.0,)])
def test_window_pivots_on_the_ladder_like_numpy(jitter):
    # noise-free targets that repeat: the window's new samples duplicate old ones, their Schur
    # pivots are ~0. With a rung above 0 both paths take it (the compiled one in its one-call
    # update); with none the compiled call hands the sample to the step-by-step path, which
    # recomputes the inverse exactly, retries and falls the axis back, as the NumPy path does
    rng = np.random.default_rng(3)
    A = rng.uniform(-1, 1, (3, 40, 10))
    Y = rng.standard_normal((3, 40))
    hyper = Hyperparameters(lengthscales=(1.0,) * 10, signal_var=1.0, noise_var=0.0)
    pattern = np.tile(rng.standard_normal((4, 3)), (30, 1))  # period 4: inputs repeat exactly
    runs = []
    for compiled in (True, False):
        cfg = MixtureConfig(window=30, jitter=jitter, refresh_every=0, compiled=compiled)
        mix = DisturbanceMixture(cfg, dt=0.02)
        mix.set_long_term([hyper] * 3, A, Y, np.arange(40) * 0.02)
        assert mix.compiled is compiled
        means = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GpNumericalWarning)
            for k, xi in enumerate(pattern):
                mix.add(1.0 + k * 0.02, xi)
                means.append(mix.predict_horizon(4)[0])
        runs.append((mix.jitter_count, mix.fallback_count, np.array(means), mix.healthy))
    (jc, fc, mc, hc), (jn, fn, mn, hn) = runs
    assert (jc, fc) == (jn, fn)
    np.testing.assert_array_equal(hc, hn)
    np.testing.assert_allclose(mc, mn, rtol=0, atol=1e-6)
    if len(jitter) > 1:
        assert jc > 0 and fc == 0  # the jitter rung was taken, no axis fell back
    else:
        assert fc == 3 and not hc.any()  # no rung: every axis fell back to the nominal model
