"""The Gymnasium environments: API conformance, the action convention's physics, seeding, the
scenario forms, exit statuses, and agreement with the runner (an episode flown with the PID's
commands is the PID's ``simulate`` flight, bitwise)."""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import aerolearn.envs  # noqa: E402
from aerolearn.control.pid import PidController  # noqa: E402
from aerolearn.envs import (  # noqa: E402
    DEFAULT_VEHICLE,
    ENV_IDS,
    OBSERVATION_NAMES,
    OBSERVATION_SCALES,
    FlightEnv,
    RewardConfig,
    default_steps,
    with_vehicle,
)
from aerolearn.errors import ConfigError  # noqa: E402
from aerolearn.models import GRAVITY, hover_trim, load_vehicle  # noqa: E402
from aerolearn.scenarios import load_shipped  # noqa: E402
from aerolearn.sim.outcome import max_total_thrust  # noqa: E402
from aerolearn.sim.runner import simulate  # noqa: E402


def _check(env):
    """Gymnasium's and Stable-Baselines3's checkers pass and warn about nothing."""
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_checker.check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_check_env_passes_for_every_registered_env(env_id):
    env = gym.make(env_id, duration=1.0)
    _check(env)
    assert env.observation_space.shape == (len(OBSERVATION_NAMES),)
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    assert np.all(np.isfinite(env.observation_space.low))
    # the spec bounds the episode: the default duration's steps at 50 Hz
    default = gym.make(env_id).unwrapped
    assert env.spec.max_episode_steps == default.n_steps == default_steps(env_id)
    assert default.n_steps == pytest.approx(default.duration * 50.0, abs=1.0)


def test_every_environment_flies_one_quadrotor_unless_told_otherwise():
    names = {gym.make(i, duration=1.0).unwrapped.vehicle.name for i in ENV_IDS}
    assert names == {DEFAULT_VEHICLE} and load_vehicle(DEFAULT_VEHICLE).n_rotors == 4
    own = gym.make("aerolearn/Track-v0", vehicle=None, duration=1.0).unwrapped
    assert own.vehicle.name == "tricopter-3dp"  # the circle scenario's own vehicle
    m100 = gym.make("aerolearn/Hover-v0", vehicle="quad-m100", duration=1.0).unwrapped
    assert m100.vehicle.name == "quad-m100" and m100.scenario.flight.vehicle == "quad-m100"


def test_check_env_passes_with_the_rgb_array_render_mode():
    env = gym.make("aerolearn/Hover-v0", duration=1.0, render_mode="rgb_array")
    _check(env)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn


def test_the_module_id_form_imports_the_registration():
    env = gym.make("aerolearn.envs:aerolearn/Hover-v0", duration=0.5)
    assert isinstance(env.unwrapped, FlightEnv)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_a_vector_of_envs_steps_each_with_its_seed(mode):
    # "async": one process per copy, so that a user trains on both cores
    envs = gym.make_vec("aerolearn/Hover-v0", num_envs=2, vectorization_mode=mode, duration=1.0)
    hover = np.zeros((2, 4), dtype=np.float32)  # the normalized action of the hover trim
    obs, _ = envs.reset(seed=[4, 4])
    np.testing.assert_array_equal(obs[0], obs[1])
    obs, *_ = envs.step(hover)
    np.testing.assert_array_equal(obs[0], obs[1])
    obs, _ = envs.reset(seed=[4, 5])
    assert not np.array_equal(obs[0], obs[1])  # another start and sensor noise
    envs.close()


def test_aerolearn_imports_without_gymnasium():
    # a Python in which gymnasium cannot be imported: aerolearn works, aerolearn.envs says why not
    code = """
import sys
class NoGym:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "gymnasium":
            raise ModuleNotFoundError("No module named 'gymnasium'")
sys.meta_path.insert(0, NoGym())
import aerolearn, aerolearn.cli, aerolearn.sim.runner, aerolearn.scenarios
try:
    import aerolearn.envs
except ImportError as exc:
    assert "aerolearn[rl]" in str(exc), exc
else:
    raise AssertionError("aerolearn.envs imported without gymnasium")
"""
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_normalized_action_is_centred_on_the_trim_and_scaled_by_the_authority():
    tri = gym.make("aerolearn/Track-v0", vehicle="tricopter-3dp", duration=1.0).unwrapped
    quad = gym.make("aerolearn/Track-v0", duration=1.0, max_tilt_deg=20.0).unwrapped
    for env in (tri, quad):
        v, tr = env.vehicle, hover_trim(env.vehicle)
        env.reset(seed=0)
        np.testing.assert_allclose(
            env.command_of(np.zeros(4)), [tr.phi, tr.theta, 0, v.hover_thrust]
        )
        df = min(v.hover_thrust, v.max_thrust - v.hover_thrust)  # thrust both ways about hover
        hi = env.command_of(np.ones(4))
        lo = env.command_of(-np.ones(4))
        assert hi[3] == pytest.approx(v.hover_thrust + df) and lo[3] == pytest.approx(
            v.hover_thrust - df
        )
        np.testing.assert_allclose(env.command_of(2 * np.ones(4)), hi)  # clipped to the box
        a = np.array([0.3, -0.2, 0.1, -0.4], dtype=np.float32)
        np.testing.assert_allclose(env.action_of(env.command_of(a)), a, atol=1e-6)
    assert tri.trim[0] == pytest.approx(hover_trim(tri.vehicle).phi) and tri.trim[0] < -0.05  # rad
    assert quad.command_of([1, 0, 0, 0])[0] == pytest.approx(math.radians(20.0))
    assert quad.vehicle.max_thrust > 2 * quad.vehicle.hover_thrust  # so dF = m g: [0, 2 m g]


def test_the_physical_spaces_are_the_commands():
    env = gym.make("aerolearn/Wind-v0", spaces="physical", vehicle="quad-m100", duration=1.0)
    u = env.unwrapped
    assert env.action_space.dtype == np.float64
    assert env.action_space.high[3] == pytest.approx(max_total_thrust(load_vehicle("quad-m100")))
    assert env.action_space.low[3] == 0.0 and env.action_space.high[0] == pytest.approx(
        math.radians(35.0)
    )
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs[-1] == pytest.approx(1.0)  # s left
    np.testing.assert_array_equal(u.command_of([0.1, 0.0, 0.0, 5.0]), [0.1, 0.0, 0.0, 5.0])
    with pytest.raises(ConfigError, match="spaces: 'raw' is not one of"):
        FlightEnv(spaces="raw")


def test_the_observation_is_of_order_one_and_counts_the_time_down():
    # ideal: the zero action is the trim that holds the height for the whole episode
    env = gym.make("aerolearn/Hover-v0", duration=2.0, profile="ideal").unwrapped
    raw = gym.make("aerolearn/Hover-v0", duration=2.0, spaces="physical", profile="ideal").unwrapped
    o, _ = env.reset(seed=3)
    r, _ = raw.reset(seed=3)
    np.testing.assert_allclose(o, np.asarray(r / np.r_[OBSERVATION_SCALES[:-1], 2.0]), rtol=1e-6)
    assert o[-1] == pytest.approx(1.0) and np.max(np.abs(o)) < 1.5
    for k in range(1, 101):
        o, *_ = env.step(np.zeros(4, dtype=np.float32))
        r, *_ = raw.step(env.command_of(np.zeros(4)))
        assert o[-1] == pytest.approx(1.0 - k / 100, abs=1e-6)  # fraction of the episode left
        assert r[-1] == pytest.approx(2.0 - k * 0.02, abs=1e-9)  # s left
    assert o[-1] == pytest.approx(0.0, abs=1e-6)


# ---------------------------------------------------------------------------- physics
def _fly(env, action, steps, seed=0):
    env.reset(seed=seed)
    info = {}
    for _ in range(steps):
        _, _, term, trunc, info = env.step(action)
        assert not (term or trunc)
    return info["state"]


def test_hover_thrust_holds_altitude_and_tilts_accelerate_the_documented_way():
    # hover at 1 m, the default quadrotor, on the ideal plant (on flight m g sinks: the K_F error)
    env = FlightEnv(duration=2.0, spaces="physical", profile="ideal")
    v, tr = env.vehicle, hover_trim(env.vehicle)
    n = 50  # 1 s at 50 Hz
    trim = np.array([tr.phi, tr.theta, 0.0, v.hover_thrust])
    x_trim = _fly(env, trim, n)
    assert abs(x_trim[2] - 1.0) < 0.05  # F_z = m g (at the trim attitude) holds the height
    up = _fly(env, trim * [1, 1, 1, 1.2], n)
    down = _fly(env, trim * [1, 1, 1, 0.9], n)
    assert up[2] > x_trim[2] + 0.5 and down[2] < x_trim[2] - 0.25  # +0.2 g, -0.1 g for 1 s
    tilt = 0.1  # rad
    roll = _fly(env, trim + np.array([tilt, 0, 0, 0]), n)
    pitch = _fly(env, trim + np.array([0, tilt, 0, 0]), n)
    # phi > 0 (right-handed about body x, forward) tilts the thrust toward -y; theta > 0 toward +x
    g_t2 = 0.5 * GRAVITY * math.tan(tilt) * 1.0**2  # 0.49 m in 1 s without the attitude lag
    assert roll[1] - x_trim[1] < -0.3 * g_t2 and abs(roll[0] - x_trim[0]) < 0.05
    assert pitch[0] - x_trim[0] > 0.3 * g_t2 and abs(pitch[1] - x_trim[1]) < 0.05
    yawed = _fly(env, trim + np.array([0, 0, 0.5, 0]), n)
    assert yawed[8] == pytest.approx(0.5, abs=0.1)  # psi command is a heading, rad


def _pid_episode(env, seed):
    pid = PidController(vehicle=env.vehicle)
    pid.reset()
    obs, info = env.reset(seed=seed)
    rewards, errors = [], []
    while True:
        cmd = pid.step(info["t"], info["measurement"], env.scenario.reference, None).command
        obs, r, term, trunc, info = env.step(env.action_of(cmd))
        rewards.append(r)
        ref = env.scenario.reference.evaluate(info["t"]).pos[0]
        errors.append(np.linalg.norm(info["state"][0:3] - ref))
        if term or trunc:
            return obs, rewards, errors, term, trunc, info


def test_pid_hover_returns_to_the_setpoint_from_the_random_start():
    env = gym.make("aerolearn/Hover-v0", duration=3.0).unwrapped
    obs, rewards, errors, term, trunc, info = _pid_episode(env, 2)
    assert trunc and not term and info["exit_status"] == "ok"
    assert len(rewards) == 150  # 3 s at 50 Hz
    assert 0.01 < errors[0] < 0.25  # m: Hover-v0 starts within 0.2 m (plus 0.02 s of motion)
    assert max(errors) < 0.3 and errors[-1] < 0.1  # m
    assert abs(np.linalg.norm(obs[12:15]) - errors[-1]) < 0.02  # the observed error (m) agrees
    assert 0.8 < np.mean(rewards) <= 1.0  # exp(-small errors)


def test_an_episode_flown_with_pid_commands_is_the_runners_pid_flight():
    env = gym.make("aerolearn/Track-v0", duration=3.0, spaces="physical").unwrapped
    pid = PidController(vehicle=env.vehicle)
    pid.reset()
    obs, info = env.reset(seed=5)
    while True:
        cmd = pid.step(info["t"], obs[0:12], env.scenario.reference, None).command
        obs, _, term, trunc, info = env.step(cmd)
        if term or trunc:
            break
    got = env.flight_log()
    sc = env.scenario
    ref = simulate(
        env.vehicle,
        PidController(vehicle=env.vehicle),
        sc.reference,
        3.0,
        x0=sc.initial_state(),
        disturbances=(*sc.disturbances, *env.world.disturbances),
        config=sc.flight.runner_config(env.vehicle),
        seed=5,
        compute_latency_s=env.action_latency_s,
    )
    assert env.world.profile.value == "flight" and env.world.disturbances
    assert env.action_latency_s > 0  # the agent's actions apply after its computation time
    np.testing.assert_array_equal(got.state, ref.state)
    np.testing.assert_array_equal(got.meas, ref.meas)
    np.testing.assert_array_equal(got.command[:-1], ref.command[:-1])
    assert got.meta["tracking"] == ref.meta["tracking"]
    assert info["exit_status"] == ref.meta["exit_status"] == "ok"


# ---------------------------------------------------------------------------- exits
def _run(env, action, seed=0, steps=10_000):
    env.reset(seed=seed)
    total, info, n = 0.0, {}, 0
    for n in range(1, steps + 1):
        _, r, term, trunc, info = env.step(action)
        total += r
        if term or trunc:
            return total, term, trunc, info, n
    return total, False, False, info, n


def test_no_thrust_ends_on_the_ground_with_the_penalty():
    env = FlightEnv(duration=3.0)
    total, term, trunc, info, n = _run(env, [0.0, 0.0, 0.0, -1.0])
    assert term and not trunc and info["exit_status"] == "ground"
    assert 0.3 < info["t"] < 0.5  # a free fall from 1 m to 0.1 m takes 0.43 s
    assert env.flight_log().meta["exit_status"] == "ground"  # the log says how it ended
    assert total < -env.n_steps + n  # the penalty outweighs every step before it
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step([0.0, 0.0, 0.0, 0.0])


def test_landing_slowly_or_flying_away_never_pays():
    env = FlightEnv(duration=10.0, profile="ideal")  # hover at 1 m; zero action is the trim
    hover, *_ = _run(env, np.zeros(4))
    sink, term, _, info, _ = _run(env, [0.0, 0.0, 0.0, -0.05])  # 5 % below hover: a soft landing
    assert term and info["exit_status"] == "ground"
    assert abs(info["state"][5]) < 2.5  # m/s: slow, no crash, yet the episode ends
    climb, term_c, _, info_c, _ = _run(env, [0.0, 0.0, 0.0, 0.1])  # climbs away
    assert term_c and info_c["exit_status"] == "out-of-bounds"
    drift, term_d, _, info_d, _ = _run(env, [0.05, 0.0, 0.0, 0.0])  # tilts and drifts away
    assert term_d and info_d["exit_status"] == "out-of-bounds"
    assert hover > 0.9 * env.n_steps  # the trim from rest at the point: reward ~1 a step
    for r in (sink, climb, drift):
        assert r < 0 < hover  # below any surviving episode (which earns >= 0)


def test_truncated_at_the_scenario_duration():
    env = gym.make("aerolearn/Hover-v0", duration=0.5, control_rate_hz=20.0, start=None).unwrapped
    assert env.dt == pytest.approx(0.05) and env.n_steps == 10
    env.reset(seed=0)
    flags = [env.step(np.zeros(4))[2:4] for _ in range(10)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_the_random_start_is_drawn_from_the_seed_and_bounded():
    env = gym.make("aerolearn/Hover-v0", duration=1.0).unwrapped
    starts = []
    for s in range(20):
        env.reset(seed=s)
        x = env._flight.z[0:12].copy()
        starts.append(x)
        assert np.linalg.norm(x[0:3] - [0, 0, 1]) <= 0.2 + 1e-12
        v = np.linalg.norm(x[3:6])
        assert v <= 0.2 + 1e-12 and max(abs(x[6]), abs(x[7])) <= math.radians(5.0)
    env.reset(seed=3)
    np.testing.assert_array_equal(env._flight.z[0:12], starts[3])
    assert len({tuple(np.round(x, 9)) for x in starts}) == 20
    fixed = gym.make("aerolearn/Hover-v0", duration=1.0, start=None).unwrapped
    fixed.reset(seed=3)
    np.testing.assert_array_equal(fixed._flight.z[0:3], [0, 0, 1])


# ---------------------------------------------------------------------------- seeding
def _episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out_obs, out_r, states = [obs], [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out_obs.append(obs)
        out_r.append(r)
        states.append(info["state"])
        if term or trunc:
            break
    return np.array(out_obs), np.array(out_r), np.array(states)


@pytest.mark.parametrize(
    "env_id, start",
    [("aerolearn/Hover-v0", None), ("aerolearn/Hover-v0", "random"), ("aerolearn/Wind-v0", None)],
)
def test_the_same_seed_gives_the_same_episode_another_seed_another(env_id, start):
    kw = {} if start == "random" else {"start": None}
    a, b = (gym.make(env_id, duration=2.0, **kw).unwrapped for _ in range(2))
    rng = np.random.default_rng(0)
    actions = [rng.normal(0, [0.03, 0.03, 0.05, 0.02]).astype(np.float32) for _ in range(60)]
    oa, ra, sa = _episode(a, 7, actions)
    # interleaved with another env's episode: nothing is shared between the two
    _episode(a, 8, actions[:5])
    ob, rb, _ = _episode(b, 7, actions)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    oc, _, sc = _episode(a, 8, actions)
    assert not np.array_equal(oa, oc)  # another sensor noise realisation
    if env_id == "aerolearn/Hover-v0" and start is None:
        # no disturbance, one start: open loop, the true flight is the same
        np.testing.assert_array_equal(sa, sc)
    else:  # another start, or another outdoor wind realisation, moves the vehicle elsewhere
        n = min(len(sa), len(sc))  # open loop, an episode may end early (out of bounds)
        assert np.max(np.abs(sa[:n, 0:3] - sc[:n, 0:3])) > 1e-3


def test_unseeded_resets_follow_the_seeded_one():
    env = FlightEnv(duration=1.0)
    env.reset(seed=3)
    first = [env.reset()[1]["episode_seed"] for _ in range(3)]
    env.reset(seed=3)
    again = [env.reset()[1]["episode_seed"] for _ in range(3)]
    assert first == again and len(set(first)) == 3


# ---------------------------------------------------------------------------- scenarios
def test_the_scenario_forms_agree(tmp_path):
    sc = load_shipped("payload-drop-circle")
    path = sc.save(tmp_path / "drop.toml")
    envs = [
        gym.make("aerolearn/Track-v0", scenario=s, duration=1.0, vehicle=None).unwrapped
        for s in (sc, str(path), path, "payload-drop-circle", sc.to_mapping())
    ]
    envs.append(gym.make("aerolearn/PayloadDrop-v0", duration=1.0, vehicle=None).unwrapped)
    for e in envs:
        assert e.scenario == sc
    eps = [_episode(e, 1, [np.zeros(4)] * 10)[0] for e in envs]
    for o in eps[1:]:
        np.testing.assert_array_equal(o, eps[0])
    default = gym.make("aerolearn/Track-v0").unwrapped
    assert default.scenario == with_vehicle(load_shipped("circle"), DEFAULT_VEHICLE)
    assert default.scenario.reference == load_shipped("circle").reference
    assert default.duration == pytest.approx(default.scenario.flight_time)


def test_the_scenario_of_an_experiment_and_its_config(tmp_path):
    env = gym.make("aerolearn/Track-v0", experiment="nmhe/payload-drop", vehicle=None).unwrapped
    assert env.scenario == load_shipped("payload-drop-circle")
    cfg = tmp_path / "fast.toml"
    cfg.write_text("speed = 2.0\n")
    fast = FlightEnv(experiment="pid/circle", config=cfg)
    assert fast.scenario.reference.speed == 2.0
    assert fast.scenario.reference.radius == load_shipped("circle").reference.radius
    with pytest.raises(ConfigError, match="not an aerial experiment"):
        FlightEnv(experiment="slflc/second-order")
    with pytest.raises(ConfigError, match="name experiment="):
        FlightEnv(config=cfg)


def test_bad_configuration_is_rejected_by_name():
    with pytest.raises(ConfigError, match="unknown scenario 'no-such'"):
        FlightEnv("no-such")
    with pytest.raises(ConfigError, match=r"reward\.position"):
        FlightEnv(reward={"position": -1.0})
    with pytest.raises(ConfigError, match=r"reward\.alive"):  # no alive bonus to game
        FlightEnv(reward={"alive": 1.0})
    with pytest.raises(ConfigError, match="max_error_m"):
        FlightEnv(max_error_m=0.0)
    with pytest.raises(ConfigError, match=r"reward\.nonsense"):
        FlightEnv(reward={"nonsense": 1.0})
    with pytest.raises(ConfigError, match="render_mode"):
        FlightEnv(render_mode="human")
    with pytest.raises(ConfigError, match="max_tilt_deg"):
        FlightEnv(max_tilt_deg=95.0)
    with pytest.raises(ConfigError, match=r"control_rate_hz.*500\] Hz"):
        FlightEnv(control_rate_hz=1000.0)


def test_reward_follows_its_documented_terms():
    rc = RewardConfig(position=2.0, velocity=0.5, action_rate=0.25, termination=3.0)
    env = FlightEnv(reward=rc, duration=1.0, scenario=load_shipped("circle"))
    env.reset(seed=0)
    a0 = env.action_of(env.command_of(np.zeros(4)))
    a = np.array([0.1, -0.2, 0.0, 0.3], dtype=np.float32)
    _, r, _, _, info = env.step(a)
    ref = env.scenario.reference.evaluate(info["t"])
    x = info["state"]
    err = np.linalg.norm(x[0:3] - ref.pos[0])
    from aerolearn.models.dynamics import rotation_zyx

    verr = np.linalg.norm(rotation_zyx(*x[6:9]) @ x[3:6] - ref.vel[0])
    da = (a - a0) / 2.0  # each entry over its range (2)
    assert r == pytest.approx(math.exp(-(2.0 * err + 0.5 * verr + 0.25 * float(da @ da))))
    assert aerolearn.envs.ENV_IDS["aerolearn/Track-v0"] == "circle"
    # an early end costs termination x the steps of a full episode
    total, term, _, _, _ = _run(FlightEnv(reward=rc, duration=1.0), [0, 0, 0, -1.0])
    assert term and total < -3.0 * 50 + 50
    with pytest.raises(ConfigError, match=r"reward\.termination"):
        RewardConfig(termination=0.5)
    with pytest.raises(ConfigError, match=r"start\.tilt_deg"):
        FlightEnv(start={"tilt_deg": 60.0})


def test_the_agents_computation_time_delays_its_actions():
    """An action applies ``ceil(latency / tick)`` ticks after the measurement it answers."""
    from aerolearn.envs import POLICY_LATENCY_S
    from aerolearn.errors import ConfigError

    def fly(latency):
        env = gym.make("aerolearn/Hover-v0", duration=0.5, profile="ideal", **latency).unwrapped
        env.reset(seed=3)
        for k in range(25):
            env.step(np.array([0.0, 0.0, 0.0, 1.0 if k % 5 == 0 else -1.0], dtype=np.float32))
        return env.flight_log()

    now, late = fly({"action_latency_s": 0.0}), fly({})
    assert POLICY_LATENCY_S > 0
    # the same episode, but the vertical speed answers the thrust steps a tick later
    assert not np.array_equal(now.state, late.state)
    np.testing.assert_array_equal(now.command, late.command)
    with pytest.raises(ConfigError, match="action_latency_s"):
        gym.make("aerolearn/Hover-v0", action_latency_s=0.05)  # a whole 20 ms period
