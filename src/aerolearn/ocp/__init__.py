"""Real-time optimal control core: one least-squares OCP description, three backends.

>>> from aerolearn.ocp import Backend, build_solver, tracking_ocp   # doctest: +SKIP
>>> solver = build_solver(desc, Backend.CASADI_RTI)                   # doctest: +SKIP
>>> solver.prepare(); info = solver.feedback(x0)                      # doctest: +SKIP

See ``docs/ocp.md``.
"""

from __future__ import annotations

from aerolearn.errors import BackendUnavailableError, ConfigError
from aerolearn.ocp.acados import AcadosOptions, AcadosSolver
from aerolearn.ocp.acados_loader import load_acados
from aerolearn.ocp.builders import covariance_weight, mhe_ocp, tracking_ocp
from aerolearn.ocp.casadi_rti import CasadiRtiOptions, CasadiRtiSolver, QpSolver
from aerolearn.ocp.info import INFO_KEYS, SolveInfo, SolveStatus
from aerolearn.ocp.ipopt import IpoptOptions, IpoptSolver
from aerolearn.ocp.problem import Backend, HpipmMode, InitialState, OcpDescription
from aerolearn.ocp.solver import OcpSolver

__all__ = [
    "INFO_KEYS",
    "Backend",
    "CasadiRtiOptions",
    "CasadiRtiSolver",
    "HpipmMode",
    "InitialState",
    "IpoptOptions",
    "IpoptSolver",
    "OcpDescription",
    "OcpSolver",
    "QpSolver",
    "SolveInfo",
    "SolveStatus",
    "acados_available",
    "build_solver",
    "covariance_weight",
    "mhe_ocp",
    "tracking_ocp",
]


def acados_available() -> tuple[bool, str]:
    """Whether the acados backend can be used, and why not."""
    try:
        load_acados()
    except BackendUnavailableError as exc:
        return False, str(exc)
    return True, ""


def build_solver(
    desc: OcpDescription,
    backend: Backend | str = Backend.CASADI_RTI,
    hpipm_mode: HpipmMode | None = None,
) -> OcpSolver:
    """Build a ready solver of ``desc`` with ``backend`` (default options).

    ``hpipm_mode`` overrides the backend's HPIPM mode (acados: BALANCE, casadi-rti: SPEED); IPOPT
    ignores it.

    Raises
    ------
    BackendUnavailableError
        if the backend (acados) cannot be loaded.
    """
    try:
        backend = Backend(backend)
    except ValueError:
        allowed = ", ".join(b.value for b in Backend)
        raise ConfigError(f"backend: {backend!r} is not one of {allowed}") from None
    mode = None if hpipm_mode is None else HpipmMode(hpipm_mode)
    if backend is Backend.CASADI_RTI:
        rti = CasadiRtiOptions() if mode is None else CasadiRtiOptions(hpipm_mode=mode)
        return CasadiRtiSolver(desc, rti)
    if backend is Backend.IPOPT:
        return IpoptSolver(desc)

    return AcadosSolver(desc, AcadosOptions() if mode is None else AcadosOptions(hpipm_mode=mode))
