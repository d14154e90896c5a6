"""Cache of generated and compiled solver code, keyed by a hash of the problem.

The directories, the compiler call and the per-entry inter-process lock are
:mod:`aerolearn.cbuild`'s; this module adds the CasADi code generation (under the entry's lock, so
two processes never write one entry's C file at once).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from aerolearn.atomic import write_text
from aerolearn.cbuild import cache_dir, cache_lock, cache_root, compile_shared

__all__ = ["cache_dir", "cache_lock", "cache_root", "compiled_function", "compiled_library"]


def compiled_library(fun: ca.Function, key: str, flags: tuple[str, ...] = ("-O2",)) -> Path:
    """Code-generate ``fun`` to C and compile it with gcc, unless cached; return the library.

    Parameters
    ----------
    fun : CasADi function (SX or MX without plugins)
    key : hash identifying ``fun`` (the library is ``<cache>/casadi/<key>/<name>.so``)
    flags : compiler flags
    """
    directory = cache_dir("casadi", key)
    lib = directory / f"{fun.name()}.so"
    if lib.exists():
        return lib
    with cache_lock(directory):  # one process generates and compiles; the others wait and reuse
        if not lib.exists():
            src = f"{fun.name()}.c"
            gen = ca.CodeGenerator(src, {"with_header": False})
            gen.add(fun)
            write_text(directory / src, gen.dump())
            compile_shared([directory / src], lib, flags)
    return lib


def compiled_function(fun: ca.Function, key: str, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Code-generate ``fun`` to C, compile it with gcc and load it; reuse the cached library.

    Parameters
    ----------
    fun : CasADi function (SX or MX without plugins)
    key : hash identifying ``fun`` (the library is ``<cache>/casadi/<key>/<name>.so``)
    flags : compiler flags
    """
    return ca.external(fun.name(), str(compiled_library(fun, key, flags)))
