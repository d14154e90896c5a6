"""What the fuzz targets exercise, shared with the regression tests of the crashes they found.

``config_bytes`` feeds bytes to the TOML config loader as a user's ``--config`` file for an
experiment (:func:`aerolearn.experiments.run.resolve_config`); ``log_bytes`` feeds them to
:meth:`aerolearn.log.Log.load` as a saved log. Both may only raise
:class:`~aerolearn.errors.AerolearnError` (documented errors); anything else is a crash.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

EXPERIMENTS = ("pid/circle", "nmhe/payload-drop", "slflc/mass-variation", "nmhe/cascade-square")
_TMP = Path(tempfile.mkdtemp(prefix="aerolearn-fuzz-"))


def _write(data: bytes, suffix: str) -> Path:
    p = _TMP / f"input-{os.getpid()}{suffix}"
    p.write_bytes(data)
    return p


def config_bytes(data: bytes, experiment: str | None = None) -> None:
    """Resolve experiment configurations from ``data`` as a TOML override file."""
    from aerolearn.errors import AerolearnError
    from aerolearn.experiments.run import resolve_config

    path = _write(data, ".toml")
    names = [experiment] if experiment else list(EXPERIMENTS)
    if not experiment and data:
        names = [EXPERIMENTS[data[0] % len(EXPERIMENTS)]]
    for name in names:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                resolve_config(name, path)
        except AerolearnError:
            pass


def log_bytes(data: bytes) -> None:
    """Load ``data`` as a saved run log."""
    from aerolearn.errors import AerolearnError
    from aerolearn.log import Log

    path = _write(data, ".npz")
    try:
        log = Log.load(path)
    except AerolearnError:
        return
    len(log)  # a loaded log is whole
    log.window(0.0, 1.0)
