"""Process noise restricted to chosen augmented states in the NMHE builder."""

import numpy as np
import pytest

from aerolearn.errors import ConfigError
from aerolearn.estimation.nmhe import velocity_ode
from aerolearn.ocp import Backend, build_solver, mhe_ocp


def _desc(noise_idx=None, k=4):
    return mhe_ocp(
        "mhe_noise_test",
        velocity_ode(),
        10,
        0.05,
        (0,),
        np.ones(7),
        np.ones(k),
        np.ones(4),
        (np.array([0.5]), np.array([3.0])),
        np.array([1.4, 0, 0, 0]),
        noise_idx=noise_idx,
    )


def test_noise_on_selected_states_only():
    full, part = _desc(), _desc(noise_idx=(3,), k=1)
    assert full.nu == 4 + 4 and part.nu == 4 + 1
    # with noise on the mass only, the velocities follow the model exactly: an IPOPT fit of data
    # generated with m = 1.6 recovers it
    solver = build_solver(part, Backend.IPOPT)
    f = velocity_ode()
    u = np.array([0.0, 0.0, 0.0, 1.6 * 9.81 + 2.0])
    v, Z = np.zeros(3), []
    for _ in range(10):
        Z.append(np.concatenate([v, u]))
        v = v + 0.05 * np.asarray(f(v, u, [1.6, 0, 0, 0])).ravel()
    Z = np.array(Z)
    yref = np.column_stack([Z[:9], np.zeros((9, 1))])
    solver.set_reference(yref, Z[9, :3], np.concatenate([yref[0], np.zeros(3), [1.4]]))
    info = solver.solve(None)
    assert info.ok
    X, _ = solver.solution
    assert X[-1, 3] == pytest.approx(1.6, rel=2e-2)


def test_bad_noise_indices_are_named():
    with pytest.raises(ConfigError, match="noise_idx"):
        _desc(noise_idx=(7,), k=1)
    with pytest.raises(ConfigError, match="noise_idx"):
        _desc(noise_idx=(), k=1)
