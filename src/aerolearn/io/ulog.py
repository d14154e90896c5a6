"""Read a PX4 ULog flight log (with pyulog) into an aerolearn :class:`~aerolearn.log.Log`.

A replay needs seven quantities; each has a source in PX4 >= 1.13 and older ones
(:data:`QUANTITIES`, the first source the log has wins):

==================  =====================================  =========================================
quantity            PX4 >= 1.13                            older PX4
==================  =====================================  =========================================
position, velocity  ``vehicle_local_position``             ``vehicle_local_position``
attitude            ``vehicle_attitude.q``                 ``vehicle_attitude.q``
body rates          ``vehicle_angular_velocity.xyz``       ``vehicle_attitude.rollspeed`` ...
specific force      ``vehicle_acceleration.xyz``           ``sensor_combined.accelerometer_m_s2``
thrust command      ``vehicle_thrust_setpoint.xyz[2]``,    ``vehicle_attitude_setpoint.thrust``,
                    ``vehicle_attitude_setpoint``          ``actuator_controls_0.control[3]``
                    ``.thrust_body[2]``
attitude setpoint   ``vehicle_attitude_setpoint.q_d``,     ``vehicle_attitude_setpoint.q_d``,
                    ``.thrust_body[2]``                    ``.thrust`` (else the thrust command)
motor commands      ``actuator_motors.control``            ``actuator_outputs.output`` (PWM, scaled
                                                           with ``PWM_MIN``/``PWM_MAX``)
==================  =====================================  =========================================

A log that has no source for one or more of them is rejected with one
:class:`~aerolearn.errors.LogFormatError` naming every missing quantity, the topics (and fields)
that would give it, and the topics the log has instead. Each topic is checked
(:func:`aerolearn.io.timebase.check_timestamps`), converted from NED/FRD to aerolearn's frames
(:mod:`aerolearn.io.frames`) and resampled onto one uniform time base over the span all of them
cover. ``vehicle_land_detected``, ``vehicle_status`` (arming) and ``hover_thrust_estimate`` are
read when present. Times are seconds since the log's start (the ULog header's timestamp), taken
from each message's ``timestamp`` field. See ``docs/logs.md`` for the field-by-field mapping.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.errors import LogFormatError
from aerolearn.io.frames import (
    align_quaternions,
    euler_zyx,
    flip_vector,
    ned_frd_to_aerolearn,
    quaternion_to_rotation,
)
from aerolearn.io.timebase import (
    LogWarning,
    Topic,
    assemble_log,
    check_timestamps,
    common_grid,
    drop_nan,
    gap_mask,
    resample,
)
from aerolearn.log import Log
from aerolearn.models.dynamics import rotation_zyx
from aerolearn.models.params import GRAVITY


@dataclass(frozen=True)
class Source:
    """Where a quantity is logged: ``topic`` and the ``fields`` read from it."""

    topic: str
    fields: tuple[str, ...]

    def describe(self) -> str:
        """``topic.field`` text for messages (array fields shortened, e.g. ``xyz[0..2]``)."""
        names = list(self.fields)
        stems = {f.split("[")[0] for f in names}
        if len(stems) == 1 and all("[" in f for f in names) and len(names) > 1:
            return f"{self.topic}.{names[0].split('[')[0]}[0..{len(names) - 1}]"
        return f"{self.topic}." + "/".join(names)


_XYZ = ("xyz[0]", "xyz[1]", "xyz[2]")
_Q = ("q[0]", "q[1]", "q[2]", "q[3]")
_QD = ("q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]")
#: what a replay needs, and where each PX4 generation logs it (the first source present wins)
QUANTITIES: dict[str, tuple[Source, ...]] = {
    "position and velocity": (Source("vehicle_local_position", ("x", "y", "z", "vx", "vy", "vz")),),
    "attitude": (Source("vehicle_attitude", _Q),),
    "body rates": (
        Source("vehicle_angular_velocity", _XYZ),
        Source("vehicle_attitude", ("rollspeed", "pitchspeed", "yawspeed")),
    ),
    "specific force": (
        Source("vehicle_acceleration", _XYZ),
        Source("sensor_combined", tuple(f"accelerometer_m_s2[{i}]" for i in range(3))),
    ),
    "thrust command": (
        Source("vehicle_thrust_setpoint", ("xyz[2]",)),
        Source("vehicle_attitude_setpoint", ("thrust_body[2]",)),
        Source("vehicle_attitude_setpoint", ("thrust",)),
        Source("actuator_controls_0", ("control[3]",)),
    ),
    "attitude setpoint": (
        Source("vehicle_attitude_setpoint", (*_QD, "thrust_body[2]")),
        Source("vehicle_attitude_setpoint", (*_QD, "thrust")),
        Source("vehicle_attitude_setpoint", _QD),  # its thrust: the thrust command's
    ),
    "motor commands": (
        Source("actuator_motors", ("control[0]",)),
        Source("actuator_outputs", ("output[0]",)),
    ),
}
#: the PX4 >= 1.13 sources of the state (kept for reference; see :data:`QUANTITIES`)
STATE_TOPICS: dict[str, tuple[str, ...]] = {
    "vehicle_local_position": ("x", "y", "z", "vx", "vy", "vz"),
    "vehicle_attitude": _Q,
    "vehicle_angular_velocity": _XYZ,
    "vehicle_acceleration": _XYZ,
}
#: the PX4 >= 1.13 sources of the commands (kept for reference; see :data:`QUANTITIES`)
COMMAND_TOPICS: dict[str, tuple[str, ...]] = {
    "vehicle_thrust_setpoint": _XYZ,
    "vehicle_attitude_setpoint": (*_QD, "thrust_body[2]"),
    "actuator_motors": ("control[0]",),
}
#: topics read when present
OPTIONAL_TOPICS = ("vehicle_land_detected", "vehicle_status", "hover_thrust_estimate")
#: ``vehicle_status.arming_state`` of an armed vehicle (the same value in old and new PX4)
ARMED_STATE = 2

_HEADER = 16  # magic (7 bytes), version (1), start timestamp (8)


def check_framing(path: str | Path) -> None:
    """Walk the ULog message framing of ``path``; raise if the file is not a whole ULog.

    A ULog file is a 16-byte header followed by messages of ``uint16 size, uint8 type, size
    bytes``. A file cut inside a message (a truncated download or a logger that died) ends
    before the last message does; :class:`~aerolearn.errors.LogFormatError` says where.
    """
    data = Path(path).read_bytes()
    if len(data) < _HEADER or data[:7] != b"ULog\x01\x12\x35":
        raise LogFormatError(f"{path}: not a ULog file (bad or missing header)")
    off, n = _HEADER, len(data)
    unpack = struct.Struct("<HB").unpack_from
    while off + 3 <= n:
        size, _ = unpack(data, off)
        off += 3 + size
    if off != n:
        raise LogFormatError(
            f"{path}: the file is truncated: its last message needs {off - n} more byte(s) "
            f"than the file has ({n} bytes)"
        )


def _ulog(path: str | Path) -> Any:
    try:
        from pyulog import ULog
    except ImportError as exc:  # pragma: no cover - pyulog is a default dependency
        raise LogFormatError("reading ULog files needs pyulog (pip install pyulog)") from exc
    p = Path(path)
    if not p.is_file():
        raise LogFormatError(f"{p}: no such file")
    check_framing(p)
    try:
        ulog = ULog(str(p))
    except Exception as exc:  # pyulog raises plain exceptions on bad input
        raise LogFormatError(f"{p}: pyulog cannot parse it: {exc}") from exc
    if ulog.file_corruption:
        raise LogFormatError(f"{p}: pyulog detected a corrupt file")
    return ulog


def _dataset(ulog: Any, name: str) -> Any | None:
    try:
        return ulog.get_dataset(name, 0)
    except (KeyError, IndexError, ValueError):
        return None


def _topic(ulog: Any, name: str, fields: tuple[str, ...], required: bool = True) -> Topic | None:
    ds = _dataset(ulog, name)
    if ds is None:
        if required:
            have = sorted({d.name for d in ulog.data_list})
            raise LogFormatError(
                f"the log lacks the required topic {name} (it has {len(have)} topics)"
            )
        return None
    t = (ds.data["timestamp"].astype(np.int64) - np.int64(ulog.start_timestamp)) / 1e6
    missing = [f for f in fields if f not in ds.data]
    if missing:
        raise LogFormatError(f"topic {name}: missing field(s) {', '.join(missing)}")
    values = {f: ds.data[f].astype(float) for f in fields}
    return Topic(name, t, values)


def _usable(ulog: Any, src: Source) -> bool:
    """Whether the log has ``src``'s topic with all its fields, each with a finite sample."""
    ds = _dataset(ulog, src.topic)
    if ds is None or any(f not in ds.data for f in src.fields):
        return False
    return all(bool(np.any(np.isfinite(ds.data[f].astype(float)))) for f in src.fields)


def find_sources(ulog: Any) -> dict[str, Source]:
    """The source of each of :data:`QUANTITIES` in ``ulog`` (a pyulog ``ULog``).

    Raises
    ------
    LogFormatError
        one message naming every quantity the log has no source for, with the topics and fields
        that would give it, what the log has of those topics, and the topics it has instead.
    """
    found: dict[str, Source] = {}
    missing: list[str] = []
    for quantity, sources in QUANTITIES.items():
        src = next((s for s in sources if _usable(ulog, s)), None)
        if src is not None:
            found[quantity] = src
            continue
        parts = []
        for s in sources:
            ds = _dataset(ulog, s.topic)
            if ds is None:
                parts.append(f"{s.describe()} (no such topic)")
            else:
                lacking = [f for f in s.fields if f not in ds.data]
                parts.append(
                    f"{s.describe()} (the topic lacks {', '.join(lacking)})"
                    if lacking
                    else f"{s.describe()} (no finite sample)"
                )
        missing.append(f"{quantity} from " + " or ".join(parts))
    if missing:
        have = sorted({d.name for d in ulog.data_list})
        raise LogFormatError(
            f"the log lacks what a replay needs: {'; '.join(missing)}. "
            f"It has {len(have)} topics instead: {', '.join(have)}"
        )
    return found


def _motor_fields(ulog: Any, src: Source) -> tuple[str, ...]:
    data = ulog.get_dataset(src.topic, 0).data
    stem = src.fields[0].split("[")[0]
    fields = []
    for i in range(16):
        f = f"{stem}[{i}]"
        if f not in data or np.all(np.isnan(data[f])):
            break
        if src.topic == "actuator_outputs" and np.all(data[f] == 0):
            break  # an unused PWM channel
        fields.append(f)
    if not fields:
        raise LogFormatError(f"topic {src.topic}: no motor has a finite command")
    return tuple(fields)


def read_ulog(
    path: str | Path, rate_hz: float = 50.0, gap_factor: float = 5.0, min_gap_s: float = 0.25
) -> Log:
    """Read the PX4 ULog file ``path`` into a :class:`Log` sampled at ``rate_hz`` (Hz).

    Parameters
    ----------
    path : the ``.ulg`` file
    rate_hz : rate of the common time base, Hz (state and commands are interpolated onto it)
    gap_factor, min_gap_s : a topic interval longer than ``max(gap_factor * median, min_gap_s)``
        (s) is a gap: warned about (:class:`~aerolearn.io.timebase.LogWarning`) and flagged in
        ``ctrl["gap"]``

    Returns
    -------
    Log
        ``t`` (s since the log's start), ``state``/``meas`` (PX4's state estimate in aerolearn's
        frames), ``command`` ``[phi_sp, theta_sp, psi_sp, thrust_sp]`` (rad, normalized) from
        ``vehicle_attitude_setpoint``, ``actuators`` (normalized motor commands, PX4's motor
        order) and ``ctrl`` columns ``thrust`` (normalized collective thrust command), ``acc_x``,
        ``acc_y``, ``acc_z`` (body specific force, m/s²), ``acc_world_x``, ``acc_world_y``,
        ``acc_world_z`` (the acceleration in the world frame, z up: the specific force rotated
        by the attitude, minus gravity, m/s²), ``gap`` and, when logged, ``landed`` (0/1) and
        ``armed`` (0/1). PX4's hover-thrust estimate, when logged, is in
        ``meta["px4_hover_thrust"]``; ``meta["source"]["quantities"]`` names the source of each
        quantity (see the module docstring).

    Raises
    ------
    LogFormatError
        a truncated or corrupt file, missing quantities (all named in one message), bad
        timestamps.
    """
    ulog = _ulog(path)
    sources = find_sources(ulog)
    topics: dict[str, Topic] = {}
    for quantity, src in sources.items():
        fields = src.fields
        if quantity == "motor commands":
            fields = _motor_fields(ulog, src)
        tp = _topic(ulog, src.topic, fields)
        assert tp is not None
        tp = drop_nan(tp, fields)
        if src.topic in topics:  # two quantities of one topic: one topic with both's fields
            tp = Topic(tp.name, tp.t, {**topics[src.topic].values, **tp.values})
            if len(tp.t) != len(topics[src.topic].t):
                raise LogFormatError(f"topic {src.topic}: fields with NaN at different samples")
        topics[src.topic] = tp
    gaps: list[tuple[float, float]] = []
    for tp in topics.values():
        gaps += check_timestamps(tp.name, tp.t, gap_factor, min_gap_s)
    grid = common_grid(list(topics.values()), rate_hz)

    def columns(quantity: str, hold: bool = False) -> np.ndarray:
        src = sources[quantity]
        tp = topics[src.topic]
        return np.column_stack([resample(tp, f, grid, hold=hold) for f in src.fields])

    lp = columns("position and velocity")
    pos, vel = flip_vector(lp[:, 0:3]), flip_vector(lp[:, 3:6])
    att = sources["attitude"]
    euler = _attitude(topics[att.topic], att.fields, grid)
    rates = flip_vector(columns("body rates"))
    acc = flip_vector(columns("specific force"))
    thrust_src = sources["thrust command"]
    thrust = columns("thrust command", hold=True)[:, 0]
    if thrust_src.fields[0] in ("xyz[2]", "thrust_body[2]"):  # FRD body z: up is -z
        thrust = -thrust
    sp = sources["attitude setpoint"]
    sp_euler = _attitude(topics[sp.topic], sp.fields[0:4], grid, hold=True)
    if len(sp.fields) == 5:
        sp_thrust = columns("attitude setpoint", hold=True)[:, 4]
        if sp.fields[4] == "thrust_body[2]":
            sp_thrust = -sp_thrust
    else:  # a setpoint without its own thrust field
        sp_thrust = thrust.copy()
    ms = sources["motor commands"]
    am = topics[ms.topic]
    motor_fields = tuple(f for f in am.values if f.startswith(ms.fields[0].split("[")[0] + "["))
    motors = np.column_stack([resample(am, f, grid, hold=True) for f in motor_fields])
    params = ulog.initial_parameters
    units = "normalized 0..1, PX4 motor order"
    if ms.topic == "actuator_outputs":
        lo, hi = params.get("PWM_MIN"), params.get("PWM_MAX")
        if lo is not None and hi is not None and hi > lo:
            motors = np.clip((motors - lo) / (hi - lo), 0.0, 1.0)
            units = f"normalized 0..1 from actuator_outputs PWM (PWM_MIN {lo:g}, PWM_MAX {hi:g})"
        else:
            units = "actuator_outputs PWM, us (no PWM_MIN/PWM_MAX to normalize it)"
    r_eb = np.moveaxis(rotation_zyx(euler[:, 0], euler[:, 1], euler[:, 2]), -1, 0)
    acc_world = (r_eb @ acc[:, :, None])[:, :, 0]
    acc_world[:, 2] -= GRAVITY

    ctrl = {
        "thrust": thrust,
        "acc_x": acc[:, 0],
        "acc_y": acc[:, 1],
        "acc_z": acc[:, 2],
        "acc_world_x": acc_world[:, 0],
        "acc_world_y": acc_world[:, 1],
        "acc_world_z": acc_world[:, 2],
        "gap": gap_mask(grid, gaps),
    }
    meta: dict[str, Any] = {
        "experiment": "flight-log",
        "label": Path(path).stem,
        "vehicle": "px4",
        "rates": {"log_hz": float(rate_hz)},
        "source": {
            **_source_meta(ulog, path, topics),
            "quantities": {q: s.describe() for q, s in sources.items()},
        },
        "actuator_units": units,
    }
    land = _topic(ulog, "vehicle_land_detected", ("landed",), required=False)
    if land is None:
        warnings.warn(
            "topic vehicle_land_detected is absent: no ctrl['landed'] column; the airborne "
            "part of the flight is found from the height alone",
            LogWarning,
            stacklevel=2,
        )
    else:
        land = drop_nan(land, ("landed",))
        ctrl["landed"] = resample(land, "landed", grid, hold=True)
    status = _topic(ulog, "vehicle_status", ("arming_state",), required=False)
    if status is not None:
        status = drop_nan(status, ("arming_state",))
        armed = (status.values["arming_state"] == ARMED_STATE).astype(float)
        tp = Topic(status.name, status.t, {"armed": armed})
        ctrl["armed"] = resample(tp, "armed", grid, hold=True)
        meta["source"]["armed_s"] = _armed_seconds(
            status.t, armed, float(ulog.last_timestamp - ulog.start_timestamp) / 1e6
        )
    hte = _topic(
        ulog, "hover_thrust_estimate", ("hover_thrust", "hover_thrust_var", "valid"), False
    )
    if hte is not None:
        ok = np.isfinite(hte.values["hover_thrust"]) & np.isfinite(hte.values["hover_thrust_var"])
        meta["px4_hover_thrust"] = {k: hte.values[k][ok].tolist() for k in hte.values}
        meta["px4_hover_thrust"]["t"] = hte.t[ok].tolist()
    command = np.column_stack([sp_euler, sp_thrust])
    return assemble_log(grid, pos, vel, euler, rates, command, motors, ctrl, meta)


def _armed_seconds(t: np.ndarray, armed: np.ndarray, end_s: float) -> float:
    """Seconds of the log with ``armed`` (held from each sample to the next, the last to
    ``end_s``)."""
    if len(t) == 0:
        return 0.0
    edges = np.r_[t, max(end_s, float(t[-1]))]
    return float(np.sum(np.diff(edges) * (armed > 0.5)))


def _attitude(tp: Topic, fields: tuple[str, ...], grid: np.ndarray, hold: bool = False):
    q = align_quaternions(np.column_stack([tp.values[f] for f in fields]))
    aligned = Topic(tp.name, tp.t, {f: q[:, i] for i, f in enumerate(fields)})
    qg = np.column_stack([resample(aligned, f, grid, hold=hold) for f in fields])
    if np.any(np.linalg.norm(qg, axis=1) < 0.5):
        raise LogFormatError(f"topic {tp.name}: quaternion of near-zero norm")
    return euler_zyx(ned_frd_to_aerolearn(quaternion_to_rotation(qg)))


def _source_meta(ulog: Any, path: str | Path, topics: dict[str, Topic]) -> dict[str, Any]:
    params = ulog.initial_parameters
    info = ulog.msg_info_dict
    out: dict[str, Any] = {
        "format": "ulog",
        "file": Path(path).name,
        "duration_s": (ulog.last_timestamp - ulog.start_timestamp) / 1e6,
        "topic_rate_hz": {
            n: float(1.0 / np.median(np.diff(tp.t))) for n, tp in topics.items() if len(tp.t) > 1
        },
    }
    for k in ("sys_name", "ver_sw", "sys_uuid"):
        if k in info and isinstance(info[k], str | int | float):
            out[k] = info[k]
    for k in ("MAV_TYPE", "SYS_AUTOSTART", "MPC_THR_HOVER"):
        if k in params:
            out[k] = float(params[k])
    return out
