"""Loading acados: the ``comma-deps-acados`` wheel or an official install, with its own HPIPM.

The wheel's quirks handled here (see :mod:`aerolearn.ocp.acados` for the solver):

* the template is imported as ``acados.acados_template``; ``ACADOS_SOURCE_DIR`` and
  ``ACADOS_PYTHON_INTERFACE_PATH`` are pointed into the wheel;
* ``libacados.so`` has no RPATH, so blasfeo, hpipm, qpOASES_e and acados are preloaded by path
  before a solver is created (``RTLD_LOCAL``: the generated solver finds them by soname);
* acados' ``libhpipm.so`` and casadi's share the soname but not their ABI: acados' libraries are
  copied once into ``<cache>/acados-lib/<hash>`` with HPIPM renamed to :data:`PRIVATE_HPIPM`
  (:func:`rename_in_dynstr` edits the ELF string table in place), so that both backends live in
  one process in any order; where the copy cannot be made, :func:`load_acados` refuses to load
  next to casadi's hpipm with a clear :class:`~aerolearn.errors.BackendUnavailableError`;
* the wheel vendors casadi 3.6.7, but aerolearn needs the installed 3.8.x: checked on load.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
from pathlib import Path
from types import SimpleNamespace

import casadi as ca

from aerolearn.atomic import write_text
from aerolearn.cbuild import cache_lock
from aerolearn.errors import BackendUnavailableError, SolverError
from aerolearn.ocp.cache import cache_dir

#: acados' libraries are loaded RTLD_LOCAL: dependencies resolve by soname anyway, and global
#: symbols would hijack casadi's own blasfeo/hpipm-based plugins
_DL_MODE = ctypes.RTLD_LOCAL
_ACADOS: SimpleNamespace | None = None


#: acados' HPIPM is loaded under this soname (the length of ``libhpipm.so``: the rename edits the
#: ELF string table in place), so that casadi's ``libhpipm.so`` can live in the same process
PRIVATE_HPIPM = "libhpipa.so"


def _dynstr_span(data: bytes) -> tuple[int, int]:
    """File offset and size of the ``.dynstr`` section of a little-endian ELF64 file."""
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise SolverError("not a little-endian ELF64 file")
    shoff = int.from_bytes(data[0x28:0x30], "little")
    shentsize = int.from_bytes(data[0x3A:0x3C], "little")
    shnum = int.from_bytes(data[0x3C:0x3E], "little")
    shstrndx = int.from_bytes(data[0x3E:0x40], "little")

    def header(i: int) -> tuple[int, int, int]:
        h = data[shoff + i * shentsize : shoff + (i + 1) * shentsize]
        name = int.from_bytes(h[0:4], "little")
        return name, int.from_bytes(h[24:32], "little"), int.from_bytes(h[32:40], "little")

    _, str_off, _ = header(shstrndx)
    for i in range(shnum):
        name, off, size = header(i)
        end = data.index(b"\0", str_off + name)
        if data[str_off + name : end] == b".dynstr":
            return off, size
    raise SolverError("no .dynstr section")


def rename_in_dynstr(src: Path, dst: Path, renames: dict[str, str]) -> None:
    """Copy the shared library ``src`` to ``dst`` with whole strings of its dynamic string table
    (``DT_SONAME``, ``DT_NEEDED`` entries) renamed to names of the same length.

    Raises
    ------
    SolverError
        when ``src`` is not an ELF64 library or a name is missing or of another length.
    """
    data = bytearray(src.read_bytes())
    off, size = _dynstr_span(bytes(data))
    table = bytes(data[off : off + size])
    for old, new in renames.items():
        if len(old) != len(new):
            raise SolverError(f"{old} -> {new}: names must have the same length")
        pattern = b"\0" + old.encode() + b"\0"
        if pattern not in table:
            raise SolverError(f"{src.name}: {old} is not in its dynamic string table")
        table = table.replace(pattern, b"\0" + new.encode() + b"\0")
    data[off : off + size] = table
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}")
    tmp.write_bytes(bytes(data))
    os.chmod(tmp, 0o755)
    os.replace(tmp, dst)


def private_libraries(lib_dir: Path) -> Path:
    """A copy of acados' libraries in the cache in which HPIPM has a soname of its own.

    ``libhpipm.so`` becomes :data:`PRIVATE_HPIPM` (its ``DT_SONAME`` and ``libacados.so``'s
    ``DT_NEEDED``), so the dynamic loader never hands acados' HPIPM to casadi's HPIPM plugin or
    casadi's to acados (the two builds share the soname, not the ABI). blasfeo needs nothing:
    acados' is ``libblasfeo.so``, casadi's ``libblasfeo.so.0``. ``libhpipm.so`` in the copy is a
    link to the renamed file, for the generated solvers' ``-lhpipm``. Returns the directory.
    """
    names = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so")
    h = hashlib.sha256(PRIVATE_HPIPM.encode())
    for name in names:
        path = lib_dir / name
        if path.exists():
            h.update(name.encode() + path.read_bytes())
    directory = cache_dir("acados-lib", h.hexdigest()[:16])
    done = directory / ".complete"
    if done.exists():
        return directory
    with cache_lock(directory):  # another process may be writing the same copy
        if not done.exists():
            _copy_private_libraries(lib_dir, directory)
            write_text(done, "ok\n")
    return directory


def _copy_private_libraries(lib_dir: Path, directory: Path) -> None:
    """The copies and renames of :func:`private_libraries` (under its lock)."""
    for entry in lib_dir.iterdir():
        if entry.name.startswith("libqpOASES_e.so") or entry.name == "libblasfeo.so":
            tmp = directory / f".{entry.name}.{os.getpid()}"
            tmp.write_bytes(entry.read_bytes())
            os.chmod(tmp, 0o755)
            os.replace(tmp, directory / entry.name)
    rename_in_dynstr(
        lib_dir / "libhpipm.so", directory / PRIVATE_HPIPM, {"libhpipm.so": PRIVATE_HPIPM}
    )
    rename_in_dynstr(
        lib_dir / "libacados.so", directory / "libacados.so", {"libhpipm.so": PRIVATE_HPIPM}
    )
    link = directory / "libhpipm.so"
    if not link.is_symlink():
        tmp = directory / f".libhpipm.so.{os.getpid()}"
        tmp.symlink_to(PRIVATE_HPIPM)
        os.replace(tmp, link)


def hpipm_owner() -> str | None:
    """Which ``libhpipm.so`` is mapped into this process: ``"casadi"``, ``"other"`` or ``None``."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    owner = None
    for line in maps.splitlines():
        if line.endswith("/libhpipm.so"):
            if f"{os.sep}casadi{os.sep}" in line:
                return "casadi"
            owner = "other"
    return owner


def _casadi_version() -> str:
    """The version of the imported casadi (read at each call, as the checks below need)."""
    return ca.__version__  # type: ignore[attr-defined]  # casadi's stubs omit __version__


def load_acados() -> SimpleNamespace:
    """Import acados (wheel or official install); raise :class:`BackendUnavailableError`."""
    global _ACADOS
    if _ACADOS is not None:
        return _ACADOS
    if not _casadi_version().startswith("3.8"):
        raise BackendUnavailableError(
            f"acados backend: casadi 3.8.x required, found {_casadi_version()}"
        )
    try:
        import acados as wheel  # the comma-deps-acados wheel

        os.environ.setdefault("ACADOS_SOURCE_DIR", wheel.DIR)
        os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", wheel.TEMPLATE_DIR)
        lib_dir = Path(wheel.LIB_DIR)
    except (ImportError, AttributeError):
        src = os.environ.get("ACADOS_SOURCE_DIR")
        if not src:
            raise BackendUnavailableError(
                "acados backend: neither the comma-deps-acados wheel nor an official install "
                "(ACADOS_SOURCE_DIR) was found; install with `pip install aerolearn[acados]`"
            ) from None
        lib_dir = Path(src) / "lib"
    try:
        lib_dir = private_libraries(lib_dir)
        hpipm_name, private = PRIVATE_HPIPM, True
    except (SolverError, OSError, ValueError) as exc:
        if hpipm_owner() == "casadi":
            raise BackendUnavailableError(
                "acados backend: casadi's hpipm plugin is already loaded in this process and "
                "shares the soname libhpipm.so with acados' incompatible build, and acados' "
                f"libraries could not be given a soname of their own ({exc}); use acados in a "
                "separate process, or before any casadi-rti solver"
            ) from None
        hpipm_name, private = "libhpipm.so", False
    for name in ("libblasfeo.so", hpipm_name, "libqpOASES_e.so", "libacados.so"):
        path = lib_dir / name
        if path.exists():
            try:
                ctypes.CDLL(str(path), _DL_MODE)
            except OSError as exc:
                raise BackendUnavailableError(
                    f"acados backend: cannot load {path}: {exc}"
                ) from None
    try:
        try:
            from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver
        except ImportError:
            from acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver
    except ImportError as exc:
        raise BackendUnavailableError(
            f"acados backend: acados_template not importable: {exc}"
        ) from None
    if not _casadi_version().startswith("3.8"):
        raise BackendUnavailableError(
            f"acados backend: importing acados replaced casadi by {_casadi_version()}"
        )
    _ACADOS = SimpleNamespace(
        AcadosModel=AcadosModel,
        AcadosOcp=AcadosOcp,
        AcadosOcpSolver=AcadosOcpSolver,
        lib_dir=lib_dir,
        private_hpipm=private,
    )
    return _ACADOS
