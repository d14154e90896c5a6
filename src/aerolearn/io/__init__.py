"""Flight logs from outside aerolearn: PX4 ULog files and a documented CSV/Parquet layout.

:func:`load_flight_log` picks the reader by the file's suffix (``.ulg``; ``.csv``; ``.parquet``;
``.npz`` is an aerolearn log) and returns a :class:`~aerolearn.log.Log` in aerolearn's frames on
one uniform time base. See ``docs/logs.md``.
"""

from __future__ import annotations

from pathlib import Path

from aerolearn.errors import LogFormatError
from aerolearn.io.tabular import read_table
from aerolearn.io.timebase import LogWarning
from aerolearn.io.ulog import read_ulog
from aerolearn.log import Log

__all__ = ["LogWarning", "load_flight_log"]


def load_flight_log(path: str | Path, rate_hz: float = 50.0) -> Log:
    """Load a flight log by suffix: ``.ulg`` (PX4), ``.csv``/``.parquet`` (table), ``.npz`` (aerolearn).

    ``rate_hz`` (Hz) is the rate of the common time base of ULog files; tables keep their own
    rows. Raises :class:`~aerolearn.errors.LogFormatError` for an unknown suffix or a bad log.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".ulg":
        return read_ulog(p, rate_hz=rate_hz)
    if suffix in (".csv", ".parquet"):
        return read_table(p)
    if suffix == ".npz":
        if not p.is_file():
            raise LogFormatError(f"{p}: no such file")
        return Log.load(p)
    raise LogFormatError(
        f"{p}: unknown log format {suffix!r} (expected .ulg, .csv, .parquet, .npz)"
    )
