"""Any aerolearn :class:`Log` as learning data: 12-states and ``[phi, theta, psi, F_z]`` commands.

:func:`learning_segments` is what the DNN dataset (:func:`aerolearn.tuning.data.dataset_from_log`)
and the GP prior (:func:`aerolearn.learning.from_log.learn_gp_prior`) read: the log resampled
onto a uniform rate (states linearly, commands held), the airborne part of a recorded flight, and
the pieces between gaps (``ctrl["gap"]``), non-finite samples or dropped measurements.

Learning from logs (``docs/learn-from-log.md``) needs the command that the chapter 5 and 6 models
take: attitude and collective thrust in newtons. A simulator log of a controller with
``command_kind = "attitude-thrust"`` has it as is. A recorded flight (ULog, CSV/Parquet table:
``command_kind = "attitude-thrust-normalized"``) has the attitude setpoint and a *normalized*
thrust ``T`` (0..1); it becomes newtons with the **linear thrust model**

``F_z = T F_max``,  ``F_max = m g / T_h``

where ``T_h`` is the normalized hover thrust. This assumes that the autopilot's normalized thrust
is proportional to the force (PX4 linearizes its thrust curve with ``THR_MDL_FAC`` for exactly this
purpose; with ``THR_MDL_FAC = 0`` and fixed-pitch propellers the force is closer to quadratic in the
motor command and ``F_max`` is only a local, hover-point slope). :class:`ThrustModel` says where
``m``, ``T_h`` or ``F_max`` come from; by default ``T_h`` is the least-squares fit of the logged
accelerometer over the airborne part (:func:`aerolearn.io.spans.hover_thrust_ls`), else the
autopilot's own estimate, else PX4's ``MPC_THR_HOVER`` parameter.

The thrust column used is ``ctrl["thrust"]`` (PX4's ``vehicle_thrust_setpoint``, the thrust the
rate controller applies) when present, else the attitude setpoint's thrust (``command[:, 3]``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from aerolearn.config import require
from aerolearn.errors import LogFormatError
from aerolearn.io.spans import airborne_span, hover_thrust_ls, resample_log
from aerolearn.io.timebase import LogWarning
from aerolearn.log import Log
from aerolearn.models.params import GRAVITY

#: command kind of simulator logs whose command is ``[phi, theta, psi, F_z]`` (rad, N)
NEWTON_KIND = "attitude-thrust"
#: command kind of recorded flights (:mod:`aerolearn.io`): normalized thrust
NORMALIZED_KIND = "attitude-thrust-normalized"


@dataclass(frozen=True)
class ThrustModel:
    """How a normalized thrust command becomes newtons: ``F_z = T max_thrust_N`` (linear).

    Attributes
    ----------
    mass_kg : take-off mass, kg (needed unless ``max_thrust_N`` is given; 0 = not given)
    hover_thrust : normalized hover thrust ``T_h`` (0 = from the log, see the module docstring)
    max_thrust_N : thrust at full command, N (0 = ``mass_kg g / hover_thrust``)
    """

    mass_kg: float = 0.0
    hover_thrust: float = 0.0
    max_thrust_N: float = 0.0

    def __post_init__(self) -> None:
        require(self.mass_kg >= 0, "mass_kg", "must be >= 0 (kg; 0 = not given)")
        require(0 <= self.hover_thrust <= 1, "hover_thrust", "must be in [0, 1] (0 = from the log)")
        require(self.max_thrust_N >= 0, "max_thrust_N", "must be >= 0 (N; 0 = from mass)")


def log_hover_thrust(log: Log, min_height_m: float = 0.15) -> tuple[float, str]:
    """The normalized hover thrust of a recorded flight and where it came from.

    In order: least squares of ``ctrl["acc_z"]`` on the thrust over the airborne part, the
    autopilot's estimate (``meta["px4_hover_thrust"]``, median of its valid samples), PX4's
    ``MPC_THR_HOVER`` (``meta["source"]``). Raises :class:`~aerolearn.errors.LogFormatError`
    naming what is missing when none is available.
    """
    thrust = _normalized_thrust(log)
    if "acc_z" in log.ctrl:
        try:
            i0, i1 = airborne_span(log, min_height_m)
            if i1 - i0 >= 10:
                return hover_thrust_ls(thrust[i0:i1], log.ctrl["acc_z"][i0:i1])[0], "acc_z fit"
        except LogFormatError:
            pass
    h = log.meta.get("px4_hover_thrust")
    if h and len(h.get("hover_thrust", ())):
        v = np.asarray(h["hover_thrust"], float)
        ok = np.asarray(h.get("valid", np.ones_like(v))) > 0.5
        v = v[ok] if ok.any() else v
        v = v[np.isfinite(v) & (v > 0)]
        if v.size:
            return float(np.median(v)), "autopilot estimate"
    src = log.meta.get("source", {})
    if float(src.get("MPC_THR_HOVER", 0) or 0) > 0:
        return float(src["MPC_THR_HOVER"]), "MPC_THR_HOVER"
    raise LogFormatError(
        "cannot find the hover thrust: the log has no airborne accelerometer data (ctrl acc_z), "
        "no hover-thrust estimate and no MPC_THR_HOVER; give ThrustModel.hover_thrust or "
        "max_thrust_N"
    )


def max_thrust(log: Log, model: ThrustModel) -> tuple[float, str]:
    """``F_max`` (N) of a recorded flight under ``model``, and a note on where it came from."""
    if model.max_thrust_N > 0:
        return model.max_thrust_N, "max_thrust_N given"
    if model.mass_kg <= 0:
        raise LogFormatError(
            "the log's thrust is normalized: converting it to newtons needs the vehicle's mass "
            "(ThrustModel.mass_kg, e.g. from --vehicle/--mass) or max_thrust_N"
        )
    if model.hover_thrust > 0:
        h, why = model.hover_thrust, "hover_thrust given"
    else:
        h, why = log_hover_thrust(log)
    return model.mass_kg * GRAVITY / h, f"m g / T_h with T_h = {h:.4f} ({why})"


def _normalized_thrust(log: Log) -> np.ndarray:
    return np.asarray(log.ctrl["thrust"] if "thrust" in log.ctrl else log.command[:, 3], float)


def attitude_thrust_commands(log: Log, model: ThrustModel | None = None) -> tuple[np.ndarray, str]:
    """The log's commands as ``[phi, theta, psi, F_z]`` (n, 4) (rad, N), and how they were made.

    Raises :class:`~aerolearn.errors.LogFormatError` for a command kind without attitude and
    thrust (e.g. ``actuators``: rotor speeds) or a normalized log without the data of
    :func:`max_thrust`.
    """
    kind = log.meta.get("command_kind")
    if log.command.ndim != 2 or log.command.shape[1] != 4:
        raise LogFormatError(f"the log's command has shape {log.command.shape}, expected (n, 4)")
    if kind == NEWTON_KIND:
        return np.asarray(log.command, float).copy(), "simulator command (N)"
    if kind == NORMALIZED_KIND:
        fmax, why = max_thrust(log, model or ThrustModel())
        cmd = np.column_stack([log.command[:, 0:3], _normalized_thrust(log) * fmax])
        src = "ctrl thrust" if "thrust" in log.ctrl else "attitude-setpoint thrust"
        return cmd, f"normalized {src} x F_max = {fmax:.3f} N ({why})"
    raise LogFormatError(
        f"the log's command kind is {kind!r}: learning needs attitude-thrust commands "
        f"({NEWTON_KIND!r} from the simulator or {NORMALIZED_KIND!r} from a flight log)"
    )


@dataclass(frozen=True)
class Segment:
    """A gap-free piece of a log on a uniform time base.

    Attributes
    ----------
    t : (n,) sample times, s
    state : (n, 12) ``[x, y, z, u, v, w, phi, theta, psi, p, q, r]`` (m, m/s body, rad, rad/s);
        yaw is unwrapped (continuous) within the segment
    command : (n, 4) ``[phi, theta, psi, F_z]`` (rad, N), applied from sample k to k + 1; the
        yaw command is taken within pi of the yaw
    """

    t: np.ndarray
    state: np.ndarray
    command: np.ndarray


@dataclass
class LearningData:
    """What :func:`learning_segments` returns: the segments and how they were made.

    Attributes
    ----------
    segments : the gap-free pieces, in time order
    rate_hz : their sample rate, Hz
    notes : plain-text remarks (thrust conversion, trimmed or dropped samples)
    """

    segments: list[Segment]
    rate_hz: float
    notes: list[str]


def learning_segments(
    log: Log,
    rate_hz: float = 50.0,
    thrust: ThrustModel | None = None,
    airborne: bool | None = None,
    use_meas: bool = False,
    min_samples: int = 2,
    min_height_m: float = 0.15,
) -> LearningData:
    """Split ``log`` into uniform-rate, gap-free :class:`Segment` s for learning.

    Parameters
    ----------
    log : any aerolearn log (simulator, or a flight log of :func:`aerolearn.io.load_flight_log`)
    rate_hz : sample rate of the segments, Hz (states interpolated linearly, commands held)
    thrust : how a normalized thrust becomes newtons (recorded flights; :class:`ThrustModel`)
    airborne : keep only the longest airborne part (:func:`aerolearn.io.spans.airborne_span`:
        not landed and above the start's height); None: when the log has a land detector
        column (``ctrl["landed"]``, a recorded flight), else keep every sample (a flight that
        starts in the air, as a simulator's does, has no ground part to cut)
    use_meas : the measurement (what a controller saw) instead of ``state`` (the true state of a
        simulator log; a recorded flight has the estimate in both)
    min_samples : segments shorter than this are dropped (a note says how many samples)
    min_height_m : height above the start that counts as airborne, m

    Raises
    ------
    LogFormatError
        naming what is missing: no attitude-thrust command, no thrust scale, no airborne part,
        no segment of ``min_samples`` samples.
    """
    if len(log) < 2:
        raise LogFormatError(f"the log has {len(log)} sample(s); learning needs at least 2")
    cmd, how = attitude_thrust_commands(log, thrust)
    notes = [f"commands: {how}"]
    src = log.meas if use_meas else log.state
    base = Log(
        t=log.t,
        state=np.asarray(src, float),
        meas=np.asarray(src, float),
        ref_pos=log.ref_pos,
        ref_vel=log.ref_vel,
        ref_yaw=log.ref_yaw,
        command=cmd,
        actuators=np.zeros((len(log), 0)),
        truth=np.zeros((len(log), 0)),
        estimate=np.zeros((len(log), 0)),
        ctrl={k: log.ctrl[k] for k in ("gap", "landed") if k in log.ctrl},
        meta=dict(log.meta),
    )
    rs = resample_log(base, rate_hz, hold_command=True)
    ok = np.all(np.isfinite(rs.state), axis=1) & np.all(np.isfinite(rs.command), axis=1)
    if "gap" in rs.ctrl:
        ok &= rs.ctrl["gap"] < 0.5
    # a sample whose source interval holds a non-finite value is not trusted either
    if not np.all(np.isfinite(src)):
        bad_t = log.t[~np.all(np.isfinite(src), axis=1)]
        idx = np.clip(np.searchsorted(rs.t, bad_t), 0, len(rs) - 1)
        ok[idx] = False
        ok[np.clip(idx - 1, 0, len(rs) - 1)] = False
    if airborne is None:
        airborne = "landed" in rs.ctrl
        if not airborne and log.meta.get("command_kind") == NORMALIZED_KIND:
            notes.append("no land-detector column (landed): every sample kept")
    if airborne:
        i0, i1 = airborne_span(rs, min_height_m)
        air = np.zeros(len(rs), bool)
        air[i0:i1] = True
        ok &= air
        notes.append(f"airborne part {rs.t[i0]:.2f}-{rs.t[i1 - 1]:.2f} s")
    edges = np.diff(np.r_[0, ok.astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    segs, dropped = [], 0
    for a, b in zip(starts, ends, strict=True):
        if b - a < min_samples:
            dropped += int(b - a)
            continue
        st, cm = rs.state[a:b].copy(), rs.command[a:b].copy()
        # yaw continuous within a segment; the yaw command within pi of the yaw
        st[:, 8] = np.unwrap(st[:, 8])
        cm[:, 2] = st[:, 8] + (cm[:, 2] - st[:, 8] + np.pi) % (2 * np.pi) - np.pi
        segs.append(Segment(rs.t[a:b].copy(), st, cm))
    n_gap = int(np.sum(~ok))
    if len(segs) > 1 or n_gap:
        notes.append(f"{len(segs)} segment(s); {n_gap} of {len(rs)} samples left out")
    if dropped:
        notes.append(f"{dropped} samples in segments shorter than {min_samples} dropped")
        warnings.warn(
            f"{dropped} samples lie in segments shorter than {min_samples} samples and are dropped",
            LogWarning,
            stacklevel=2,
        )
    if not segs:
        raise LogFormatError(
            f"no gap-free segment of {min_samples} samples ({min_samples / rate_hz:.2f} s at "
            f"{rate_hz:g} Hz) in the log ({int(ok.sum())} usable samples)"
        )
    return LearningData(segs, float(rate_hz), notes)
