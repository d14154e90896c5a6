"""One moving-horizon lifecycle for both NMHEs (#24.3): a non-finite sample is skipped and the
window is kept (SPEC §9), a long gap resets through the age limit, a reset restarts the prior."""

from __future__ import annotations

import numpy as np
import pytest
from test_cascade_nmhe import TALON, _inputs
from test_cascade_nmhe_gating import _fly

from aerolearn.estimation.cascade_nmhe import CascadeNmhe
from aerolearn.estimation.nmhe import Nmhe
from aerolearn.estimation.window import MovingHorizonEstimator
from aerolearn.models import GRAVITY


def _hover_sample(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A level hover at 1 m with a little velocity excitation (point-mass NMHE input)."""
    meas = np.zeros(12)
    meas[2] = 1.0
    meas[3] = 0.01 * np.sin(0.3 * k)
    return meas, np.r_[0.0, 0.0, 0.0, 1.85 * GRAVITY]


def _point_mass(est: Nmhe, ks: range) -> list:
    return [est.update(k / est.rate_hz, *_hover_sample(k)) for k in ks]


def _cascade_steps(est: CascadeNmhe, steps: int) -> list:
    return _fly(est, steps)


@pytest.fixture(params=["point-mass", "cascade"])
def filled(request):
    """An estimator whose window is full (``M`` samples in), and a function giving the next
    good sample's ``(t, meas, cmd)``."""
    if request.param == "point-mass":
        est: MovingHorizonEstimator = Nmhe()
        outs = _point_mass(est, range(est.M + 2))

        def nxt(k: int):
            return (k / est.rate_hz, *_hover_sample(k))

        start = est.M + 2
    else:
        est = CascadeNmhe(vehicle=TALON)
        outs = _cascade_steps(est, est.M + 2)
        last = est._z[-1]

        def nxt(k: int):
            return (0.01 * k, last, _inputs(k))

        start = est.M + 2
    assert outs[-1].info["ready"] == 1.0 and outs[-1].info["trusted"] == 1.0
    return est, nxt, start


def test_both_nmhes_share_the_lifecycle():
    assert issubclass(Nmhe, MovingHorizonEstimator)
    assert issubclass(CascadeNmhe, MovingHorizonEstimator)
    # one update and one reset path, not two copies
    for method in ("update", "reset", "_restart", "_output"):
        assert getattr(Nmhe, method) is getattr(CascadeNmhe, method)
        assert getattr(Nmhe, method) is getattr(MovingHorizonEstimator, method)


def test_a_non_finite_sample_is_skipped_and_the_window_kept(filled):
    est, nxt, k = filled
    t, meas, cmd = nxt(k)
    before = est.estimate.copy()
    bad = est.update(t, np.full(12, np.nan), cmd)
    assert bad.info["skipped"] == 1.0
    # the window is kept: still full and trusted, the estimate held
    assert len(est._z) == est.M
    assert bad.info["ready"] == 1.0 and bad.info["trusted"] == 1.0
    assert np.array_equal(bad.params, np.clip(before, est.lbp, est.ubp))
    # the next good sample is solved at once (the old cascade emptied its window here and was
    # untrusted for M samples)
    t, meas, cmd = nxt(k + 1)
    out = est.update(t, meas, cmd)
    assert out.info["skipped"] == 0.0 and out.info["ready"] == 1.0 and out.info["reset"] == 0.0


def test_a_bad_command_is_skipped_like_a_bad_measurement(filled):
    est, nxt, k = filled
    t, meas, _ = nxt(k)
    bad = est.update(t, meas, np.full(4, np.inf))
    assert bad.info["skipped"] == 1.0 and bad.info["ready"] == 1.0 and len(est._z) == est.M


def test_a_long_gap_of_lost_samples_resets_through_the_age_limit(filled):
    est, nxt, k = filled
    gap = est._gate.max_age_s
    for j in range(3):
        t, _, cmd = nxt(k + j)
        est.update(t, np.full(12, np.nan), cmd)
    t, meas, cmd = nxt(k)
    out = est.update(t + gap + 0.01, meas, cmd)
    assert out.info["reset"] == 1.0 and out.info["ready"] == 0.0 and out.info["trusted"] == 0.0
    assert len(est._z) == 1
    assert np.array_equal(est.estimate, est.prior_p)


def test_reset_restarts_from_the_prior(filled):
    est, _, _ = filled
    est.reset()
    assert len(est._z) == 0 and np.array_equal(est.estimate, est.prior_p)
    assert est._gate.resets == 0 and est._gate.t_last is None


def test_the_base_cannot_be_flown_without_its_hooks():
    with pytest.raises(TypeError, match="abstract"):
        MovingHorizonEstimator()  # type: ignore[abstract]
