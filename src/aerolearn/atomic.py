"""Atomic artefact writes and inter-process file locks: the one place aerolearn writes files.

Every artefact (``metrics.json``, ``report.md``, figures, logs, checkpoints, TOML outputs) is
written through :func:`atomic_open` (or :func:`write_text` / :func:`write_bytes`): into a
temporary file beside the target, flushed to disk, then renamed over the target with
:func:`os.replace`. A reader sees the old file or the new one, never a torn one; an interrupted or
failed write leaves the old file and no temporary behind. A full disk (``ENOSPC``, ``EDQUOT``)
becomes a :class:`~aerolearn.errors.DiskFullError` naming the file.

:func:`file_lock` is an advisory ``fcntl.flock`` lock on a lock file, released by the kernel when
its holder ends (no stale locks): the solver cache serializes compiles of one key with it, and a
run holds its output directory with it.

:func:`jsonable` turns a result (NumPy scalars and arrays, tuples, non-finite floats) into what
:func:`json.dumps` writes as standard JSON, for the JSON artefacts written here.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from aerolearn.errors import DiskFullError, OutputBusyError

__all__ = ["atomic_open", "file_lock", "jsonable", "write_bytes", "write_text"]

_FULL = {errno.ENOSPC, errno.EDQUOT}


def _disk_full(exc: BaseException, path: Path) -> DiskFullError | None:
    if isinstance(exc, OSError) and exc.errno in _FULL:
        return DiskFullError(
            f"cannot write {path}: no space left on the device ({errno.errorcode[exc.errno]}); "
            "the previous file, if any, is unchanged"
        )
    return None


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; rename it to ``path`` on success.

    Parameters
    ----------
    path : the artefact (its directory is created on demand)
    mode : ``"w"`` (text, UTF-8 unless ``encoding`` is given) or ``"wb"``
    kwargs : passed to :func:`open` (``newline``, ``encoding``)

    Raises
    ------
    DiskFullError
        when the file system is full; ``path`` keeps its previous content.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise (_disk_full(exc, p) or exc) from None
    tmp = p.with_name(f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    if "b" not in mode:
        kwargs.setdefault("encoding", "utf-8")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with open(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        full = _disk_full(exc, p)
        if full is not None:
            raise full from None
        raise


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_open(path, "wb") as fh:
        fh.write(data)
    return Path(path)


@contextlib.contextmanager
def file_lock(path: str | Path, *, blocking: bool = True, holder: str = "") -> Iterator[Path]:
    """Hold an exclusive ``flock`` on the lock file ``path`` (created on demand) for the block.

    Parameters
    ----------
    path : the lock file; it is left in place (removing it would race with a waiting process)
    blocking : wait for the lock; else refuse at once with :class:`OutputBusyError`, naming the
        process id the holder wrote into the file
    holder : what holds the lock, for the refusal's message (e.g. ``"the output directory runs/x"``)
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(p, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            other = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise OutputBusyError(
                f"{holder or p} is in use by another aerolearn process (pid {other}); "
                "wait for it to finish or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        try:
            yield p
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def jsonable(x: Any) -> Any:
    """``x`` with every part standard JSON can hold: mappings with string keys, lists, plain numbers.

    Dicts become dicts with ``str`` keys, lists and tuples lists, NumPy scalars and arrays Python
    numbers and (nested) lists, and a non-finite float ``None`` (JSON has no NaN or infinity);
    anything else is returned as it is. Units are those of ``x``.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
