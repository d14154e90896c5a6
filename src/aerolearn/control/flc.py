"""Feedback linearization control with simple learning (thesis ch. 4): FLC, FLC-I and SL-FLC.

The plant is the second-order uncertain system (4.1)

    x1' = x2,    x2' = f(x, u) + Delta(x) + omega(t),

and the controller is handed the inverse ``beta`` of the *nominal* ``f`` (4.5): ``f(x, beta(x, v))
= v``. With tracking errors ``e1 = r1 - x1``, ``e2 = r2 - x2`` every variant commands the virtual
input ``v = r2' + u_b``:

* **FLC** (4.2)-(4.4): ``u_b = k1 e1 + k2 e2 - d0`` with fixed gains ``k = k_des`` and a fixed
  disturbance offset ``d0 = d_hat0`` (zero in the thesis's simulation study; §4.5.3 uses it as the
  hover trim). The error dynamics are (4.6): ``e2' + k2 e2 + k1 e1 = -(d - d0)``, hence the steady
  offset ``e1 = -(d - d0)/k1``.
* **FLC-I** (4.8): ``u_b = k1 e1 + k2 e2 + k_int * int(e1) - d0``; error dynamics (4.9),
  stable iff ``k2 k1 > k_int`` (Routh-Hurwitz), checked at construction.
* **SL-FLC** (4.10): ``u_b = k1 e1 + k2 e2 - d_hat``, where the gains and the disturbance estimate
  follow the gradient of ``C = c^2/2`` with ``c = e2' + k2_des e2 + k1_des e1`` (4.12)-(4.13):
  ``k_i' = alpha_i c e_i`` (4.17) and ``d_hat' = -alpha_d c`` (4.19). The stability condition
  (4.29) ``k2_des a_d^2 + (k1 + k2 k2_des - k1_des) a_d + k1 k2 > 0`` (with ``k = k(0)``) is checked
  at construction; a violation raises :class:`~aerolearn.errors.ConfigError` with the numbers.

Discrete implementation (one sample of period ``dt``): the acceleration error ``e2'`` is the
backward difference of ``e2`` (optionally low-pass filtered); the update laws are integrated with
forward Euler using the controller's sample time and applied *before* the command of the same
sample is formed. No update happens on the first sample (no previous ``e2``). The dead-zone of Remark 21
sets ``e1``, ``e2`` and ``e2'`` to zero inside the cost when their magnitude is below a threshold,
so that insignificant errors do not keep updating the gains. Gains are projected onto ``gain_limits``
and ``d_hat`` onto ``[-d_hat_limit, d_hat_limit]`` so that the adapted parameters stay finite.

The per-axis update is written with plain Python floats (no small NumPy arrays): the three-axis
aerial controller (:mod:`aerolearn.control.flc_aerial`) runs three of these loops per sample.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from aerolearn.config import require
from aerolearn.errors import ConfigError, ShapeError

__all__ = [
    "AxisGains",
    "DeadZone",
    "FlcMode",
    "SecondOrderFlc",
    "SecondOrderFlcConfig",
    "flci_stability_margin",
    "sl_stability_margin",
    "validate_axis",
]


class FlcMode(enum.Enum):
    """Which feedback-linearization variant a controller runs."""

    #: traditional FLC (4.2)-(4.6): fixed gains ``k_des``
    FLC = "flc"
    #: FLC with integral action (4.8)-(4.9)
    FLC_I = "flc-i"
    #: simple-learning FLC (4.10)-(4.19)
    SL_FLC = "sl-flc"


@dataclass(frozen=True)
class AxisGains:
    """Gains and learning rates of one second-order loop.

    Attributes
    ----------
    k_des : ``[k1_des, k2_des]`` gains of the desired error dynamics (4.12) (1/s^2, 1/s); the FLC
        and FLC-I use them as their fixed gains (as in §4.5.3)
    k0 : ``[k1(0), k2(0)]`` initial SL-FLC gains (1/s^2, 1/s); ignored by FLC and FLC-I
    alpha : ``[alpha_1, alpha_2]`` gain learning rates of (4.17) (>= 0; 0 freezes the gain)
    alpha_d : disturbance learning rate of (4.19) (> 0 for SL-FLC)
    d_hat0 : initial disturbance estimate ``d_hat(0)`` (units of x2'); FLC and FLC-I keep it as a
        fixed offset
    k_int : integral gain of FLC-I (4.8) (1/s^3); ignored by the other modes
    """

    k_des: tuple[float, float] = (25.0, 10.0)
    k0: tuple[float, float] = (9.0, 3.0)
    alpha: tuple[float, float] = (0.75, 0.75)
    alpha_d: float = 3.0
    d_hat0: float = 0.0
    k_int: float = 0.0


@dataclass(frozen=True)
class DeadZone:
    """Dead-zone thresholds of Remark 21 (an error below its threshold counts as zero in the cost).

    Attributes
    ----------
    e1 : threshold on ``|e1|`` (units of x1; aerial: m)
    e2 : threshold on ``|e2|`` (units of x2; aerial: m/s)
    e2_dot : threshold on ``|e2'|`` (units of x2'; aerial: m/s^2)
    disturbance : also gate the disturbance update (4.19) with the dead-zoned cost (True, as in
        Remark 21, which zeroes the errors "within the cost function"); False gates only the gains
    """

    e1: float = 0.0
    e2: float = 0.0
    e2_dot: float = 0.0
    disturbance: bool = True


def sl_stability_margin(
    k: tuple[float, float], k_des: tuple[float, float], alpha_d: float
) -> float:
    """Left-hand side of the SL-FLC stability condition (4.29); the loop is stable if it is > 0.

    ``k2_des alpha_d^2 + (k1 + k2 k2_des - k1_des) alpha_d + k1 k2``, equal to ``b1(0) b2(0) -
    b3(0)`` of (4.28).
    """
    k1, k2 = k
    k1d, k2d = k_des
    return k2d * alpha_d**2 + (k1 + k2 * k2d - k1d) * alpha_d + k1 * k2


def flci_stability_margin(k: tuple[float, float], k_int: float) -> float:
    """Routh-Hurwitz margin ``k1 k2 - k_int`` of the FLC-I error dynamics (4.9); stable if > 0."""
    return k[0] * k[1] - k_int


def _finite(name: str, v: float) -> None:
    require(
        isinstance(v, int | float) and math.isfinite(v), name, f"must be a finite number, got {v!r}"
    )


def validate_axis(mode: FlcMode, g: AxisGains, where: str = "gains") -> None:
    """Check ``g`` for ``mode``: signs, finiteness, and the stability condition of the mode.

    Raises
    ------
    ConfigError
        naming the field, or, for a violated stability condition, quoting the numbers.
    """
    for name, pair in (("k_des", g.k_des), ("k0", g.k0), ("alpha", g.alpha)):
        require(len(pair) == 2, f"{where}.{name}", f"needs two entries, got {pair!r}")
        for i, v in enumerate(pair):
            _finite(f"{where}.{name}[{i}]", v)
    for name in ("alpha_d", "d_hat0", "k_int"):
        _finite(f"{where}.{name}", getattr(g, name))
    for i, v in enumerate(g.k_des):
        require(v > 0, f"{where}.k_des[{i}]", f"must be > 0, got {v}")
    if mode is FlcMode.FLC_I:
        require(g.k_int > 0, f"{where}.k_int", f"must be > 0 for FLC-I, got {g.k_int}")
        margin = flci_stability_margin(g.k_des, g.k_int)
        if margin <= 0:
            raise ConfigError(
                f"{where}: FLC-I error dynamics (4.9) are unstable: k1*k2 - k_int = "
                f"{g.k_des[0]}*{g.k_des[1]} - {g.k_int} = {margin:.6g} <= 0"
            )
    if mode is FlcMode.SL_FLC:
        for i, v in enumerate(g.k0):
            require(v > 0, f"{where}.k0[{i}]", f"must be > 0, got {v}")
        for i, v in enumerate(g.alpha):
            require(v >= 0, f"{where}.alpha[{i}]", f"must be >= 0, got {v}")
        require(g.alpha_d > 0, f"{where}.alpha_d", f"must be > 0 for SL-FLC, got {g.alpha_d}")
        margin = sl_stability_margin(g.k0, g.k_des, g.alpha_d)
        if margin <= 0:
            (k1, k2), (k1d, k2d), ad = g.k0, g.k_des, g.alpha_d
            raise ConfigError(
                f"{where}: SL-FLC stability condition (4.29) violated: k2_des*alpha_d^2 + "
                f"(k1 + k2*k2_des - k1_des)*alpha_d + k1*k2 = {k2d}*{ad}^2 + "
                f"({k1} + {k2}*{k2d} - {k1d})*{ad} + {k1}*{k2} = {margin:.6g} <= 0 "
                f"(k(0) = {g.k0}, k_des = {g.k_des}, alpha_d = {ad})"
            )


def _validate_common(
    dt: float, dz: DeadZone, d_hat_limit: float, gain_limits: tuple[float, float], filt_hz: float
) -> None:
    _finite("dt", dt)
    require(dt > 0, "dt", f"must be > 0, got {dt}")
    for name in ("e1", "e2", "e2_dot"):
        v = getattr(dz, name)
        _finite(f"dead_zone.{name}", v)
        require(v >= 0, f"dead_zone.{name}", f"must be >= 0, got {v}")
    require(
        isinstance(d_hat_limit, int | float) and d_hat_limit > 0 and not math.isnan(d_hat_limit),
        "d_hat_limit",
        f"must be > 0 (inf allowed), got {d_hat_limit!r}",
    )
    require(len(gain_limits) == 2, "gain_limits", f"needs [min, max], got {gain_limits!r}")
    lo, hi = gain_limits
    require(
        0 < lo < hi and not math.isnan(hi),
        "gain_limits",
        f"needs 0 < min < max, got {gain_limits!r}",
    )
    _finite("derivative_filter_hz", filt_hz)
    require(filt_hz >= 0, "derivative_filter_hz", f"must be >= 0 (0 = off), got {filt_hz}")


class _Loop:
    """One second-order loop (plain floats): the update laws and the feedback ``u_b``."""

    __slots__ = (
        "ad",
        "alpha1",
        "alpha2",
        "c",
        "d0",
        "d_hat",
        "d_lim",
        "dt",
        "dz1",
        "dz2",
        "dz3",
        "dz_dist",
        "e2_prev",
        "e2dot",
        "filt",
        "has_prev",
        "integ",
        "k0",
        "k1",
        "k1d",
        "k2",
        "k2d",
        "k_int",
        "kmax",
        "kmin",
        "learn",
        "mode",
    )

    def __init__(
        self,
        mode: FlcMode,
        g: AxisGains,
        dt: float,
        dz: DeadZone,
        d_hat_limit: float,
        gain_limits: tuple[float, float],
        filt_hz: float,
    ) -> None:
        self.mode = mode
        self.learn = mode is FlcMode.SL_FLC
        self.dt = float(dt)
        self.k1d, self.k2d = float(g.k_des[0]), float(g.k_des[1])
        self.k0 = (float(g.k0[0]), float(g.k0[1])) if self.learn else (self.k1d, self.k2d)
        self.alpha1, self.alpha2 = float(g.alpha[0]), float(g.alpha[1])
        self.ad = float(g.alpha_d)
        self.d0 = float(g.d_hat0)
        self.k_int = float(g.k_int) if mode is FlcMode.FLC_I else 0.0
        self.dz1, self.dz2, self.dz3 = float(dz.e1), float(dz.e2), float(dz.e2_dot)
        self.dz_dist = bool(dz.disturbance)
        self.d_lim = float(d_hat_limit)
        self.kmin, self.kmax = float(gain_limits[0]), float(gain_limits[1])
        # first-order low-pass on the differenced acceleration error (1 = no filter)
        self.filt = 1.0 if filt_hz <= 0 else dt / (dt + 1.0 / (2.0 * math.pi * filt_hz))
        self.reset()

    def reset(self) -> None:
        self.k1, self.k2 = self.k0
        self.d_hat = min(max(self.d0, -self.d_lim), self.d_lim)
        self.integ = 0.0
        self.e2_prev = 0.0
        self.e2dot = 0.0
        self.has_prev = False
        self.c = 0.0

    def forget_derivative(self) -> None:
        """Skip the next update (e.g. after a dropped measurement)."""
        self.has_prev = False

    def update(self, e1: float, e2: float) -> None:
        """One Euler step of (4.17) and (4.19) from the current errors (SL-FLC only)."""
        if self.has_prev:
            raw = (e2 - self.e2_prev) / self.dt
            e2dot = self.e2dot + self.filt * (raw - self.e2dot)
            self.e2dot = e2dot
            z1 = e1 if abs(e1) >= self.dz1 else 0.0
            z2 = e2 if abs(e2) >= self.dz2 else 0.0
            z3 = e2dot if abs(e2dot) >= self.dz3 else 0.0
            c = z3 + self.k2d * z2 + self.k1d * z1
            self.c = c
            step = self.dt * c
            k1 = self.k1 + self.alpha1 * step * z1
            k2 = self.k2 + self.alpha2 * step * z2
            self.k1 = self.kmin if k1 < self.kmin else (self.kmax if k1 > self.kmax else k1)
            self.k2 = self.kmin if k2 < self.kmin else (self.kmax if k2 > self.kmax else k2)
            if not self.dz_dist:
                step = self.dt * (e2dot + self.k2d * e2 + self.k1d * e1)
            d = self.d_hat - self.ad * step
            self.d_hat = -self.d_lim if d < -self.d_lim else (self.d_lim if d > self.d_lim else d)
        self.e2_prev = e2
        self.has_prev = True

    def feedback(self, e1: float, e2: float) -> float:
        """Learn (SL-FLC), then return ``u_b`` of (4.3), (4.8) or (4.10)."""
        if self.learn:
            self.update(e1, e2)
        elif self.k_int:
            self.integ += self.dt * e1
        return self.k1 * e1 + self.k2 * e2 + self.k_int * self.integ - self.d_hat

    @property
    def compensated(self) -> float:
        """The disturbance the feedback currently cancels: ``d_hat - k_int * int(e1)``."""
        return self.d_hat - self.k_int * self.integ


#: the nominal inverse ``beta(x1, x2, v) -> u`` with ``f(x, beta(x, v)) = v`` (4.5)
Beta = Callable[[float, float, float], float]


@dataclass(frozen=True)
class SecondOrderFlcConfig:
    """Configuration of :class:`SecondOrderFlc` (defaults: the §4.4 simulation study).

    Attributes
    ----------
    mode : variant to run
    gains : gains and learning rates (:class:`AxisGains`)
    dt : controller sample time, s (the update laws are integrated with it)
    dead_zone : Remark 21 thresholds (all zero = no dead-zone)
    d_hat_limit : bound on ``|d_hat|`` (units of x2'; inf = unbounded)
    gain_limits : ``[min, max]`` projection of the adapted gains
    derivative_filter_hz : cut-off of a first-order low-pass on the differenced ``e2'``, Hz
        (0 = raw backward difference)
    """

    mode: FlcMode = FlcMode.SL_FLC
    gains: AxisGains = field(default_factory=AxisGains)
    dt: float = 0.01
    dead_zone: DeadZone = field(default_factory=DeadZone)
    d_hat_limit: float = math.inf
    gain_limits: tuple[float, float] = (1e-6, 1e6)
    derivative_filter_hz: float = 0.0


class SecondOrderFlc:
    """FLC / FLC-I / SL-FLC for the generic second-order system (4.1).

    Parameters
    ----------
    config : validated at construction (signs, (4.29) for SL-FLC, Routh-Hurwitz for FLC-I)
    beta : nominal inverse ``beta(x1, x2, v) -> u`` with ``f(x, beta(x, v)) = v`` (4.5)

    Examples
    --------
    >>> ctl = SecondOrderFlc(SecondOrderFlcConfig(), beta=lambda x1, x2, v: v - x2**3)
    >>> u = ctl.step(5.0, 0.0, 0.0, 0.0)
    >>> round(u, 6)  # k(0) = [9, 3]: u = 9 * (0 - 5) + 3 * 0 - 0
    -45.0
    """

    def __init__(self, config: SecondOrderFlcConfig, beta: Beta) -> None:
        if not callable(beta):
            raise ConfigError(f"beta must be callable beta(x1, x2, v) -> u, got {beta!r}")
        validate_axis(config.mode, config.gains)
        _validate_common(
            config.dt,
            config.dead_zone,
            config.d_hat_limit,
            config.gain_limits,
            config.derivative_filter_hz,
        )
        self.config = config
        self._beta = beta
        self._loop = _Loop(
            config.mode,
            config.gains,
            config.dt,
            config.dead_zone,
            config.d_hat_limit,
            config.gain_limits,
            config.derivative_filter_hz,
        )

    def reset(self) -> None:
        """Restore ``k(0)``, ``d_hat(0)`` and clear the integrator and the derivative memory."""
        self._loop.reset()

    def step(self, x1: float, x2: float, r1: float, r2: float, r2_dot: float = 0.0) -> float:
        """The control ``u`` for state ``(x1, x2)`` and reference ``(r1, r2, r2')`` of one sample.

        Raises
        ------
        ShapeError
            if an input is not finite.
        """
        for name, v in (("x1", x1), ("x2", x2), ("r1", r1), ("r2", r2), ("r2_dot", r2_dot)):
            if not math.isfinite(v):
                raise ShapeError(f"{name} must be finite, got {v!r}")
        e1 = r1 - x1
        e2 = r2 - x2
        ub = self._loop.feedback(e1, e2)
        return float(self._beta(x1, x2, ub + r2_dot))

    @property
    def gains(self) -> tuple[float, float]:
        """Current ``[k1, k2]`` (adapted for SL-FLC, ``k_des`` otherwise)."""
        return (self._loop.k1, self._loop.k2)

    @property
    def d_hat(self) -> float:
        """Current disturbance estimate (fixed ``d_hat0`` for FLC and FLC-I)."""
        return self._loop.d_hat

    @property
    def compensated_disturbance(self) -> float:
        """Disturbance the feedback cancels: ``d_hat`` (FLC, SL-FLC) or ``d0 - k_int int(e1)``."""
        return self._loop.compensated

    @property
    def cost_residual(self) -> float:
        """Last value of ``c`` of (4.12) used by the update (0 before the first update)."""
        return self._loop.c
