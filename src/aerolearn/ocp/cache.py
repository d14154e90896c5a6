"""Cache directory for generated and compiled solver code, keyed by a hash of the problem.

The root is ``$AEROLEARN_CACHE`` when set, else ``~/.cache/aerolearn``; generated code never lands
in the working directory.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import casadi as ca

from aerolearn.errors import SolverError


def cache_root() -> Path:
    """Root directory of aerolearn's cache (created on demand)."""
    env = os.environ.get("AEROLEARN_CACHE")
    root = Path(env) if env else Path.home() / ".cache" / "aerolearn"
    root.mkdir(parents=True, exist_ok=True)
    return root


def cache_dir(kind: str, key: str) -> Path:
    """``<cache_root>/<kind>/<key>`` (created on demand)."""
    path = cache_root() / kind / key
    path.mkdir(parents=True, exist_ok=True)
    return path


def compiled_function(fun: ca.Function, key: str, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Code-generate ``fun`` to C, compile it with gcc and load it; reuse the cached library.

    Parameters
    ----------
    fun : CasADi function (SX or MX without plugins)
    key : hash identifying ``fun`` (the library is ``<cache>/casadi/<key>/<name>.so``)
    flags : compiler flags
    """
    directory = cache_dir("casadi", key)
    lib = directory / f"{fun.name()}.so"
    if not lib.exists():
        compiler = shutil.which("gcc") or shutil.which("cc")
        if compiler is None:
            raise SolverError("compiled_function: no C compiler (gcc/cc) found on PATH")
        src = f"{fun.name()}.c"
        gen = ca.CodeGenerator(src, {"with_header": False})
        gen.add(fun)
        gen.generate(str(directory) + os.sep)
        tmp = directory / f"{fun.name()}.{os.getpid()}.so"
        cmd = [compiler, *flags, "-fPIC", "-shared", str(directory / src), "-o", str(tmp), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise SolverError(
                f"compiled_function: gcc failed for {fun.name()}: {proc.stderr[:500]}"
            )
        tmp.replace(lib)
    return ca.external(fun.name(), str(lib))
