"""Hover hold on frozen measurements: a controller wrapper that stops trusting stuck channels.

:class:`FrozenHold` wraps any attitude-thrust controller. A
:class:`~aerolearn.estimation.gating.FreezeDetector` judges every measurement (values unchanged
beyond the sensor's noise over a window while the timestamps stay fresh, see there):

* **rates frozen only**: the wrapped controller flies on, with zero body rates in place of the
  stuck ones (a hover's rates);
* **attitude frozen only**: it flies on with the last commanded attitude in place of the stuck
  one (the low-level loop tracks that command within tens of milliseconds);
* **position or velocity frozen**: the controller no longer knows where the vehicle is. The
  wrapper stops stepping it (an integrator or a learning law fed with stuck values would wind up)
  and holds a hover on the last trusted estimate: from the last sample before the streak, the
  position and world velocity are dead-reckoned with the commands it sends (the commanded
  acceleration is taken as achieved; a channel group that is still fresh replaces its
  prediction), and a PD law ``a = -kp (p - p_hold) - kd v`` brakes the vehicle to rest at the
  dead-reckoned position of the detection. The command is the thrust vector ``m (a + g e_z)``
  at the last trusted mass (the estimator's, while it trusted it; else the controller's
  nominal), plus the vehicle's trim roll, inside the controller's bounds.

When every group is fresh again the wrapped controller resumes (``resume()`` where it has one:
the NMPCs forget their warm start and keep their parameters, the GP-NMPC keeps its GP) or is reset
(its integrators are from before the freeze) and flies on. Every step's info record is the wrapped controller's
(its last one during a hold, with ``fallback = 1`` where it has that key) plus ``frozen`` (1
during a hold or a substitution) and ``frozen_detections`` (onsets so far).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from aerolearn.config import require, require_positive
from aerolearn.estimation.gating import FREEZE_GROUPS, FreezeDetector
from aerolearn.interfaces import (
    CommandKind,
    ControlOutput,
    EstimateOutput,
    Reference,
    state_measurement,
)
from aerolearn.models import GRAVITY, to_translational
from aerolearn.models.dynamics import attitude_from_thrust_vector
from aerolearn.models.layout import ATT, POS, RATES, VEL

_POS, _VEL, _ATT, _RATES = (list(FREEZE_GROUPS).index(n) for n in FREEZE_GROUPS)


@dataclass(frozen=True)
class HoldConfig:
    """Settings of :class:`FrozenHold`.

    Attributes
    ----------
    window_s : how long a group must be stuck before it is frozen, s
    kp : position gain of the hold, 1/s^2
    kd : velocity gain of the hold, 1/s
    max_tilt_deg : tilt of the hold's thrust vector at most, deg
    max_vertical_acc : vertical acceleration of the hold at most, m/s^2
    """

    window_s: float = 0.15
    kp: float = 1.0
    kd: float = 1.8
    max_tilt_deg: float = 15.0
    max_vertical_acc: float = 2.0

    def __post_init__(self) -> None:
        require_positive(self.window_s, "hold.window_s", "s")
        require_positive(self.kp, "hold.kp", "1/s^2")
        require_positive(self.kd, "hold.kd", "1/s")
        require(0 < self.max_tilt_deg < 60, "hold.max_tilt_deg", "must be in (0, 60) deg")
        require_positive(self.max_vertical_acc, "hold.max_vertical_acc", "m/s^2")


class FrozenHold:
    """Wraps an attitude-thrust controller with the frozen-measurement hold (module docstring).

    Parameters
    ----------
    inner : the controller (a :class:`~aerolearn.interfaces.Controller`)
    mass : its nominal mass, kg (the hold's mass until an estimator's trusted ``m`` arrives)
    phi_trim : the vehicle's hover-trim roll, rad (a tricopter's tail rotor tilt)
    bounds : (lower, upper) of the command ``[phi, theta, psi, F_z]`` (None: unbounded)
    config : the hold's settings
    """

    def __init__(
        self,
        inner: Any,
        mass: float,
        phi_trim: float = 0.0,
        bounds: tuple[Any, Any] | None = None,
        config: HoldConfig | None = None,
    ) -> None:
        require_positive(mass, "hold mass", "kg")
        self.inner = inner
        self.name = inner.name
        self.rate_hz = float(inner.rate_hz)
        self.mass = float(mass)
        self.phi_trim = float(phi_trim)
        self.hold_config = c = config or HoldConfig()
        lo, hi = bounds if bounds is not None else ([-np.inf] * 4, [np.inf] * 4)
        self.lower = np.asarray(lo, dtype=float)
        self.upper = np.asarray(hi, dtype=float)
        self.detector = FreezeDetector(window_s=c.window_s)
        self.reset()

    def __getattr__(self, name: str) -> Any:
        # everything else (``config``, ``solver``, ``close``...) is the wrapped controller's
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        """Reset the wrapped controller, the detector and the hold."""
        self.inner.reset()
        self.detector.reset()
        self._holding = False
        self._history: list[tuple[float, np.ndarray]] = []
        self._last_info: dict[str, float] | None = None
        self._last_cmd: np.ndarray | None = None
        self._trusted_mass = self.mass
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._p_hold = np.zeros(3)
        self._psi = 0.0
        self._t = 0.0
        self._acc = np.zeros(3)

    @property
    def holding(self) -> bool:
        """Whether the hover hold flies now."""
        return self._holding

    def _track_mass(self, estimate: EstimateOutput | None) -> None:
        if estimate is None or "m" not in estimate.names:
            return
        info = estimate.info
        if info.get("trusted", info.get("ready", 1.0)) < 0.5:
            return
        m = float(np.asarray(estimate.params, dtype=float)[list(estimate.names).index("m")])
        if math.isfinite(m) and m > 0:
            self._trusted_mass = m

    def step(
        self,
        t: float,
        measurement: np.ndarray,
        reference: Reference,
        estimate: EstimateOutput | None,
    ) -> ControlOutput:
        """The wrapped controller's step, or the hover hold on frozen measurements."""
        z = state_measurement(measurement, "measurement")
        groups = self.detector.update(t, z)
        if (groups[_POS] or groups[_VEL]) and self._last_info is not None:
            return self._hold(t, z, groups)  # (nothing to hold on before the first step)
        if self._holding:
            self._holding = False
            # its warm start and integrators are from before the freeze: a controller that can
            # resume keeps what it learned (a GP, estimates), any other is reset
            resume = getattr(self.inner, "resume", None)
            if callable(resume):
                resume()
            else:
                self.inner.reset()
        self._track_mass(estimate)
        zz = z.copy()
        if groups[_ATT] and self._last_cmd is not None:
            zz[ATT] = self._last_cmd[:3]
        if groups[_RATES]:
            zz[RATES] = 0.0
        out = self.inner.step(t, zz, reference, estimate)
        if np.all(np.isfinite(z)) and not np.any(groups):
            self._history.append((float(t), z.copy()))
            horizon = t - 4.0 * self.hold_config.window_s - 0.5
            while len(self._history) > 2 and self._history[0][0] < horizon:
                self._history.pop(0)
        cmd = np.asarray(out.command, dtype=float)
        if (
            out.kind is CommandKind.ATTITUDE_THRUST
            and cmd.shape == (4,)
            and np.all(np.isfinite(cmd))
        ):
            self._last_cmd = cmd.copy()
        self._last_info = dict(out.info)
        return self._output(out.command, out.kind, dict(out.info), bool(np.any(groups)))

    def _fresh_state(self, t: float, z: np.ndarray) -> np.ndarray:
        """The world position and velocity (6,) measured now, with the attitude that is trusted."""
        zz = z.copy()
        if self.detector.frozen_groups[_ATT] and self._last_cmd is not None:
            zz[ATT] = self._last_cmd[:3]
        return to_translational(zz)

    def _start(self, t: float, z: np.ndarray, groups: np.ndarray) -> None:
        """Dead-reckon from the last trusted sample before the streak to ``t``."""
        since = min(self.detector.since(g) for g in (_POS, _VEL) if groups[g])
        before = [(ti, zi) for ti, zi in self._history if not math.isfinite(since) or ti < since]
        t0, z0 = before[-1] if before else (self._history[-1] if self._history else (t, z))
        x6 = to_translational(z0)
        self._v = x6[VEL].copy()
        self._p = x6[POS] + self._v * max(0.0, t - t0)
        self._p_hold = self._p.copy()
        self._psi = float(z0[8])
        self._t = float(t)
        self._acc = np.zeros(3)
        self._holding = True

    def _hold(self, t: float, z: np.ndarray, groups: np.ndarray) -> ControlOutput:
        c = self.hold_config
        if not self._holding:
            self._start(t, z, groups)
        dt = max(0.0, t - self._t)
        self._t = float(t)
        fresh = self._fresh_state(t, z) if np.all(np.isfinite(z)) else None
        if fresh is not None and not groups[_VEL]:
            self._v = fresh[VEL].copy()
        else:
            self._v = self._v + self._acc * dt
        if fresh is not None and not groups[_POS]:
            self._p = fresh[POS].copy()
        else:
            self._p = self._p + self._v * dt
        a = -c.kp * (self._p - self._p_hold) - c.kd * self._v
        a_max = GRAVITY * math.tan(math.radians(c.max_tilt_deg))
        h = float(np.hypot(a[0], a[1]))
        if h > a_max:
            a[:2] *= a_max / h
        a[2] = float(np.clip(a[2], -c.max_vertical_acc, c.max_vertical_acc))
        self._acc = a
        f = self._trusted_mass * (a + np.array([0.0, 0.0, GRAVITY]))
        phi, theta, thrust = attitude_from_thrust_vector(f, self._psi)
        u = np.array([phi + self.phi_trim, theta, self._psi, thrust])
        u = np.clip(u, self.lower, self.upper)
        info = dict(self._last_info or {})
        if "offloop_wait_ms" in info:  # the hold waited for nothing off the loop
            info["offloop_wait_ms"] = 0.0
        if "fallback" in info:
            info["fallback"] = 1.0
        if "held" in info:
            info["held"] = 1.0
        self._last_cmd = u.copy()
        return self._output(u, CommandKind.ATTITUDE_THRUST, info, True)

    def _output(
        self, u: Any, kind: CommandKind, info: dict[str, float], frozen: bool
    ) -> ControlOutput:
        info["frozen"] = 1.0 if frozen else 0.0
        info["frozen_detections"] = float(self.detector.detections)
        return ControlOutput(command=np.array(u, dtype=float), kind=kind, info=info)


__all__ = ["FrozenHold", "HoldConfig"]
