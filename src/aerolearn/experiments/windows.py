"""The evaluation window every run metric takes, and the tolerances the metrics share.

A metric's optional ``window = (t0, t1)`` in s selects the rows of a log with ``t0 <= t < t1``
(``None``: the whole run); results are plain Python floats, ready for JSON."""

from __future__ import annotations

from typing import Any

from aerolearn.errors import ConfigError
from aerolearn.log import Log

Window = tuple[float, float] | None


#: default tolerance of :func:`~aerolearn.experiments.metrics.constraint_violations` (in the command's units)
BOUND_TOL = 1e-6


#: a report's notes warn when an estimate sits at a bound for more than this fraction of a flight
AT_BOUND_WARN = 0.05


#: status codes of :class:`aerolearn.ocp.info.SolveStatus` whose solution may be applied
_OK_CODES = (0.0, 1.0)


def _select(log: Log, window: Window) -> Log:
    if window is None:
        sub = log
    else:
        try:
            t0, t1 = (float(v) for v in window)
        except (TypeError, ValueError):
            raise ConfigError(f"window: expected (t0, t1) in s, got {window!r}") from None
        if not t0 < t1:
            raise ConfigError(f"window: need t0 < t1, got ({t0}, {t1})")
        sub = log.window(t0, t1)
    if len(sub) == 0:
        raise ConfigError(f"window: no log samples in {window!r}")
    return sub


def _f(x: Any) -> float:
    return float(x)
