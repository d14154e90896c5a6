"""Flight logs in: the PX4 SITL take-off log, the table layout, and bad logs."""

import os
from pathlib import Path

import numpy as np
import pytest

from aerolearn.errors import LogFormatError
from aerolearn.io import LogWarning, load_flight_log
from aerolearn.io.frames import euler_zyx, ned_frd_to_aerolearn, quaternion_to_rotation
from aerolearn.io.tabular import log_columns, read_table, write_table
from aerolearn.models.dynamics import rotation_zyx

REPO = Path(__file__).resolve().parents[2]
# the shared data lie beside the repository (../shared/data); AEROLEARN_SHARED_DATA overrides
DATA = Path(os.environ.get("AEROLEARN_SHARED_DATA", REPO.parent / "shared" / "data"))
ULG = DATA / "px4-sitl-takeoff.ulg"
needs_log = pytest.mark.skipif(
    not ULG.is_file(), reason=f"the PX4 sample log is not at {ULG} (../shared/data of the repo)"
)


@pytest.fixture(scope="module")
def px4():
    return load_flight_log(ULG, rate_hz=50.0)


@needs_log
def test_time_base_is_uniform_and_covers_the_flight(px4):
    dt = np.diff(px4.t)
    assert np.allclose(dt, 0.02)
    # every required topic spans ~0.1 s to ~31.1 s of the 31.1 s log
    assert px4.t[0] < 0.2 and px4.t[-1] > 31.0
    rates = px4.meta["source"]["topic_rate_hz"]
    assert set(rates) == {
        "vehicle_local_position",
        "vehicle_attitude",
        "vehicle_angular_velocity",
        "vehicle_acceleration",
        "vehicle_thrust_setpoint",
        "vehicle_attitude_setpoint",
        "actuator_motors",
    }
    assert 9 < rates["vehicle_local_position"] < 11
    assert 45 < rates["vehicle_angular_velocity"] < 55
    assert px4.actuators.shape == (len(px4), 4)  # a quadrotor: four motors
    assert not px4.ctrl["gap"].any()
    for a in (px4.state, px4.command, px4.actuators, *px4.ctrl.values()):
        assert np.all(np.isfinite(a))


@needs_log
def test_take_off_is_positive_z_and_climbing(px4):
    z = px4.pos[:, 2]
    ground = z[px4.t < 15].mean()
    top = z.max()
    t_top = px4.t[np.argmax(z)]
    assert abs(ground) < 0.1
    assert 1.9 < top - ground < 2.5  # "climbs to about 2.2 m"
    assert 20.5 < t_top < 23.5
    # world vertical velocity: climbing during take-off (z up), descending later
    vz = (np.einsum("ijn,nj->ni", rotation_zyx(*px4.state[:, 6:9].T), px4.state[:, 3:6]))[:, 2]
    assert vz[(px4.t > 19.5) & (px4.t < 20.5)].mean() > 0.5
    assert vz[(px4.t > 23.5) & (px4.t < 25.5)].mean() < -0.4
    # body z along the thrust: the accelerometer reads +g on body z at rest
    rest = px4.t < 15
    assert np.mean(px4.ctrl["acc_z"][rest]) == pytest.approx(9.81, abs=0.1)
    # thrust is positive and near hover when airborne
    air = (px4.t > 21) & (px4.t < 25)
    assert 0.4 < px4.ctrl["thrust"][air].mean() < 0.6
    assert px4.ctrl["landed"][px4.t < 10].min() == 1.0
    assert px4.ctrl["landed"][air].max() == 0.0


def test_frame_conversion_of_a_known_attitude():
    # PX4: yaw 30 deg to the east of north, pitch 10 deg nose up (NED/FRD, ZYX)
    yaw, pitch = np.radians(30.0), np.radians(10.0)
    q_yaw = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    q_pitch = np.array([np.cos(pitch / 2), 0, np.sin(pitch / 2), 0])
    w1, v1 = q_yaw[0], q_yaw[1:]
    w2, v2 = q_pitch[0], q_pitch[1:]
    q = np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]
    eul = euler_zyx(ned_frd_to_aerolearn(quaternion_to_rotation(q[None])))[0]
    # aerolearn (NWU/FLU): yaw counter-clockwise from north seen from above, pitch sign flips
    assert eul == pytest.approx([0.0, -pitch, -yaw], abs=1e-12)
    # the thrust axis (body up) points the same way in both conventions
    R = rotation_zyx(*eul)
    up_px4 = quaternion_to_rotation(q[None])[0] @ np.array([0, 0, -1.0])
    assert R @ np.array([0, 0, 1.0]) == pytest.approx(up_px4 * np.array([1, -1, -1]))


@needs_log
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_round_trip(px4, tmp_path, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    back = load_flight_log(write_table(px4, tmp_path / f"f{suffix}"))
    assert np.allclose(back.state, px4.state, atol=1e-12)
    assert np.array_equal(back.command, px4.command)
    assert np.array_equal(back.actuators, px4.actuators)


def _table(tmp_path, n=50, drop=(), **edit):
    t = np.arange(n) * 0.02
    cols = {
        c: np.zeros(n)
        for c in ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
    }
    cols.update(t=t, thrust=np.full(n, 0.5), cmd_phi=np.zeros(n), cmd_theta=np.zeros(n))
    cols.update(cmd_psi=np.zeros(n), cmd_thrust=np.full(n, 0.5))
    cols.update(edit)
    cols = {k: v for k, v in cols.items() if k not in drop}
    p = tmp_path / "log.csv"
    with p.open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for row in np.column_stack(list(cols.values())):
            fh.write(",".join("" if np.isnan(v) else repr(float(v)) for v in row) + "\n")
    return p


def test_table_minimal_layout_reads(tmp_path):
    log = read_table(_table(tmp_path))
    assert len(log) == 50 and log.actuators.shape == (50, 0)
    assert np.all(log.ctrl["thrust"] == 0.5)


def test_table_errors_name_the_column(tmp_path):
    n = 50
    t = np.arange(n) * 0.02
    t[10] = t[9]
    with pytest.raises(LogFormatError, match="duplicated timestamps"):
        read_table(_table(tmp_path, t=t))
    t = np.arange(n) * 0.02
    t[10] = 0.01
    with pytest.raises(LogFormatError, match="backwards"):
        read_table(_table(tmp_path, t=t))
    vz = np.zeros(n)
    vz[7] = np.nan
    with pytest.raises(LogFormatError, match="column vz"):
        read_table(_table(tmp_path, vz=vz))
    with pytest.raises(LogFormatError, match=r"unknown column.*vzz"):
        read_table(_table(tmp_path, vzz=np.zeros(n)))
    with pytest.raises(LogFormatError, match=r"missing column.*psi"):
        read_table(_table(tmp_path, drop=("psi",)))
    p = _table(tmp_path)
    p.write_text(p.read_text()[:-7])  # cut inside the last row
    with pytest.raises(LogFormatError, match="truncated"):
        read_table(p)


def test_table_gap_warns_and_is_flagged(tmp_path):
    t = np.arange(50) * 0.02
    t[25:] += 1.0
    with pytest.warns(LogWarning, match=r"gap of 1\.02"):
        log = read_table(_table(tmp_path, t=t))
    assert log.ctrl["gap"].sum() == 0  # rows are the samples; none lies inside the gap
    assert np.all(np.isfinite(log.state))


@needs_log
def test_truncated_ulog_is_an_error(tmp_path):
    data = ULG.read_bytes()
    for frac in (0.004, 0.7):
        p = tmp_path / f"cut{frac}.ulg"
        p.write_bytes(data[: int(len(data) * frac)])  # cut inside the definitions / the data
        with pytest.raises(LogFormatError, match="the file is truncated"):
            load_flight_log(p)
    p = tmp_path / "empty.ulg"
    p.write_bytes(b"")
    with pytest.raises(LogFormatError, match="not a ULog"):
        load_flight_log(p)


def _rewrite(tmp_path, edit):
    from pyulog import ULog

    u = ULog(str(ULG))
    edit(u)
    p = tmp_path / "edited.ulg"
    u.write_ulog(str(p))
    return p


@needs_log
def test_missing_quantities_are_one_error_naming_each_and_what_was_found(tmp_path):
    gone = ("vehicle_angular_velocity", "vehicle_acceleration", "sensor_combined")

    def drop(u):
        u._data_list = [d for d in u.data_list if d.name not in gone]

    with pytest.raises(LogFormatError) as err:
        load_flight_log(_rewrite(tmp_path, drop))
    msg = str(err.value)
    assert msg.count("the log lacks") == 1 and "\n" not in msg
    # body rates: neither the new topic nor the old fields of vehicle_attitude
    assert "body rates from vehicle_angular_velocity.xyz[0..2] (no such topic)" in msg
    assert "vehicle_attitude.rollspeed/pitchspeed/yawspeed (the topic lacks rollspeed" in msg
    assert "specific force from vehicle_acceleration.xyz[0..2] (no such topic) or " in msg
    assert "sensor_combined.accelerometer_m_s2[0..2] (no such topic)" in msg
    # the quantities the log does have are not named; the topics it has are listed
    assert "thrust command" not in msg and "position and velocity" not in msg
    assert "topics instead: " in msg and "vehicle_attitude_setpoint" in msg


@needs_log
def test_the_new_thrust_topic_missing_falls_back_to_the_attitude_setpoint(tmp_path):
    def drop(u):
        u._data_list = [d for d in u.data_list if d.name != "vehicle_thrust_setpoint"]

    log = load_flight_log(_rewrite(tmp_path, drop))
    src = log.meta["source"]["quantities"]["thrust command"]
    assert src == "vehicle_attitude_setpoint.thrust_body[2]"
    ref = load_flight_log(ULG)
    air = ref.state[:, 2] > 1.0  # hovering: the attitude setpoint's thrust is the collective one
    assert np.max(np.abs(log.ctrl["thrust"][air] - ref.ctrl["thrust"][air])) < 0.05
    assert np.median(log.ctrl["thrust"][air]) > 0.3  # up is positive, as from the new topic


@needs_log
def test_duplicated_timestamps_are_an_error_naming_the_topic(tmp_path):
    def dup(u):
        ts = u.get_dataset("vehicle_attitude").data["timestamp"]
        ts[100] = ts[99]

    with pytest.raises(LogFormatError, match="vehicle_attitude: 1 duplicated timestamps"):
        load_flight_log(_rewrite(tmp_path, dup))


def test_backwards_timestamps_name_the_topic():
    # pyulog's writer orders messages by time, so a decreasing stamp is tested on the checker
    from aerolearn.io.timebase import check_timestamps

    with pytest.raises(LogFormatError, match="topic vehicle_local_position: timestamps go back"):
        check_timestamps("vehicle_local_position", np.array([0.0, 0.1, 0.05, 0.2]))


@needs_log
def test_gap_in_a_topic_warns_naming_it(tmp_path):
    def gap(u):
        d = u.get_dataset("vehicle_angular_velocity")
        keep = np.ones(len(d.data["timestamp"]), dtype=bool)
        keep[500:560] = False  # 1.2 s without body rates
        d.data = {k: v[keep] for k, v in d.data.items()}

    with pytest.warns(LogWarning, match="vehicle_angular_velocity: gap of 1.2"):
        log = load_flight_log(_rewrite(tmp_path, gap))
    assert 50 <= log.ctrl["gap"].sum() <= 61
    assert np.all(np.isfinite(log.state))


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(LogFormatError, match="unknown log format"):
        load_flight_log(tmp_path / "x.bin")
    with pytest.raises(LogFormatError, match="no such file"):
        load_flight_log(tmp_path / "x.ulg")


def test_log_columns_match_the_documented_layout(tmp_path):
    from aerolearn.io.tabular import OPTIONAL_COLUMNS, REQUIRED_COLUMNS

    log = read_table(_table(tmp_path, acc_z=np.full(50, 9.8), motor_1=np.zeros(50)))
    cols = log_columns(log)
    assert set(REQUIRED_COLUMNS) <= set(cols)
    assert set(cols) - set(REQUIRED_COLUMNS) <= {*OPTIONAL_COLUMNS, "motor_1"}


# ---------------------------------------------------------------------------- pre-1.13 topics
HARDWARE = DATA / "px4-hardware-ground.ulg"
needs_hardware = pytest.mark.skipif(
    not HARDWARE.is_file(), reason=f"the PX4 hardware log is not at {HARDWARE}"
)


@pytest.fixture(scope="module")
def hardware():
    with pytest.warns(LogWarning, match="vehicle_land_detected is absent"):
        return load_flight_log(HARDWARE, rate_hz=50.0)


@needs_hardware
def test_an_old_px4_log_reads_from_the_pre_113_topics(hardware):
    src = hardware.meta["source"]["quantities"]
    assert src["body rates"] == "vehicle_attitude.rollspeed/pitchspeed/yawspeed"
    assert src["specific force"] == "sensor_combined.accelerometer_m_s2[0..2]"
    assert src["thrust command"] == "vehicle_attitude_setpoint.thrust"
    assert src["motor commands"] == "actuator_outputs.output[0]"
    assert hardware.t[-1] - hardware.t[0] > 60.0  # s
    assert hardware.actuators.shape[1] == 4  # AUAV X2.1 quad: channels 4..7 unused (0)
    assert "PWM_MIN 1075" in hardware.meta["actuator_units"]
    # disarmed PWM (900 us) is below PWM_MIN: every motor at 0
    assert np.all(hardware.actuators == 0.0)
    assert np.all(hardware.ctrl["armed"] == 0.0) and hardware.meta["source"]["armed_s"] == 0.0


@needs_hardware
def test_the_old_logs_rates_and_accelerations_are_those_of_a_vehicle_at_rest(hardware):
    from pyulog import ULog

    u = ULog(str(HARDWARE))
    att = u.get_dataset("vehicle_attitude").data
    # body rates: FRD -> FLU flips q and r; the grid resamples the 94 Hz topic at 50 Hz
    raw = np.array([np.median(att[f]) for f in ("rollspeed", "pitchspeed", "yawspeed")])
    got = np.median(hardware.state[:, 9:12], axis=0)
    np.testing.assert_allclose(got, raw * [1, -1, -1], atol=2e-3)
    # the body specific force of a vehicle at rest is g up; tilted by the attitude
    acc = np.column_stack([hardware.ctrl[f"acc_{a}"] for a in "xyz"])
    assert np.median(np.linalg.norm(acc, axis=1)) == pytest.approx(9.81, abs=0.3)
    # rotated into the world frame and less gravity: no acceleration at all
    world = np.column_stack([hardware.ctrl[f"acc_world_{a}"] for a in "xyz"])
    assert np.all(np.abs(np.median(world, axis=0)) < 0.15)  # m/s^2
    # ... which only holds with the attitude applied: the body x reads ~1 m/s^2 (a 6 deg tilt)
    assert abs(np.median(acc[:, 0])) > 0.5
    assert abs(np.median(hardware.state[:, 7])) > 0.05  # rad: the log's pitch
    # it sits on the ground the whole log
    assert np.ptp(hardware.state[:, 2]) < 0.05 and np.all(hardware.ctrl["thrust"] == 0.0)


@needs_log
def test_the_new_logs_world_acceleration_is_the_climb(px4):
    # vertical acceleration from the accelerometer agrees with the differentiated velocity
    vz = (np.einsum("ijn,nj->ni", rotation_zyx(*px4.state[:, 6:9].T), px4.state[:, 3:6]))[:, 2]
    dv = np.gradient(vz, px4.t)
    air = (px4.t > 19.0) & (px4.t < 26.0)
    k = np.ones(25) / 25  # 0.5 s mean: the accelerometer is noisy, the velocity smooth
    a = np.convolve(px4.ctrl["acc_world_z"], k, "same")[air]
    d = np.convolve(dv, k, "same")[air]
    assert np.sqrt(np.mean((a - d) ** 2)) < 0.25 and np.ptp(d) > 0.5


@needs_hardware
def test_thrust_from_actuator_controls_where_the_setpoint_has_none(tmp_path):
    from pyulog import ULog

    u = ULog(str(HARDWARE))
    sp = u.get_dataset("vehicle_attitude_setpoint")
    sp.data["thrust"][:] = np.nan  # a setpoint that logs no thrust of its own
    ac = u.get_dataset("actuator_controls_0")
    t_ac = (ac.data["timestamp"] - u.start_timestamp) / 1e6
    ac.data["control[3]"] = (0.5 + 0.1 * np.sin(t_ac)).astype(np.float32)  # a known thrust
    p = tmp_path / "no-setpoint-thrust.ulg"
    u.write_ulog(str(p))
    with pytest.warns(LogWarning):
        log = load_flight_log(p)
    src = log.meta["source"]["quantities"]
    assert src["thrust command"] == "actuator_controls_0.control[3]"
    assert src["attitude setpoint"] == "vehicle_attitude_setpoint.q_d[0..3]"
    expect = 0.5 + 0.1 * np.sin(log.t)
    assert np.max(np.abs(log.ctrl["thrust"] - expect)) < 0.01  # held between 50 Hz samples
    np.testing.assert_array_equal(log.command[:, 3], log.ctrl["thrust"])
