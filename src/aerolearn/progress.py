"""Progress display: a tqdm bar on a terminal, plain periodic lines otherwise.

A tqdm bar redraws itself with carriage returns, which fills a CI log or a file redirect with
hundreds of partial lines. :func:`progress_bar` gives a tqdm bar only when the stream is a
terminal; otherwise a :class:`PlainProgress` that prints one ordinary line at most every
``interval_s`` seconds of wall time and a last line when it is closed. ``AEROLEARN_PROGRESS=bar``
or ``=plain`` forces one or the other.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

#: seconds of wall time between two plain progress lines
DEFAULT_INTERVAL_S = 10.0


class PlainProgress:
    """Progress as plain lines: ``desc: n/total unit (p %)``, at most one per ``interval_s`` (s).

    Has the part of tqdm's interface aerolearn uses: ``n``, ``update``, ``close`` and use as a
    context manager. Nothing is printed when ``disable`` is true.
    """

    def __init__(
        self,
        total: float | None,
        desc: str = "",
        unit: str = "it",
        initial: float = 0,
        disable: bool = False,
        stream: TextIO | None = None,
        interval_s: float = DEFAULT_INTERVAL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.total, self.desc, self.unit = total, desc, unit
        self.n = initial
        self.disable = disable
        self.stream = stream
        self.interval_s = interval_s
        self.clock = clock
        self._last = clock()
        self._closed = False
        self._printed_n: float | None = None

    def _line(self) -> str:
        head = f"{self.desc}: " if self.desc else ""
        if self.total:
            pct = 100.0 * self.n / self.total
            return f"{head}{self.n:g}/{self.total:g} {self.unit} ({pct:.0f} %)"
        return f"{head}{self.n:g} {self.unit}"

    def _print(self) -> None:
        stream = self.stream or sys.stderr
        print(self._line(), file=stream, flush=True)
        self._printed_n = self.n

    def update(self, k: float = 1) -> None:
        """Advance by ``k``; print a line if ``interval_s`` has passed since the last one."""
        self.n += k
        if self.disable:
            return
        now = self.clock()
        if now - self._last >= self.interval_s:
            self._last = now
            self._print()

    def close(self) -> None:
        """Print the final count (once), unless it was just printed."""
        if self._closed:
            return
        self._closed = True
        if not self.disable and self._printed_n != self.n:
            self._print()

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def progress_bar(
    total: float | None,
    desc: str = "",
    unit: str = "it",
    initial: float = 0,
    disable: bool = False,
    leave: bool = True,
    stream: TextIO | None = None,
) -> Any:
    """A tqdm bar if ``stream`` (default stderr) is a terminal, else a :class:`PlainProgress`.

    ``total``, ``initial`` in ``unit``; ``leave``: keep the finished bar on screen (tqdm only).
    """
    out = stream or sys.stderr
    mode = os.environ.get("AEROLEARN_PROGRESS", "").lower()
    if mode == "bar" or (mode != "plain" and _is_terminal(out)):
        from tqdm.auto import tqdm

        return tqdm(
            total=total,
            desc=desc,
            unit=unit,
            initial=initial,
            disable=disable,
            leave=leave,
            file=out,
        )
    return PlainProgress(total, desc=desc, unit=unit, initial=initial, disable=disable, stream=out)
