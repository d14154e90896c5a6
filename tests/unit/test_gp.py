"""GP regression of thesis chapter 5: fit, predictions, moment matching, the LSTM mixture."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from aerolearn.config import ConfigError
from aerolearn.learning.gp import (
    GaussianProcess,
    GpNumericalError,
    GpNumericalWarning,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
    fit_hyperparameters,
)
from aerolearn.learning.mixture import DisturbanceMixture


def _planted(A):
    return np.sin(A[:, 0]) * np.cos(0.5 * A[:, 1])


@pytest.fixture(scope="module")
def planted_gp():
    rng = np.random.default_rng(0)
    A = rng.uniform(-2, 2, (120, 2))
    y = _planted(A) + 0.05 * rng.standard_normal(120)
    hyper = fit_hyperparameters(A, y)
    return GaussianProcess(hyper, A, y), hyper


def test_gp_recovers_planted_function(planted_gp):
    gp, hyper = planted_gp
    rng = np.random.default_rng(1)
    At = rng.uniform(-1.5, 1.5, (300, 2))
    mean, var = gp.predict(At)
    rmse = float(np.sqrt(np.mean((mean - _planted(At)) ** 2)))
    assert rmse < 0.03  # the noise is 0.05 and the function spans +-1
    # the learned noise variance is the planted one (0.05^2) within a factor 2
    assert 0.5 * 0.05**2 < hyper.noise_var < 2 * 0.05**2
    # the posterior is confident inside the data and reverts to the prior far away
    assert np.all(var < 0.1 * hyper.signal_var)
    far_mean, far_var = gp.predict(np.array([[30.0, 30.0]]))
    assert abs(far_mean[0]) < 1e-6 and far_var[0] == pytest.approx(hyper.signal_var, rel=1e-6)


def test_moment_matching_zero_variance_is_deterministic(planted_gp):
    gp, _ = planted_gp
    mu = np.array([0.3, -0.4])
    m0, v0 = gp.predict(mu)
    mm, vm = gp.predict_uncertain(mu, np.zeros((2, 2)))
    assert mm == pytest.approx(m0[0], abs=1e-12)
    assert vm == pytest.approx(v0[0], rel=1e-6, abs=1e-10)


@pytest.mark.parametrize("sigma", [np.diag([0.1, 0.2]), np.array([[0.3, 0.1], [0.1, 0.2]])])
def test_moment_matching_matches_monte_carlo(planted_gp, sigma):
    gp, _ = planted_gp
    mu = np.array([0.3, -0.4])
    mm, vm = gp.predict_uncertain(mu, sigma)
    X = np.random.default_rng(2).multivariate_normal(mu, sigma, 200_000)
    ms, vs = gp.predict(X)
    assert mm == pytest.approx(ms.mean(), rel=0.02)
    # law of total variance: E[var] + var[mean]
    assert vm == pytest.approx(vs.mean() + ms.var(), rel=0.02)
    # and the input noise matters: the deterministic mean differs by more than the tolerance
    assert abs(gp.predict(mu)[0][0] - mm) > 0.02 * abs(mm)


def _signal(t):
    return np.array([np.sin(0.6 * t) + 0.5 * np.sin(2 * t), np.cos(0.4 * t), 0.0 * t])


def _fill(mix, n, dt, seed=3, noise=0.05):
    rng = np.random.default_rng(seed)
    for k in range(n):
        mix.add(k * dt, _signal(k * dt) + noise * rng.standard_normal(3))


@pytest.mark.parametrize("kernel", [KernelKind.SE, KernelKind.PSEUDO_PERIODIC])
def test_incremental_window_equals_full_refactorization(kernel):
    dt = 0.05
    cfg = MixtureConfig(long_s=4.0, window=40, refresh_every=0, kernel=kernel, fit_samples=80)
    mix = DisturbanceMixture(cfg, n_axes=3, dt=dt)
    # sub-GP1's data, the fit's default 10 s off the loop (samples that enter neither sub-GP),
    # a full window, then 27 slides
    _fill(mix, 81 + 200 + 40 + 27, dt)
    assert mix.ready and mix.fallback_count == 0
    mean, var = mix.predict()
    a = mix.features()
    t_next = mix._t_last + dt
    for i in range(3):
        A, y, T, jit = mix.merged_data(i)
        assert A.shape[0] == mix._t1.size + 40
        assert np.all(jit == 0)
        full = GaussianProcess(mix.hypers[i], A, y, t=T)
        mf, vf = full.predict(a[i], t_next)
        assert mean[i] == pytest.approx(mf[0], abs=1e-8)
        assert var[i] == pytest.approx(vf[0], abs=1e-8)
    # the window slid: sub-GP1 keeps its first data, the window its newest
    assert np.max(mix._t2) == pytest.approx(mix._t_last)
    assert np.min(mix._t2) == pytest.approx(mix._t_last - 39 * dt)
    assert np.min(mix._t2) > mix._t1[-1] + 20 * dt  # the oldest window samples were dropped


def test_mixture_horizon_prediction_tracks_signal():
    dt = 0.05
    # sub-GP1's 8 s, its fit 1 s later (ready at 9.3 s), then the window: it holds 12-15 s
    cfg = MixtureConfig(long_s=8.0, window=60, fit_latency_s=1.0)
    mix = DisturbanceMixture(cfg, n_axes=3, dt=dt)
    _fill(mix, 300, dt, noise=0.02)
    mean_mm, var = mix.predict_horizon(6)
    mean_naive, _ = mix.predict_horizon(6, moment_matching=False)
    t_last = 299 * dt
    truth = np.array([_signal(t_last + k * dt) for k in range(1, 7)])
    assert np.max(np.abs(mean_mm[:, :2] - truth[:, :2])) < 0.1
    assert np.max(np.abs(mean_naive[:, :2] - truth[:, :2])) < 0.1
    assert np.all(var >= 0) and np.all(np.isfinite(var))
    # step 1 is the deterministic prediction of both variants
    np.testing.assert_allclose(mean_mm[0], mean_naive[0], atol=1e-12)
    np.testing.assert_allclose(mean_mm[0], mix.predict()[0], atol=1e-12)


def test_the_fit_runs_off_the_loop_and_arrives_fit_latency_s_later():
    dt = 0.05
    cfg = MixtureConfig(long_s=2.0, window=20, fit_samples=40, fit_latency_s=1.0)
    mix = DisturbanceMixture(cfg, n_axes=3, dt=dt)
    rng = np.random.default_rng(3)
    ready_at = None
    for k in range(120):
        t = k * dt
        mix.add(t, _signal(t) + 0.05 * rng.standard_normal(3))
        if mix.fit_started_s is not None and ready_at is None:
            assert mix._fit is not None or mix.ready  # the fit started in the background
        if mix.ready and ready_at is None:
            ready_at = t
    t_c = mix.fit_started_s
    assert t_c == pytest.approx(6 * dt + 2.0)  # long_s after the first full input (5 lags)
    assert ready_at == pytest.approx(t_c + 1.0) and mix.fit_arrived_s == pytest.approx(ready_at)
    # the same data and fit whatever the machine: a second mixture is bitwise the same
    twin = DisturbanceMixture(cfg, n_axes=3, dt=dt)
    rng = np.random.default_rng(3)
    for k in range(120):
        twin.add(k * dt, _signal(k * dt) + 0.05 * rng.standard_normal(3))
    assert twin.hypers == mix.hypers
    np.testing.assert_array_equal(twin.predict_horizon(5)[0], mix.predict_horizon(5)[0])
    # the runner's REALTIME: the latency is the fit's measured wall time (here far below 1 s)
    quick = DisturbanceMixture(cfg, n_axes=3, dt=dt)
    quick.fit_realtime = True
    for k in range(47):
        quick.add(k * dt, _signal(k * dt))
    assert quick.fit_started_s == pytest.approx(t_c) and not quick.ready
    _, ended, _, _ = quick._fit.future.result()
    took = ended - quick._fit.started
    k = 47
    while not quick.ready:
        quick.add(k * dt, _signal(k * dt))
        k += 1
    assert quick.fit_arrived_s == pytest.approx(t_c + math.ceil(took / dt - 1e-9) * dt)
    # a reset waits for a running fit and forgets it
    quick.reset()
    assert quick._fit is None and not quick.ready and quick.fit_started_s is None


def test_not_ready_predicts_nominal_zero():
    mix = DisturbanceMixture(MixtureConfig(long_s=5.0), dt=0.02)
    _fill(mix, 50, 0.02)
    assert not mix.ready
    m, v = mix.predict_horizon(5)
    assert np.all(m == 0) and np.all(v == 0)


def test_jitter_ladder_and_fallback_on_duplicated_data():
    rng = np.random.default_rng(4)
    A = np.repeat(rng.uniform(-1, 1, (30, 10)), 4, axis=0)  # every point four times
    y = np.repeat(rng.standard_normal(30), 4)
    hyper = Hyperparameters(lengthscales=(1.0,) * 10, signal_var=1.0, noise_var=0.0)
    # the default ladder rescues it with jitter
    gp = GaussianProcess(hyper, A, y)
    assert gp.jitter > 0
    with pytest.raises(GpNumericalError):
        GaussianProcess(hyper, A, y, jitter=(0.0,))
    # in the mixture the exhausted ladder falls back to the nominal model, warns and counts
    mix = DisturbanceMixture(MixtureConfig(jitter=(0.0,)), n_axes=3, dt=0.02)
    T = np.arange(A.shape[0]) * 0.02
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        mix.set_long_term([hyper] * 3, np.stack([A] * 3), np.stack([y] * 3), T)
        for k in range(20):
            mix.add(T[-1] + k * 0.02, np.full(3, np.nan))  # skipped: never reaches a matrix
            mix.add(T[-1] + k * 0.02, np.ones(3))
    assert mix.fallback_count == 3
    assert sum(issubclass(r.category, GpNumericalWarning) for r in rec) == 3
    assert not np.any(mix.healthy)
    m, v = mix.predict_horizon(10)
    assert np.all(m == 0) and np.all(v == 0)


def test_config_validation():
    with pytest.raises(ConfigError, match="window"):
        MixtureConfig(window=0)
    with pytest.raises(ConfigError, match="lengthscales"):
        Hyperparameters(lengthscales=(1.0, -1.0), signal_var=1.0, noise_var=0.1)


def test_the_background_job_builds_the_same_sub_gp1_as_set_long_term():
    """The fit's thread also factorizes sub-GP1 (so that the control step that takes the result
    only swaps arrays): the adopted mixture predicts exactly what set_long_term builds."""
    from aerolearn.learning.gp import MixtureConfig
    from aerolearn.learning.mixture import DisturbanceMixture

    rng = np.random.default_rng(4)
    cfg = MixtureConfig(long_s=2.0, window=20, fit_latency_s=0.0, fit_samples=60)
    bg = DisturbanceMixture(cfg, n_axes=3, dt=0.02)
    ts = np.arange(0.0, 3.0, 0.02)
    for t in ts:  # up to the fit's arrival: sub-GP1 only, the window still empty
        bg.add(t, np.array([np.sin(t), np.cos(2 * t), 0.3]) + 0.01 * rng.standard_normal(3))
        if bg.ready:
            break
    assert bg.ready and bg.fit_arrived_s is not None
    ref = DisturbanceMixture(cfg, n_axes=3, dt=0.02)
    ref.set_long_term(bg.hypers, bg._A1, bg._y1, bg._t1)
    # the thread's BLAS runs single-threaded: the same factors to rounding
    for name in ("_L11inv", "_beta1_0"):
        np.testing.assert_allclose(getattr(bg, name), getattr(ref, name), rtol=1e-12, atol=1e-12)
    a = bg.features()
    t = bg.fit_arrived_s
    np.testing.assert_allclose(bg.predict(a, t)[0], ref.predict(a, t)[0], rtol=1e-10)


def test_the_off_loop_job_runs_in_another_process_where_the_platform_forks():
    """In a thread, the fit's Python work held the control loop's GIL: GP-NMPC steps during the
    fit took up to 65 ms on a quiet 2-core machine. A forked child holds its own."""
    import multiprocessing as mp
    import os

    from aerolearn.learning.mixture import _fit_executor

    pool = _fit_executor()
    try:
        pid = pool.submit(os.getpid).result(timeout=60)
    finally:
        pool.shutdown()
    if "fork" in mp.get_all_start_methods():
        assert pid != os.getpid()
    else:
        assert pid == os.getpid()


def test_a_mixture_loads_scikit_learn_before_its_fit_child_is_forked():
    # the forked fit child must not import scikit-learn itself (a child importing it, forked from
    # a process with torch's and Ray's threads, crashed); a fresh interpreter shows the mixture
    # loads it at construction, and that importing the module alone does not
    code = (
        "import sys\n"
        "from aerolearn.learning.mixture import DisturbanceMixture\n"
        "assert 'sklearn.gaussian_process' not in sys.modules\n"
        "DisturbanceMixture()\n"
        "assert 'sklearn.gaussian_process' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
