"""A documented table layout (CSV or Parquet) for flight logs from any autopilot.

One row per sample, one named column per quantity, already in aerolearn's frames (world x, y, z
with z up; body x forward, y left, z along the thrust; ZYX Euler angles) and SI units. The rows
are the time base: ``t`` must increase strictly (duplicated or decreasing times are errors, long
gaps are warned about and flagged in ``ctrl["gap"]``) and no value may be NaN.

==============================  ======  ===================================================
column                          unit    meaning
==============================  ======  ===================================================
``t``                           s       sample time
``x``, ``y``, ``z``             m       position (world, z up)
``vx``, ``vy``, ``vz``          m/s     velocity (world)
``phi``, ``theta``, ``psi``     rad     attitude, ZYX Euler angles
``p``, ``q``, ``r``             rad/s   body rates
``thrust``                      \\-     collective thrust command, normalized (0 = none, 1 = full)
``cmd_phi``, ``cmd_theta``,     rad     attitude setpoint
``cmd_psi``
``cmd_thrust``                  \\-     thrust of the attitude setpoint, normalized
*optional* ``acc_x``,           m/s²    body specific force (accelerometer, gravity included:
``acc_y``, ``acc_z``                    about ``+9.81`` on ``acc_z`` at rest)
*optional* ``motor_1`` ...      \\-     normalized motor commands (as many as the vehicle has)
*optional* ``landed``           \\-     1 on the ground, 0 airborne
*optional* ``hover_thrust_ref`` \\-     the autopilot's own hover-thrust estimate, normalized
==============================  ======  ===================================================

Columns not listed here are an error (a typo would otherwise be dropped silently).
:func:`write_table` writes a :class:`~aerolearn.log.Log` in this layout (e.g. a converted
ULog), :func:`read_table` reads it back. Parquet needs ``pyarrow`` (``pip install aerolearn[logs]``).

**The learning dataset's variant** (:data:`DATASET_COLUMNS`, read and written by
:func:`aerolearn.tuning.data.load_table` and :meth:`aerolearn.tuning.data.FlightDataset.to_table`)
uses the same names for the same quantities and the same reader and writer
(:func:`read_columns`, :func:`write_columns`), with what the DNN's dataset holds instead of what an
autopilot logs: one row per sample at the dataset's rate (no ``t`` needed), body-frame velocities
``u``, ``v``, ``w`` (m/s) instead of ``vx``, ``vy``, ``vz``, and ``cmd_thrust`` in **newtons**
(the thrust applied from this sample to the next; no normalized ``thrust``), with an optional
integer ``flight`` column separating flights (rows of one flight consecutive). Extra columns are
ignored there (a dataset table may carry the flight-log columns beside its own).

==============================  ======  ===================================================
dataset column                  unit    meaning
==============================  ======  ===================================================
*optional* ``flight``           \\-     flight index (integer)
*optional* ``t``                s       time since the flight's start (written, not read)
``x``, ``y``, ``z``             m       position (world, z up)
``u``, ``v``, ``w``             m/s     velocity (body)
``phi`` ... ``r``               rad,    attitude and body rates, as above
                                rad/s
``cmd_phi`` ... ``cmd_psi``     rad     attitude command applied from this sample to the next
``cmd_thrust``                  N       thrust command applied from this sample to the next
==============================  ======  ===================================================
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.errors import LogFormatError
from aerolearn.io.timebase import assemble_log, check_timestamps, gap_mask
from aerolearn.log import Log
from aerolearn.models.dynamics import body_to_world_velocity

#: position columns of both layouts (m, world, z up)
POSITION_COLUMNS = ("x", "y", "z")
#: attitude (ZYX Euler angles, rad) and body-rate (rad/s) columns of both layouts
ATTITUDE_RATE_COLUMNS = ("phi", "theta", "psi", "p", "q", "r")
#: attitude-command columns of both layouts (rad)
ATTITUDE_COMMAND_COLUMNS = ("cmd_phi", "cmd_theta", "cmd_psi")
#: required columns of the flight-log layout, in the order :func:`write_table` writes them
REQUIRED_COLUMNS = (
    "t",
    *POSITION_COLUMNS,
    "vx",
    "vy",
    "vz",
    *ATTITUDE_RATE_COLUMNS,
    "thrust",
    *ATTITUDE_COMMAND_COLUMNS,
    "cmd_thrust",
)
#: optional columns of the flight-log layout (besides ``motor_<i>``, i = 1, 2, ...)
OPTIONAL_COLUMNS = ("acc_x", "acc_y", "acc_z", "landed", "hover_thrust_ref")
#: state columns of the dataset variant, in the order of the 12-state (m, m/s body, rad, rad/s)
DATASET_STATE_COLUMNS = (*POSITION_COLUMNS, "u", "v", "w", *ATTITUDE_RATE_COLUMNS)
#: command columns of the dataset variant (rad, rad, rad, N)
DATASET_COMMAND_COLUMNS = (*ATTITUDE_COMMAND_COLUMNS, "cmd_thrust")
#: every required column of the dataset variant
DATASET_COLUMNS = DATASET_STATE_COLUMNS + DATASET_COMMAND_COLUMNS
_MOTOR = re.compile(r"^motor_(\d+)$")


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise LogFormatError(f"{path}: empty file (expected a header row)")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise LogFormatError(
                f"{path}: row {i + 2} has {len(row)} values, the header has {len(header)} "
                "(a truncated file?)"
            )
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        try:
            out[name] = np.array([float(r[j]) if r[j].strip() else np.nan for r in body])
        except ValueError as exc:
            raise LogFormatError(f"{path}: column {name}: not a number ({exc})") from None
    return out


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    try:
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise LogFormatError(
            "reading Parquet needs pyarrow: pip install 'aerolearn[logs]' (or use CSV)"
        ) from exc
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises its own error types on bad files
        raise LogFormatError(f"{path}: pyarrow cannot read it: {exc}") from exc
    return {
        name: np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)
        for name in table.column_names
    }


def read_columns(path: str | Path) -> dict[str, np.ndarray]:
    """The named columns of a CSV (header row) or Parquet table, as float arrays.

    An empty CSV cell reads as NaN. Raises :class:`~aerolearn.errors.LogFormatError` for a
    missing file, a row whose length differs from the header's, or a value that is not a number
    (naming the column). The layouts' own checks are the callers'.
    """
    p = Path(path)
    if not p.is_file():
        raise LogFormatError(f"{p}: no such file")
    return _read_parquet(p) if p.suffix.lower() == ".parquet" else _read_csv(p)


def write_columns(path: str | Path, cols: dict[str, np.ndarray]) -> Path:
    """Write named columns as CSV (header row, every value as Python's shortest round-tripping
    ``repr``) or Parquet (a ``.parquet`` path; needs ``pyarrow``), atomically; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.suffix.lower() == ".parquet":
        try:
            import pyarrow as pa  # optional heavy dependency
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise LogFormatError(
                "writing Parquet needs pyarrow: pip install 'aerolearn[logs]'"
            ) from exc
        table = pa.table({k: np.asarray(v, dtype=float) for k, v in cols.items()})
        with atomic_open(p, "wb") as fh:
            pq.write_table(table, fh)
        return p
    with atomic_open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in np.column_stack(list(cols.values())):
            w.writerow([repr(float(v)) for v in row])
    return p


def read_table(path: str | Path, gap_factor: float = 5.0, min_gap_s: float = 0.25) -> Log:
    """Read a CSV or Parquet flight log in the layout of this module into a :class:`Log`.

    ``gap_factor``, ``min_gap_s``: see :func:`aerolearn.io.timebase.check_timestamps` (s).
    Raises :class:`~aerolearn.errors.LogFormatError` naming the column for a missing or unknown
    column, a NaN, or bad times.
    """
    p = Path(path)
    cols = read_columns(p)
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        raise LogFormatError(f"{p}: missing column(s) {', '.join(missing)}")
    unknown = [
        c for c in cols if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS and not _MOTOR.match(c)
    ]
    if unknown:
        raise LogFormatError(f"{p}: unknown column(s) {', '.join(unknown)} (see docs/logs.md)")
    for name, v in cols.items():
        bad = ~np.isfinite(v)
        if bad.any():
            raise LogFormatError(
                f"{p}: column {name}: {int(bad.sum())} missing or non-finite value(s) "
                f"(first at data row {int(np.argmax(bad)) + 1})"
            )
    t = cols["t"]
    gaps = check_timestamps(f"{p.name} (column t)", t, gap_factor, min_gap_s)
    motors = sorted((int(m.group(1)), c) for c in cols if (m := _MOTOR.match(c)))
    actuators = np.column_stack([cols[c] for _, c in motors]) if motors else np.zeros((len(t), 0))
    ctrl = {"thrust": cols["thrust"], "gap": gap_mask(t, gaps)}
    for c in ("acc_x", "acc_y", "acc_z", "landed"):
        if c in cols:
            ctrl[c] = cols[c]
    meta: dict = {
        "experiment": "flight-log",
        "label": p.stem,
        "vehicle": "table",
        "rates": {"log_hz": float(1.0 / np.median(np.diff(t)))},
        "source": {"format": p.suffix.lower().lstrip("."), "file": p.name},
        "actuator_units": "normalized 0..1",
    }
    if "hover_thrust_ref" in cols:
        meta["px4_hover_thrust"] = {
            "t": t.tolist(),
            "hover_thrust": cols["hover_thrust_ref"].tolist(),
            "valid": [1.0] * len(t),
        }
    return assemble_log(
        t,
        np.column_stack([cols["x"], cols["y"], cols["z"]]),
        np.column_stack([cols["vx"], cols["vy"], cols["vz"]]),
        np.column_stack([cols["phi"], cols["theta"], cols["psi"]]),
        np.column_stack([cols["p"], cols["q"], cols["r"]]),
        np.column_stack([cols["cmd_phi"], cols["cmd_theta"], cols["cmd_psi"], cols["cmd_thrust"]]),
        actuators,
        ctrl,
        meta,
    )


def log_columns(log: Log, max_thrust_N: float | None = None) -> dict[str, np.ndarray]:
    """The columns of the table layout for a flight :class:`Log` (as read by this package).

    A simulator log (``command_kind = "attitude-thrust"``, thrust in N) is written as a flight
    log with the normalized thrust ``F_z / max_thrust_N`` (N) in ``thrust`` and ``cmd_thrust``,
    and ``hover_thrust_ref = m g / max_thrust_N`` when its meta has the weight
    (``meta["hover_thrust"]``, N); ``max_thrust_N`` is then required.
    """
    sim = log.meta.get("command_kind") == "attitude-thrust" and "thrust" not in log.ctrl
    if sim and not (max_thrust_N and max_thrust_N > 0):
        raise LogFormatError(
            "a simulator log's thrust is in N: writing it as a flight table needs max_thrust_N "
            "(e.g. n_rotors KF omega_max^2 of the vehicle)"
        )

    s = log.state
    v_world = body_to_world_velocity(s)
    cols: dict[str, np.ndarray] = {"t": log.t}
    for i, k in enumerate(POSITION_COLUMNS):
        cols[k] = s[:, i]
    for i, k in enumerate(("vx", "vy", "vz")):
        cols[k] = v_world[:, i]
    for i, k in enumerate(ATTITUDE_RATE_COLUMNS):
        cols[k] = s[:, 6 + i]
    command = np.array(log.command, dtype=float)
    if sim:
        command[:, 3] /= max_thrust_N
        cols["thrust"] = command[:, 3].copy()
    else:
        cols["thrust"] = log.ctrl["thrust"]
    for i, k in enumerate((*ATTITUDE_COMMAND_COLUMNS, "cmd_thrust")):
        cols[k] = command[:, i]
    for k in ("acc_x", "acc_y", "acc_z", "landed"):
        if k in log.ctrl:
            cols[k] = log.ctrl[k]
    if not sim:
        for i in range(log.actuators.shape[1]):
            cols[f"motor_{i + 1}"] = log.actuators[:, i]
    elif float(log.meta.get("hover_thrust", 0) or 0) > 0:
        assert max_thrust_N is not None  # a simulator log: checked above
        cols["hover_thrust_ref"] = np.full(len(log), float(log.meta["hover_thrust"]) / max_thrust_N)
    return cols


def write_table(log: Log, path: str | Path, max_thrust_N: float | None = None) -> Path:
    """Write ``log`` in this module's layout as CSV (or Parquet for a ``.parquet`` path).

    ``max_thrust_N`` (N): for a simulator log, see :func:`log_columns`.
    """
    return write_columns(path, log_columns(log, max_thrust_N))
