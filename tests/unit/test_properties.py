"""Property tests (hypothesis): public constructors raise only documented errors, and controllers
always return finite commands inside their bounds, whatever the measurement."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aerolearn.config import from_mapping
from aerolearn.control.flc_aerial import AerialFlc, AerialFlcConfig
from aerolearn.control.nmpc import PositionNmpcConfig
from aerolearn.control.pid import PidConfig, PidController
from aerolearn.errors import AerolearnError
from aerolearn.experiments.pid.circle import PidCircleConfig
from aerolearn.models import load_vehicle
from aerolearn.models.params import GRAVITY
from aerolearn.references import Circle, Hover
from aerolearn.sim.disturbances import PayloadDrop
from aerolearn.sim.sensors import SensorConfig
from aerolearn.sim.settings import RunnerConfig

FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
TRI = load_vehicle("tricopter-3dp")

anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7),
)
wild_float = st.floats(allow_nan=True, allow_infinity=True)


def _only_documented(build):
    """Call ``build``; any exception must be one of aerolearn.errors."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return build()
    except AerolearnError:
        return None


@FAST
@given(
    st.dictionaries(
        st.sampled_from([f.name for f in dataclasses.fields(PositionNmpcConfig)]),
        anything,
        max_size=4,
    )
)
def test_nmpc_config_from_anything_raises_only_config_errors(data):
    for build in (
        lambda: from_mapping(PositionNmpcConfig, data),
        lambda: PositionNmpcConfig(**data),
    ):
        cfg = _only_documented(build)
        if cfg is None:
            continue  # what was accepted holds what it says
        assert isinstance(cfg.N, int) and cfg.N >= 1
        assert math.isfinite(cfg.Ts) and cfg.Ts > 0
        assert all(math.isfinite(w) and w >= 0 for w in (*cfg.W_x, *cfg.W_u, *cfg.W_N))


@FAST
@given(
    st.dictionaries(
        st.sampled_from([f.name for f in dataclasses.fields(PidConfig)]), anything, max_size=4
    )
)
def test_pid_config_from_anything_raises_only_config_errors(data):
    for build in (lambda: from_mapping(PidConfig, data), lambda: PidConfig(**data)):
        cfg = _only_documented(build)
        if cfg is None:
            continue
        lo, hi = cfg.bounds()
        assert all(math.isfinite(v) for v in (*lo[:2], *hi[:2], lo[3], hi[3]))


@FAST
@given(
    st.dictionaries(
        st.sampled_from(["speed", "radius", "z", "laps", "controllers", "flight", "nope"]),
        anything,
        max_size=3,
    )
)
def test_experiment_config_from_anything_raises_only_config_errors(data):
    _only_documented(lambda: from_mapping(PidCircleConfig, data))


@FAST
@given(
    field=st.sampled_from(
        ["mass", "KF", "Ktau", "omega_max", "mu_max", "Ixx", "Ixz", "l3", "rotor_time_constant"]
    ),
    value=wild_float,
)
def test_vehicle_params_reject_with_documented_errors(field, value):
    v = _only_documented(lambda: dataclasses.replace(TRI, **{field: value}))
    if v is not None:
        assert 0 <= v.mu_max < math.pi / 2 and v.mass > 0 and math.isfinite(v.mass)


@FAST
@given(
    times=st.lists(wild_float, max_size=4),
    drops=st.lists(wild_float, max_size=4),
    rate=wild_float,
    noise=st.lists(wild_float, min_size=12, max_size=12),
)
def test_disturbance_runner_and_sensor_configs(times, drops, rate, noise):
    p = _only_documented(lambda: PayloadDrop(times=tuple(times), drops=tuple(drops)))
    if p is not None:
        assert all(math.isfinite(d) and d > 0 for d in p.drops)
        _only_documented(lambda: p.check_vehicle(TRI))
    _only_documented(lambda: RunnerConfig(disturbance_rate_hz=rate))
    _only_documented(lambda: SensorConfig(noise_std=tuple(noise)))


# ------------------------------------------------------------------------- controller step calls
component = st.one_of(
    st.floats(-8, 8, allow_nan=False, allow_infinity=False),
    st.sampled_from([math.nan, math.inf, -math.inf]),
)
measurement = st.lists(component, min_size=12, max_size=12).map(np.array)
references = st.one_of(
    st.builds(
        lambda x, y, z: Hover(point=(x, y, z), duration=5.0),
        st.floats(-5, 5),
        st.floats(-5, 5),
        st.floats(0, 5),
    ),
    st.builds(
        lambda r, v: Circle(radius=r, speed=v, z=1.0), st.floats(0.1, 5.0), st.floats(0.1, 10.0)
    ),
)


def _in_bounds(cmd, lo, hi, tol=1e-9):
    cmd, lo, hi = (np.asarray(a, dtype=float) for a in (cmd, lo, hi))
    return bool(np.all(cmd >= lo - tol) and np.all(cmd <= hi + tol))


@FAST
@given(st.lists(st.tuples(st.floats(0, 10), measurement), min_size=1, max_size=5), references)
def test_pid_commands_are_finite_and_bounded(steps, ref):
    pid = PidController(PidConfig(mass=TRI.mass))
    lo, hi = pid.cfg.bounds()
    for t, x in sorted(steps, key=lambda s: s[0]):
        cmd = pid.step(t, x, ref, None).command
        assert np.all(np.isfinite(cmd)) and _in_bounds(cmd, lo, hi)


@FAST
@given(st.lists(st.tuples(st.floats(0, 10), measurement), min_size=1, max_size=5), references)
def test_sl_flc_commands_are_finite_and_bounded(steps, ref):
    cfg = AerialFlcConfig()
    flc = AerialFlc(cfg)
    flc.reset()
    tilt = math.radians(cfg.max_tilt_deg)
    mg = cfg.mass * GRAVITY
    lo = [-tilt, -tilt, -math.inf, cfg.thrust_bounds_g[0] * mg]
    hi = [tilt, tilt, math.inf, cfg.thrust_bounds_g[1] * mg]
    for t, x in sorted(steps, key=lambda s: s[0]):
        cmd = flc.step(t, x, ref, None).command
        assert np.all(np.isfinite(cmd)) and _in_bounds(cmd, lo, hi)


@pytest.fixture(scope="module")
def nmpc():
    from aerolearn.control.nmpc import PositionNmpc

    return PositionNmpc(PositionNmpcConfig())


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(st.lists(st.tuples(st.floats(0, 10), measurement), min_size=1, max_size=3), references)
def test_nmpc_commands_are_finite_and_bounded(nmpc, steps, ref):
    nmpc.reset()
    lo, hi = nmpc.lbu.copy(), nmpc.ubu.copy()
    for t, x in sorted(steps, key=lambda s: s[0]):
        cmd = nmpc.step(t, x, ref, None).command
        assert np.all(np.isfinite(cmd)) and _in_bounds(cmd, lo, hi)
