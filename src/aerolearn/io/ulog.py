"""Read a PX4 ULog flight log (with pyulog) into an aerolearn :class:`~aerolearn.sim.log.Log`.

The state topics (``vehicle_local_position``, ``vehicle_attitude``, ``vehicle_angular_velocity``,
``vehicle_acceleration``) and the command topics (``vehicle_thrust_setpoint``,
``vehicle_attitude_setpoint``, ``actuator_motors``) are required; each is checked
(:func:`aerolearn.io.timebase.check_timestamps`), converted from NED/FRD to aerolearn's frames
(:mod:`aerolearn.io.frames`) and resampled onto one uniform time base over the span all of them
cover. ``vehicle_land_detected`` and ``hover_thrust_estimate`` are read when present. Times are
seconds since the log's start (the ULog header's timestamp), taken from each message's
``timestamp`` field. See ``docs/logs.md`` for the field-by-field mapping.
"""

from __future__ import annotations

import struct
import warnings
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
from aerolearn.sim.log import Log

#: topics carrying the state, with the fields read from each
STATE_TOPICS: dict[str, tuple[str, ...]] = {
    "vehicle_local_position": ("x", "y", "z", "vx", "vy", "vz"),
    "vehicle_attitude": ("q[0]", "q[1]", "q[2]", "q[3]"),
    "vehicle_angular_velocity": ("xyz[0]", "xyz[1]", "xyz[2]"),
    "vehicle_acceleration": ("xyz[0]", "xyz[1]", "xyz[2]"),
}
#: topics carrying the commands, with the fields read from each (motors: see :func:`read_ulog`)
COMMAND_TOPICS: dict[str, tuple[str, ...]] = {
    "vehicle_thrust_setpoint": ("xyz[0]", "xyz[1]", "xyz[2]"),
    "vehicle_attitude_setpoint": ("q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]", "thrust_body[2]"),
    "actuator_motors": ("control[0]",),
}
#: topics read when present
OPTIONAL_TOPICS = ("vehicle_land_detected", "hover_thrust_estimate")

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


def _topic(ulog: Any, name: str, fields: tuple[str, ...], required: bool = True) -> Topic | None:
    try:
        ds = ulog.get_dataset(name, 0)
    except (KeyError, IndexError, ValueError):
        if required:
            have = sorted({d.name for d in ulog.data_list})
            raise LogFormatError(
                f"the log lacks the required topic {name} (it has {len(have)} topics)"
            ) from None
        return None
    t = (ds.data["timestamp"].astype(np.int64) - np.int64(ulog.start_timestamp)) / 1e6
    missing = [f for f in fields if f not in ds.data]
    if missing:
        raise LogFormatError(f"topic {name}: missing field(s) {', '.join(missing)}")
    values = {f: ds.data[f].astype(float) for f in fields}
    return Topic(name, t, values)


def _motor_fields(ulog: Any) -> tuple[str, ...]:
    data = ulog.get_dataset("actuator_motors", 0).data
    fields = []
    for i in range(16):
        f = f"control[{i}]"
        if f not in data or np.all(np.isnan(data[f])):
            break
        fields.append(f)
    if not fields:
        raise LogFormatError("topic actuator_motors: no motor has a finite command")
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
        ``vehicle_attitude_setpoint``, ``actuators`` (normalized motor commands of
        ``actuator_motors``, PX4's motor order) and ``ctrl`` columns ``thrust`` (normalized
        collective thrust of ``vehicle_thrust_setpoint``), ``acc_x``, ``acc_y``, ``acc_z``
        (body specific force, m/s²), ``gap`` and, when logged, ``landed`` (0/1). PX4's
        hover-thrust estimate, when logged, is in ``meta["px4_hover_thrust"]``.

    Raises
    ------
    LogFormatError
        a truncated or corrupt file, a missing topic or field, bad timestamps.
    """
    ulog = _ulog(path)
    wanted = {**STATE_TOPICS, **COMMAND_TOPICS}
    topics: dict[str, Topic] = {}
    for name, fields in wanted.items():
        if name == "actuator_motors":
            _topic(ulog, name, fields)  # raises if missing
            fields = _motor_fields(ulog)
        tp = _topic(ulog, name, fields)
        assert tp is not None
        topics[name] = drop_nan(tp, fields)
    gaps: list[tuple[float, float]] = []
    for tp in topics.values():
        gaps += check_timestamps(tp.name, tp.t, gap_factor, min_gap_s)
    grid = common_grid(list(topics.values()), rate_hz)

    lp = topics["vehicle_local_position"]
    pos = flip_vector(np.column_stack([resample(lp, f, grid) for f in ("x", "y", "z")]))
    vel = flip_vector(np.column_stack([resample(lp, f, grid) for f in ("vx", "vy", "vz")]))
    euler = _attitude(topics["vehicle_attitude"], ("q[0]", "q[1]", "q[2]", "q[3]"), grid)
    av = topics["vehicle_angular_velocity"]
    rates = flip_vector(np.column_stack([resample(av, f"xyz[{i}]", grid) for i in range(3)]))
    va = topics["vehicle_acceleration"]
    acc = flip_vector(np.column_stack([resample(va, f"xyz[{i}]", grid) for i in range(3)]))
    ts = topics["vehicle_thrust_setpoint"]
    thrust = -resample(ts, "xyz[2]", grid, hold=True)
    sp = topics["vehicle_attitude_setpoint"]
    sp_euler = _attitude(sp, ("q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]"), grid, hold=True)
    sp_thrust = -resample(sp, "thrust_body[2]", grid, hold=True)
    am = topics["actuator_motors"]
    motors = np.column_stack([resample(am, f, grid, hold=True) for f in am.values])

    ctrl = {
        "thrust": thrust,
        "acc_x": acc[:, 0],
        "acc_y": acc[:, 1],
        "acc_z": acc[:, 2],
        "gap": gap_mask(grid, gaps),
    }
    meta: dict[str, Any] = {
        "experiment": "flight-log",
        "label": Path(path).stem,
        "vehicle": "px4",
        "rates": {"log_hz": float(rate_hz)},
        "source": _source_meta(ulog, path, topics),
        "actuator_units": "normalized 0..1, PX4 motor order",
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
    hte = _topic(
        ulog, "hover_thrust_estimate", ("hover_thrust", "hover_thrust_var", "valid"), False
    )
    if hte is not None:
        ok = np.isfinite(hte.values["hover_thrust"]) & np.isfinite(hte.values["hover_thrust_var"])
        meta["px4_hover_thrust"] = {k: hte.values[k][ok].tolist() for k in hte.values}
        meta["px4_hover_thrust"]["t"] = hte.t[ok].tolist()
    command = np.column_stack([sp_euler, sp_thrust])
    return assemble_log(grid, pos, vel, euler, rates, command, motors, ctrl, meta)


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
