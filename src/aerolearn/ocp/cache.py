"""Cache of generated and compiled solver code, keyed by a hash of the problem.

The directories and the compiler call are :mod:`aerolearn.cbuild`'s; this module adds the CasADi
code generation.
"""

from __future__ import annotations

import os

import casadi as ca

from aerolearn.cbuild import cache_dir, cache_root, compile_shared

__all__ = ["cache_dir", "cache_root", "compiled_function"]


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
        src = f"{fun.name()}.c"
        gen = ca.CodeGenerator(src, {"with_header": False})
        gen.add(fun)
        gen.generate(str(directory) + os.sep)
        compile_shared([directory / src], lib, flags)
    return ca.external(fun.name(), str(lib))
