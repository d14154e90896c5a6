"""``aerolearn bench build``: generated code size, cold build time and warm load time per OCP.

For every shipped OCP (the position NMPC, the §3.4.1.2 NMHE, the cascade's H-NMPC and L-NMPC
and the cascade NMHE, default configurations) and every backend that generates code
(``casadi-rti``, ``acados`` when it loads), a fresh process builds the solver on an empty
temporary cache (``AEROLEARN_CACHE``): *cold*, code generation, gcc and loading; a second fresh
process builds it again on the same cache: *warm*, loading the cached library. Each process
reports the wall time of the solver's construction (the OCP description is built before the
clock starts), the bytes of generated C (``.c``/``.h`` files the build left in the cache) and
the peak resident memory of the largest compiler process (polled from ``/proc``), in MB.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import tempfile
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from aerolearn.atomic import write_text
from aerolearn.control.cascade import CascadeNmpc, CascadeNmpcConfig
from aerolearn.control.nmpc import PositionNmpc, PositionNmpcConfig
from aerolearn.errors import BackendUnavailableError
from aerolearn.estimation.cascade_nmhe import CascadeNmhe, CascadeNmheConfig
from aerolearn.estimation.nmhe import Nmhe, NmheConfig
from aerolearn.models import load_vehicle
from aerolearn.ocp import Backend, OcpDescription, build_solver

#: the shipped OCPs, in report order
SHIPPED = ("nmpc", "nmhe", "cascade-hnmpc", "cascade-lnmpc", "cascade-nmhe")
#: backends that generate and compile code
BUILT_BACKENDS = (Backend.CASADI_RTI, Backend.ACADOS)


def shipped_description(name: str, horizon: int | None = None) -> OcpDescription:
    """The OCP description of the shipped OCP ``name`` (one of :data:`SHIPPED`).

    Parameters
    ----------
    name : which OCP
    horizon : number of shooting intervals ``N`` (``None``: the default configuration's; the
        estimators' window is then ``M = N + 1`` measurements)
    """
    from dataclasses import replace

    if name == "nmpc":
        cfg = PositionNmpcConfig(backend=Backend.IPOPT)
        if horizon is not None:
            cfg = replace(cfg, N=horizon)
        return PositionNmpc(cfg).desc
    if name == "nmhe":
        mcfg = NmheConfig(backend=Backend.IPOPT)
        if horizon is not None:
            mcfg = replace(mcfg, M=horizon + 1)
        return Nmhe(mcfg).desc
    if name in ("cascade-hnmpc", "cascade-lnmpc"):
        ccfg = CascadeNmpcConfig(backend=Backend.IPOPT)
        if horizon is not None:
            ccfg = replace(ccfg, N_high=horizon, N_low=horizon)
        ctrl = CascadeNmpc(load_vehicle(CascadeNmheConfig().vehicle), ccfg)
        return ctrl.desc_high if name == "cascade-hnmpc" else ctrl.desc_low
    if name == "cascade-nmhe":
        ecfg = CascadeNmheConfig(backend=Backend.IPOPT)
        if horizon is not None:
            ecfg = replace(ecfg, M=horizon + 1)
        return CascadeNmhe(ecfg).desc
    raise ValueError(f"unknown OCP {name!r}; expected one of {', '.join(SHIPPED)}")


def _code_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.suffix in (".c", ".h"))


class _PeakRss(threading.Thread):
    """Polls this process's descendants (the compiler, ``make``) for their peak resident memory.

    ``VmHWM`` of every non-Python descendant, every 10 ms: a forked Python child counts the
    parent's pages until it executes the compiler, so Python processes are left out.
    """

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak_kb = 0
        self._stop_event = threading.Event()

    def _descendants(self) -> list[int]:
        parent: dict[int, int] = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    stat = Path(f"/proc/{entry}/stat").read_text()
                except OSError:
                    continue
                parent[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
        mine, frontier = [], [os.getpid()]
        while frontier:
            p = frontier.pop()
            kids = [c for c, pp in parent.items() if pp == p]
            mine += kids
            frontier += kids
        return mine

    def run(self) -> None:
        while not self._stop_event.wait(0.01):
            for pid in self._descendants():
                try:
                    status = Path(f"/proc/{pid}/status").read_text()
                except OSError:
                    continue
                fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
                if fields.get("Name", "").strip().startswith("python"):
                    continue
                hwm = fields.get("VmHWM", "0 kB").split()[0]
                self.peak_kb = max(self.peak_kb, int(hwm))

    def stop(self) -> int:
        """Stop polling; return the peak seen, kB."""
        self._stop_event.set()
        self.join()
        return self.peak_kb


def build_once(name: str, backend: Backend, cache: str, horizon: int | None = None) -> dict:
    """Build the solver of ``name`` on ``backend`` with ``AEROLEARN_CACHE=cache`` (this process).

    Returns ``{"build_s", "generated_c_bytes", "compiler_max_rss_mb"}``: the solver's
    construction time (s), the bytes of ``.c``/``.h`` files under the cache afterwards and the
    peak resident memory of the largest compiler process seen (MB; 0 when nothing was compiled;
    sampled every 10 ms, see :class:`_PeakRss`).
    """
    os.environ["AEROLEARN_CACHE"] = cache
    desc = shipped_description(name, horizon)
    probe = _PeakRss()
    probe.start()
    t0 = time.perf_counter()
    try:
        build_solver(desc, backend)
    finally:
        build_s = time.perf_counter() - t0
        peak_kb = probe.stop()
    return {
        "build_s": build_s,
        "generated_c_bytes": _code_bytes(Path(cache)),
        "compiler_max_rss_mb": peak_kb / 1024.0,
    }


def _fresh(fn, *args):
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        return pool.submit(fn, *args).result()


def measure(name: str, backend: Backend, horizon: int | None = None) -> dict:
    """Cold build, then warm load, each in a fresh process, on a new empty temporary cache.

    Returns ``{"generated_c_bytes", "cold_build_s", "compiler_max_rss_mb", "warm_load_s"}`` or
    ``{"skipped": reason}`` when the backend is unavailable.
    """
    with tempfile.TemporaryDirectory(prefix="aerolearn-build-") as cache:
        try:
            cold = _fresh(build_once, name, backend, cache, horizon)
            warm = _fresh(build_once, name, backend, cache, horizon)
        except BackendUnavailableError as exc:
            return {"skipped": str(exc)}
    return {
        "generated_c_bytes": cold["generated_c_bytes"],
        "cold_build_s": cold["build_s"],
        "compiler_max_rss_mb": cold["compiler_max_rss_mb"],
        "warm_load_s": warm["build_s"],
    }


def run_build_benchmark(
    ocps: tuple[str, ...] = SHIPPED,
    backends: tuple[Backend, ...] = BUILT_BACKENDS,
    out: Path | None = None,
    quick: bool = False,
) -> dict:
    """Measure every OCP in ``ocps`` on every backend; optionally write JSON to ``out``.

    ``quick`` measures the ``casadi-rti`` backend only. Returns ``{"ocps": {name: {backend:
    stats or {"skipped": reason}}}}`` (see :func:`measure`).
    """
    if quick:
        backends = tuple(b for b in backends if b is Backend.CASADI_RTI)
    result: dict = {"ocps": {}}
    for name in ocps:
        result["ocps"][name] = {b.value: measure(name, b) for b in backends}
    if out is not None:
        write_text(out, json.dumps(result, indent=2))
    return result


def format_table(result: dict) -> str:
    """A plain-text table of :func:`run_build_benchmark`'s result."""
    cols = ("generated_c_bytes", "cold_build_s", "compiler_max_rss_mb", "warm_load_s")
    lines = [
        "OCP build benchmark (cold: empty cache; warm: cached library; fresh process each)",
        f"{'ocp':<15}{'backend':<12}" + "".join(f"{c:>21}" for c in cols),
    ]
    for name, per in result["ocps"].items():
        for backend, r in per.items():
            if "skipped" in r:
                lines.append(f"{name:<15}{backend:<12}  skipped: {r['skipped']}")
            else:
                lines.append(f"{name:<15}{backend:<12}" + "".join(f"{r[c]:>21.4g}" for c in cols))
    return "\n".join(lines)
