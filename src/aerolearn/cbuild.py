"""Compile C sources into cached shared libraries (generated OCP code, the plant tick, shims).

The cache root is ``$AEROLEARN_CACHE`` when set, else ``~/.cache/aerolearn``; generated code never
lands in the working directory. Libraries are written under a temporary name and renamed into
place, so concurrent processes (Ray workers) never load a half-written file, and every build of
one cache entry holds that entry's lock (:func:`cache_lock`, an ``flock`` on ``<entry>.lock``), so
two processes compiling the same key into an empty cache compile it once and both load it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from aerolearn.atomic import file_lock
from aerolearn.errors import SolverError


def cache_root() -> Path:
    """Root directory of aerolearn's cache (created on demand)."""
    env = os.environ.get("AEROLEARN_CACHE")
    root = Path(env) if env else Path.home() / ".cache" / "aerolearn"
    root.mkdir(parents=True, exist_ok=True)
    return root


def cache_dir(kind: str, key: str = "") -> Path:
    """``<cache_root>/<kind>/<key>`` (created on demand)."""
    path = cache_root() / kind / key if key else cache_root() / kind
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextmanager
def cache_lock(entry: Path) -> Iterator[None]:
    """Hold the inter-process lock of the cache entry ``entry`` (a file or directory) for the
    block: ``<entry>.lock`` beside it, waited for while another process builds the entry."""
    with file_lock(entry.with_name(entry.name + ".lock")):
        yield


def c_compiler() -> str | None:
    """Path of ``gcc`` (or ``cc``), ``None`` when there is no C compiler."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_shared(
    sources: Sequence[Path],
    target: Path,
    flags: Sequence[str] = ("-O2",),
    include: Sequence[Path] = (),
    timeout_s: float = 300.0,
) -> Path:
    """Compile ``sources`` into the shared library ``target`` unless it exists; return ``target``.

    The compiler writes a temporary file that is renamed to ``target``, under ``target``'s
    :func:`cache_lock`: a process that waited for the lock finds the library built and reuses it.

    Raises
    ------
    SolverError
        when no compiler is found or the compiler fails (its first error lines are quoted).
    """
    if target.exists():
        return target
    cc = c_compiler()
    if cc is None:
        raise SolverError(f"{target.name}: no C compiler (gcc/cc) found on PATH")
    target.parent.mkdir(parents=True, exist_ok=True)
    with cache_lock(target):
        if target.exists():  # built by the process that held the lock before us
            return target
        return _compile(cc, sources, target, flags, include, timeout_s)


def _compile(
    cc: str,
    sources: Sequence[Path],
    target: Path,
    flags: Sequence[str],
    include: Sequence[Path],
    timeout_s: float,
) -> Path:
    tmp = target.with_name(f".{target.name}.{os.getpid()}")
    cmd = [cc, *flags, "-fPIC", "-shared"]
    for inc in include:
        cmd += ["-I", str(inc)]
    cmd += [*(str(s) for s in sources), "-o", str(tmp), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=timeout_s)
    except (subprocess.SubprocessError, OSError) as exc:
        raise SolverError(f"{target.name}: compiling failed: {exc}") from exc
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise SolverError(f"{target.name}: gcc failed: {proc.stderr[:500]}")
    os.replace(tmp, target)
    return target
