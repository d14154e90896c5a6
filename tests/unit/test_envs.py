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
from aerolearn.envs import ENV_IDS, OBSERVATION_NAMES, FlightEnv, RewardConfig  # noqa: E402
from aerolearn.errors import ConfigError  # noqa: E402
from aerolearn.models import GRAVITY, hover_trim, load_vehicle  # noqa: E402
from aerolearn.scenarios import load_shipped  # noqa: E402
from aerolearn.sim.runner import max_total_thrust, simulate  # noqa: E402

#: what check_env may warn about: the physical (not normalised) action box, the unbounded state
ALLOWED_WARNINGS = ("symmetric and normalized space", "infinity")


def _check(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    other = [
        str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)
    ]
    assert other == []


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_check_env_passes_for_every_registered_env(env_id):
    env = gym.make(env_id, duration=1.0)
    _check(env)
    assert env.observation_space.shape == (len(OBSERVATION_NAMES),)
    assert env.action_space.shape == (4,)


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


def test_a_vector_of_envs_steps_each_with_its_seed():
    envs = gym.make_vec("aerolearn/Hover-v0", num_envs=2, vectorization_mode="sync", duration=1.0)
    hover = np.array([[0.0, 0.0, 0.0, 14.146]] * 2)  # rad, rad, rad, N
    obs, _ = envs.reset(seed=[4, 4])
    np.testing.assert_array_equal(obs[0], obs[1])
    obs, *_ = envs.step(hover)
    np.testing.assert_array_equal(obs[0], obs[1])
    obs, _ = envs.reset(seed=[4, 5])
    assert not np.array_equal(obs[0], obs[1])  # another sensor noise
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


def test_action_space_comes_from_the_vehicle():
    tri = gym.make("aerolearn/Track-v0", duration=1.0).unwrapped
    m100 = gym.make("aerolearn/Wind-v0", duration=1.0, max_tilt_deg=20.0).unwrapped
    assert tri.vehicle.name == "tricopter-3dp" and m100.vehicle.name == "quad-m100"
    assert m100.action_space.high[3] == pytest.approx(max_total_thrust(load_vehicle("quad-m100")))
    assert tri.action_space.high[3] == pytest.approx(max_total_thrust(tri.vehicle))
    assert tri.action_space.low[3] == 0.0
    assert tri.action_space.high[0] == pytest.approx(math.radians(35.0))
    assert m100.action_space.high[1] == pytest.approx(math.radians(20.0))


# ---------------------------------------------------------------------------- physics
def _fly(env, action, steps, seed=0):
    env.reset(seed=seed)
    info = {}
    for _ in range(steps):
        _, _, term, trunc, info = env.step(action)
        assert not (term or trunc)
    return info["state"]


def test_hover_thrust_holds_altitude_and_tilts_accelerate_the_documented_way():
    env = FlightEnv(duration=2.0)  # Hover-v0's default: 1 m, tricopter
    v, tr = env.vehicle, hover_trim(env.vehicle)
    n = 50  # 1 s at 50 Hz
    trim = np.array([tr.phi, tr.theta, 0.0, v.hover_thrust])
    x_trim = _fly(env, trim, n)
    assert abs(x_trim[2] - 1.0) < 0.05  # F_z = m g (at the trim attitude) holds the height
    up = _fly(env, trim * [1, 1, 1, 1.2], n)
    down = _fly(env, trim * [1, 1, 1, 0.8], n)
    assert up[2] > x_trim[2] + 0.5 and down[2] < x_trim[2] - 0.5  # +-0.2 g for 1 s: ~1 m
    tilt = 0.1  # rad
    roll = _fly(env, trim + np.array([tilt, 0, 0, 0]), n)
    pitch = _fly(env, trim + np.array([0, tilt, 0, 0]), n)
    # phi > 0 (right-handed about body x, forward) tilts the thrust toward -y; theta > 0 toward +x
    g_t2 = 0.5 * GRAVITY * math.tan(tilt) * 1.0**2  # 0.49 m in 1 s without the attitude lag
    assert roll[1] - x_trim[1] < -0.3 * g_t2 and abs(roll[0] - x_trim[0]) < 0.05
    assert pitch[0] - x_trim[0] > 0.3 * g_t2 and abs(pitch[1] - x_trim[1]) < 0.05
    yawed = _fly(env, trim + np.array([0, 0, 0.5, 0]), n)
    assert yawed[8] == pytest.approx(0.5, abs=0.1)  # psi command is a heading, rad


def test_pid_hover_stays_at_the_setpoint():
    env = gym.make("aerolearn/Hover-v0", duration=3.0).unwrapped
    pid = PidController(vehicle=env.vehicle)
    pid.reset()
    obs, info = env.reset(seed=2)
    rewards, errors = [], []
    while True:
        cmd = pid.step(info["t"], obs[0:12], env.scenario.reference, None).command
        obs, r, term, trunc, info = env.step(cmd)
        rewards.append(r)
        errors.append(np.linalg.norm(info["state"][0:3] - [0.0, 0.0, 1.0]))
        if term or trunc:
            break
    assert trunc and not term and info["exit_status"] == "ok"
    assert len(rewards) == 150  # 3 s at 50 Hz
    assert max(errors) < 0.15 and errors[-1] < 0.1  # m; the tricopter's roll trim is integrated
    assert abs(np.linalg.norm(obs[12:15]) - errors[-1]) < 0.02  # the observed error agrees
    assert np.mean(rewards) > 0.9  # alive 1 minus small errors


def test_an_episode_flown_with_pid_commands_is_the_runners_pid_flight():
    env = gym.make("aerolearn/Track-v0", duration=3.0).unwrapped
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
        disturbances=sc.disturbances,
        config=sc.flight.runner_config(),
        seed=5,
    )
    np.testing.assert_array_equal(got.state, ref.state)
    np.testing.assert_array_equal(got.meas, ref.meas)
    np.testing.assert_array_equal(got.command[:-1], ref.command[:-1])
    assert got.meta["tracking"] == ref.meta["tracking"]
    assert info["exit_status"] == ref.meta["exit_status"] == "ok"


# ---------------------------------------------------------------------------- exits
def test_no_thrust_crashes_and_is_terminated_with_the_penalty():
    env = FlightEnv(duration=3.0)
    env.reset(seed=0)
    for _ in range(150):
        _, r, term, trunc, info = env.step([0.0, 0.0, 0.0, 0.0])
        if term or trunc:
            break
    assert term and not trunc and info["exit_status"] == "crash"
    assert r < -RewardConfig().termination + 1.0
    assert 0.3 < info["t"] < 1.0  # a 1 m fall takes 0.45 s
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step([0.0, 0.0, 0.0, 0.0])


def test_a_hard_tilt_flies_away_or_crashes():
    env = FlightEnv(duration=10.0)
    v = env.vehicle
    env.reset(seed=0)
    for _ in range(500):
        _, _, term, trunc, info = env.step([0.0, 0.6, 0.0, v.hover_thrust / math.cos(0.6)])
        if term or trunc:
            break
    assert term and info["exit_status"] in ("fly-away", "crash")


def test_truncated_at_the_scenario_duration():
    env = gym.make("aerolearn/Hover-v0", duration=0.5, control_rate_hz=20.0).unwrapped
    assert env.dt == pytest.approx(0.05)
    env.reset(seed=0)
    hover = [hover_trim(env.vehicle).phi, 0.0, 0.0, env.vehicle.hover_thrust]
    flags = [env.step(hover)[2:4] for _ in range(10)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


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


@pytest.mark.parametrize("env_id", ["aerolearn/Hover-v0", "aerolearn/Wind-v0"])
def test_the_same_seed_gives_the_same_episode_another_seed_another(env_id):
    a, b = (gym.make(env_id, duration=2.0).unwrapped for _ in range(2))
    rng = np.random.default_rng(0)
    tr = hover_trim(a.vehicle)
    base = np.array([tr.phi, tr.theta, 0.0, a.vehicle.hover_thrust])
    actions = [base + rng.normal(0, [0.02, 0.02, 0.02, 0.2]) for _ in range(60)]
    oa, ra, sa = _episode(a, 7, actions)
    # interleaved with another env's episode: nothing is shared between the two
    _episode(a, 8, actions[:5])
    ob, rb, _ = _episode(b, 7, actions)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    oc, _, sc = _episode(a, 8, actions)
    assert not np.array_equal(oa, oc)  # another sensor noise realisation
    if env_id == "aerolearn/Hover-v0":  # no disturbance: open loop, the true flight is the same
        np.testing.assert_array_equal(sa, sc)
    else:  # another outdoor wind realisation moves the vehicle elsewhere
        assert np.max(np.abs(sa[:, 0:3] - sc[:, 0:3])) > 1e-3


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
        gym.make("aerolearn/Track-v0", scenario=s, duration=1.0).unwrapped
        for s in (sc, str(path), path, "payload-drop-circle", sc.to_mapping())
    ]
    envs.append(gym.make("aerolearn/PayloadDrop-v0", duration=1.0).unwrapped)
    for e in envs:
        assert e.scenario == sc
    eps = [_episode(e, 1, [[0.0, 0.0, 0.0, e.vehicle.hover_thrust]] * 10)[0] for e in envs]
    for o in eps[1:]:
        np.testing.assert_array_equal(o, eps[0])
    default = gym.make("aerolearn/Track-v0").unwrapped
    assert default.scenario == load_shipped("circle")
    assert default.duration == pytest.approx(default.scenario.flight_time)


def test_the_scenario_of_an_experiment_and_its_config(tmp_path):
    env = gym.make("aerolearn/Track-v0", experiment="nmhe/payload-drop").unwrapped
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
    with pytest.raises(ConfigError, match=r"reward\.nonsense"):
        FlightEnv(reward={"nonsense": 1.0})
    with pytest.raises(ConfigError, match="render_mode"):
        FlightEnv(render_mode="human")
    with pytest.raises(ConfigError, match="max_tilt_deg"):
        FlightEnv(max_tilt_deg=95.0)
    with pytest.raises(ConfigError, match=r"control_rate_hz.*500\] Hz"):
        FlightEnv(control_rate_hz=1000.0)


def test_reward_follows_its_documented_terms():
    rc = RewardConfig(alive=0.5, position=2.0, velocity=0.0, action_rate=0.0)
    env = FlightEnv(reward=rc, duration=1.0, scenario=load_shipped("circle"))
    env.reset(seed=0)
    v = env.vehicle
    _, r, _, _, info = env.step([hover_trim(v).phi, 0.0, 0.0, v.hover_thrust])
    ref = env.scenario.reference.evaluate(info["t"])
    err = np.linalg.norm(info["state"][0:3] - ref.pos[0])
    assert r == pytest.approx(0.5 - 2.0 * err)
    assert aerolearn.envs.ENV_IDS["aerolearn/Track-v0"] == "circle"
