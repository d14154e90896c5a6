"""Builders of the two OCP instances: tracking NMPC (3.1) and moving-horizon estimation (3.2).

* :func:`tracking_ocp` — NMPC (3.1): residual ``[x; u]`` against ``[x^r; u^r]`` with ``W =
  blkdiag(W_x, W_u)``, terminal residual ``x`` with ``W_N``, fixed initial state (3.1b), bounds
  (3.1d)/(3.1e). Up to the factor 1/2 (which all backends share) this is (3.1a).
* :func:`mhe_ocp` — NMHE (3.2). The estimated parameters are appended to the state with zero
  dynamics plus process noise, ``X = [x; p]``, and the OCP "input" is ``U = [u; omega]``: the
  measured inputs ``u`` (free, with a measurement residual) and the process noise ``omega`` on the
  augmented state (3.2b). Stage residual ``[x - z_x; u - z_u; omega]`` with weight
  ``blkdiag(W_nu, W_omega)``; the stage-0 residual adds the arrival cost ``[x_L - xbar_L;
  p - pbar_L]`` with ``P_L``; the initial state is free; parameter bounds (3.2d) are bounds of the
  augmented state. With ``W_omega``'s parameter block set to a large value (or the parameter
  noise disabled) the parameter is constant over the window exactly as in (3.2); a finite
  weight lets it drift (random walk), which is what tracks a payload drop. The horizon of ``M``
  measurements has ``N = M - 1`` intervals. The NMHE's online parameters are the model parameters
  that are *not* estimated (known data).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from aerolearn.errors import ConfigError
from aerolearn.ocp.problem import InitialState, OcpDescription


def covariance_weight(sigma: np.ndarray | tuple | list) -> np.ndarray:
    """Weight from a covariance as in (3.3): ``W = Sigma^{-1/2}`` (vector = diagonal)."""
    S = np.asarray(sigma, dtype=float)
    S = np.diag(S) if S.ndim == 1 else S
    vals, vecs = np.linalg.eigh(S)
    if np.min(vals) <= 0:
        raise ConfigError("sigma: covariance must be positive definite")
    return (vecs * vals**-0.5) @ vecs.T


def tracking_ocp(
    name: str,
    f: ca.Function,
    N: int,
    Ts: float,
    W_x: ArrayLike,
    W_u: ArrayLike,
    W_N: ArrayLike,
    bounds: tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray | None],
    p0: np.ndarray | None = None,
    rk4_steps: int = 2,
    u_guess: np.ndarray | None = None,
    p_bounds: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
) -> OcpDescription:
    """NMPC (3.1): track ``[x^r; u^r]`` with weights ``W_x, W_u`` and terminal weight ``W_N``.

    Parameters
    ----------
    name : problem identifier
    f : ``f(x, u, p) -> xdot``
    N : prediction horizon (intervals); Ts : interval, s
    W_x, W_u, W_N : weights, diagonal vectors or matrices
    bounds : ``(lbx, ubx, lbu, ubu)``, ``None`` for unbounded
    p0 : default online parameters; rk4_steps : RK4 steps per interval
    u_guess : initial guess of the input (e.g. hover thrust)
    p_bounds : admissible range of the online parameters (values outside are rejected)
    """
    nx, nu, npar = (f.size1_in(i) for i in range(3))
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", npar)
    res = ca.Function(f"{name}_y", [x, u, p], [ca.vertcat(x, u)])
    res_e = ca.Function(f"{name}_ye", [x, p], [x])
    Wx, Wu = (
        np.diag(np.asarray(v, float)) if np.ndim(v) == 1 else np.asarray(v, float)
        for v in (W_x, W_u)
    )
    W = np.block([[Wx, np.zeros((nx, nu))], [np.zeros((nu, nx)), Wu]])
    lbx, ubx, lbu, ubu = bounds
    return OcpDescription(
        name=name,
        f=f,
        N=N,
        Ts=Ts,
        residual=res,
        residual_e=res_e,
        W=W,
        W_e=np.asarray(W_N, float),
        rk4_steps=rk4_steps,
        lbx=lbx,
        ubx=ubx,
        lbu=lbu,
        ubu=ubu,
        p0=p0,
        lbp=p_bounds[0],
        ubp=p_bounds[1],
        initial_state=InitialState.FIXED,
        u_guess=u_guess,
    )


def mhe_ocp(
    name: str,
    f: ca.Function,
    M: int,
    Ts: float,
    est_idx: tuple[int, ...],
    W_nu: np.ndarray,
    W_omega: np.ndarray,
    P_L: np.ndarray,
    p_bounds: tuple[np.ndarray, np.ndarray],
    p_nominal: np.ndarray,
    x_bounds: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
    rk4_steps: int = 2,
    noise_idx: tuple[int, ...] | None = None,
) -> OcpDescription:
    """NMHE (3.2) over ``M`` measurements (see the module docstring for the formulation).

    Parameters
    ----------
    name : problem identifier
    f : model ``f(x, u, p) -> xdot`` with ``np`` parameters
    M : window length (measurements); Ts : sample interval, s
    est_idx : indices into ``p`` of the estimated parameters (the others are online data)
    W_nu : weight of the measurement residual ``[x; u]``, size ``nx + nu``
    W_omega : weight of the process noise on ``[x; p_est]``, size ``nx + n_est``
    P_L : arrival-cost weight on ``[x_L; p_est]``, size ``nx + n_est``
    p_bounds : bounds of the estimated parameters (3.2d)
    p_nominal : full parameter vector; its non-estimated entries are the default online data
    x_bounds : optional state bounds (3.2c)
    noise_idx : indices into ``[x; p_est]`` that carry process noise (default: all, as (3.2b));
        ``W_omega`` then has one entry per index. Restricting the noise to where the model is
        uncertain (e.g. velocities, rates, parameters, not the exact kinematics) shrinks the QP.
    """
    nx, nu, npar = (f.size1_in(i) for i in range(3))
    ne = len(est_idx)
    if M < 2:
        raise ConfigError(f"M: window must hold at least 2 measurements, got {M}")
    if len(set(est_idx)) != ne or any(i < 0 or i >= npar for i in est_idx):
        raise ConfigError(f"est_idx: invalid parameter indices {est_idx}")
    known_idx = [i for i in range(npar) if i not in est_idx]
    p_nominal = np.asarray(p_nominal, dtype=float).reshape(-1)
    if p_nominal.shape != (npar,):
        raise ConfigError(f"p_nominal: expected shape ({npar},)")
    noise = tuple(range(nx + ne)) if noise_idx is None else tuple(noise_idx)
    if len(set(noise)) != len(noise) or any(i < 0 or i >= nx + ne for i in noise) or not noise:
        raise ConfigError(f"noise_idx: invalid indices {noise_idx} for {nx + ne} augmented states")
    k = len(noise)
    E = np.zeros((nx + ne, k))
    E[list(noise), list(range(k))] = 1.0
    X = ca.SX.sym("X", nx + ne)
    U = ca.SX.sym("U", nu + k)
    q = ca.SX.sym("q", len(known_idx))
    x, pe = X[:nx], X[nx:]
    u, om = U[:nu], U[nu:]
    parts: dict[int, ca.SX] = {}  # parameter index -> its symbol (estimated or known)
    for j, i in enumerate(est_idx):
        parts[i] = pe[j]
    for j, i in enumerate(known_idx):
        parts[i] = q[j]
    pfull = ca.vertcat(*(parts[i] for i in range(npar)))
    # omega enters as a constant rate omega/Ts over the interval: for dynamics that do not depend
    # on x (the NMHE's velocity model) the RK4 step is then exactly x+ = F(x, u, p) + omega
    fa = ca.Function(
        f"{name}_f",
        [X, U, q],
        [ca.vertcat(f(x, u, pfull), ca.SX.zeros(ne)) + ca.DM(E) @ om / Ts],
    )
    res = ca.Function(f"{name}_y", [X, U, q], [ca.vertcat(x, u, om)])
    res0 = ca.Function(f"{name}_y0", [X, U, q], [ca.vertcat(x, u, om, X)])
    res_e = ca.Function(f"{name}_ye", [X, q], [x])
    Wn = covariance_free(W_nu, nx + nu, "W_nu")
    Wo = covariance_free(W_omega, k, "W_omega")
    PL = covariance_free(P_L, nx + ne, "P_L")
    W = _blk(Wn, Wo)
    lbp, ubp = (np.asarray(b, float).reshape(-1) for b in p_bounds)
    if lbp.shape != (ne,) or ubp.shape != (ne,):
        raise ConfigError(f"p_bounds: expected two ({ne},) vectors")
    xl, xu = x_bounds
    xl = np.full(nx, -np.inf) if xl is None else np.asarray(xl, float)
    xu = np.full(nx, np.inf) if xu is None else np.asarray(xu, float)
    guess = np.concatenate([np.zeros(nx), np.clip(p_nominal[list(est_idx)], lbp, ubp)])
    return OcpDescription(
        name=name,
        f=fa,
        N=M - 1,
        Ts=Ts,
        residual=res,
        residual_e=res_e,
        W=W,
        W_e=Wn[:nx, :nx],
        residual_0=res0,
        W_0=_blk(W, PL),
        rk4_steps=rk4_steps,
        lbx=np.concatenate([xl, lbp]),
        ubx=np.concatenate([xu, ubp]),
        p0=p_nominal[known_idx],
        initial_state=InitialState.FREE,
        x_guess=guess,
    )


def covariance_free(W: np.ndarray, n: int, where: str) -> np.ndarray:
    """A weight given as a diagonal vector or matrix, checked to be ``(n, n)``."""
    arr = np.asarray(W, dtype=float)
    arr = np.diag(arr) if arr.ndim == 1 else arr
    if arr.shape != (n, n):
        raise ConfigError(f"{where}: expected size {n}, got shape {arr.shape}")
    return arr


def _blk(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    return np.block(
        [[A, np.zeros((A.shape[0], B.shape[1]))], [np.zeros((B.shape[0], A.shape[1])), B]]
    )
