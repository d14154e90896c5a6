"""Prediction over a declared loop delay with a model and the commands already sent.

A controller whose measurement is ``d_m`` old and whose command reaches the actuators ``d_a``
after it is sent acts, at send time ``t``, on the state of time ``t + d_a`` while it knows the
state of ``t - d_m``. Every command that acts in between was sent in ``[t - d_m - d_a, t)`` and
is known: in send-time coordinates the command acting at ``t - d_m + s`` is the one sent last at
or before ``t - (d_m + d_a) + s``. So only the sum ``delay_s = d_m + d_a`` matters:
:class:`DelayPredictor` integrates the model from the measurement over ``delay_s``, each sent
command over the part of that span it was applied (RK4, steps of at most ``max_step_s``).

With a declared actuator lag ``lag_s`` (first-order, the rotors' time constant), the inputs that
act are not the commands but their low-pass: the predictor then carries the actuator state too,
``a' = (u - a) / lag_s``, from the actuators' state at the measurement (the sent commands filtered
open loop, exactly, from the first command on) and :meth:`DelayPredictor.predict` returns the
actuators' predicted state beside the model's (:attr:`DelayPredictor.actuators`).

A model that is off (wrong coefficients, drag it does not have) makes an open-loop prediction
drift, and the drift is a bias that the controller's feedback does not see. With
``bias_states`` and ``bias_tau_s`` the predictor learns it: at each measurement it carries the
previous measurement forward over the time between the two (with the commands that acted then)
and low-passes the difference of the named states' derivatives, ``(x_meas - x_pred) / dt``, with
time constant ``bias_tau_s``; the prediction adds the learned bias to those derivatives.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import casadi as ca
import numpy as np

from aerolearn.config import require
from aerolearn.interfaces import EstimateOutput, Estimator
from aerolearn.models import rk4_variable_step


class DelayPredictor:
    """The state ``delay_s`` ahead of a measurement, from ``f(x, u, p)`` and the sent commands.

    Parameters
    ----------
    f : the model, a CasADi ``f(x, u, p) -> xdot``
    delay_s : the declared loop delay (measurement age plus the command's transport), s
    max_step_s : the longest RK4 step, s
    lag_s : the actuators' declared first-order time constant, s (0: they follow at once)
    bias_states : indices of the states whose derivative gets a learned bias (module docstring)
    bias_tau_s : time constant of the bias's low-pass, s (0: no bias)
    """

    def __init__(
        self,
        f: ca.Function,
        delay_s: float,
        max_step_s: float,
        lag_s: float = 0.0,
        bias_states: tuple[int, ...] = (),
        bias_tau_s: float = 0.0,
    ) -> None:
        require(math.isfinite(delay_s) and delay_s >= 0, "delay_s", "must be >= 0 (s)")
        require(max_step_s > 0, "max_step_s", "must be positive (s)")
        require(math.isfinite(lag_s) and lag_s >= 0, "lag_s", "must be >= 0 (s)")
        require(math.isfinite(bias_tau_s) and bias_tau_s >= 0, "bias_tau_s", "must be >= 0 (s)")
        self.delay_s = float(delay_s)
        self.max_step_s = float(max_step_s)
        self.lag_s = float(lag_s)
        self.bias_tau_s = float(bias_tau_s) if bias_states else 0.0
        self._idx = np.asarray(bias_states, dtype=int)
        x, u, p = f.sx_in()
        self._nx = x.shape[0]
        b = ca.SX.sym("b", len(self._idx))
        sel = np.zeros((self._nx, len(self._idx)))
        sel[self._idx, np.arange(len(self._idx))] = 1.0
        xdot = f(x, u, p) + ca.DM(sel) @ b if len(self._idx) else f(x, u, p)
        pb = ca.vertcat(p, b)
        model = ca.Function("biased", [x, u, pb], [xdot])
        if lag_s > 0:
            a = ca.SX.sym("a", u.shape[0])
            z = ca.vertcat(x, a)
            zdot = ca.vertcat(model(x, a, pb), (u - a) / lag_s)
            model = ca.Function("lagged", [z, u, pb], [zdot])
        self._rk4: ca.Function | None = rk4_variable_step(model) if delay_s > 0 else None
        self.clear()

    def clear(self) -> None:
        """Forget the sent commands, the actuators' state and the bias (a prediction then returns
        the measurement unchanged)."""
        self._sent: deque[tuple[float, np.ndarray]] = deque()
        #: the actuators' state at ``_a_t`` (send time, s), filtered open loop
        self._a: np.ndarray | None = None
        self._a_t = -math.inf
        #: the predicted actuators at the last prediction (``lag_s > 0``), else None
        self.actuators: np.ndarray | None = None
        #: the learned derivative bias of ``bias_states`` (state units per s)
        self.bias = np.zeros(len(self._idx))
        #: the previous measurement: (send time s, state, actuators at its sample or None)
        self._prev: tuple[float, np.ndarray, np.ndarray | None] | None = None

    def _lagged(self, t: float) -> np.ndarray | None:
        """The actuators' state at send time ``t`` (s): the retained commands filtered exactly
        (first order, piecewise constant) from the last time it was asked for."""
        if self._a is None:
            return None
        sent = list(self._sent)
        a, ta = self._a, self._a_t
        for k, (tk, uk) in enumerate(sent):
            t_end = sent[k + 1][0] if k + 1 < len(sent) else math.inf
            lo, hi = max(tk, ta), min(t_end, t)
            if hi > lo:
                a = uk + (a - uk) * math.exp(-(hi - lo) / self.lag_s)
        self._a, self._a_t = a, max(ta, t)
        return a

    def remember(self, t: float, u: np.ndarray) -> None:
        """Record the command ``u`` sent at ``t`` (s); drop those that no prediction needs."""
        if self._rk4 is None:
            return
        if self.lag_s > 0 and self._a is None:
            # the actuators are taken to be at the first command (they settle within a few lags)
            self._a, self._a_t = np.array(u, dtype=float), float(t)
        self._sent.append((float(t), np.array(u, dtype=float)))
        keep = t - self.delay_s
        if self.lag_s > 0:
            keep = min(keep, self._a_t)
        if self._prev is not None:
            keep = min(keep, self._prev[0] - self.delay_s)
        while len(self._sent) > 1 and self._sent[1][0] <= keep:
            self._sent.popleft()

    def _integrate(self, z: np.ndarray, t0: float, t1: float, p: np.ndarray) -> np.ndarray:
        """``z`` (state, and actuators with a lag) carried from send time ``t0`` to ``t1`` (s)."""
        assert self._rk4 is not None
        sent = list(self._sent)
        pb = np.r_[p, self.bias]
        for k, (tk, uk) in enumerate(sent):
            t_end = sent[k + 1][0] if k + 1 < len(sent) else t1
            a, b = max(tk, t0), min(t_end, t1)
            if b <= a:
                continue
            n = max(1, math.ceil((b - a) / self.max_step_s - 1e-9))
            h = (b - a) / n
            for _ in range(n):
                z = np.asarray(self._rk4(z, uk, pb, h)).reshape(-1)
        return z

    def _learn_bias(self, t: float, x: np.ndarray, p: np.ndarray) -> None:
        """Fold the previous measurement's one-step prediction error into :attr:`bias`."""
        prev = self._prev
        if prev is None or self.bias_tau_s <= 0 or t <= prev[0]:
            return
        t_prev, x_prev, a_prev = prev
        z = x_prev if a_prev is None else np.r_[x_prev, a_prev]
        d = self.delay_s
        saved, self.bias = self.bias, np.zeros_like(self.bias)
        xp = self._integrate(z, t_prev - d, t - d, p)[: self._nx]
        self.bias = saved
        r = (x[self._idx] - xp[self._idx]) / (t - t_prev)
        if np.all(np.isfinite(r)):
            self.bias = self.bias + min(1.0, (t - t_prev) / self.bias_tau_s) * (r - self.bias)

    def predict(self, t: float, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The measured state ``x`` carried ``delay_s`` forward to send time ``t`` (s) at model
        parameters ``p``; ``x`` itself without a delay, a command history or a finite result."""
        x0 = np.asarray(x, dtype=float)
        if self._rk4 is None or not self._sent:
            return x0
        t0 = t - self.delay_s
        a0 = self._lagged(t0) if self.lag_s > 0 else None
        self._learn_bias(t, x0, p)
        self._prev = (float(t), x0.copy(), None if a0 is None else a0.copy())
        z = self._integrate(x0 if a0 is None else np.r_[x0, a0], t0, t, p)
        xk = z[: self._nx]
        if a0 is not None:
            self.actuators = z[self._nx :]
        return xk if np.all(np.isfinite(xk)) else x0


class AlignedInputs:
    """An estimator whose input stream is aligned with its measurements: the inputs it is given
    (the commands applied at the actuators) are delayed by the measurement's declared age and
    filtered through the actuators' declared first-order lag, so that the input paired with a
    measurement is the one that acted on the state it measures.

    Parameters
    ----------
    inner : the estimator (:class:`~aerolearn.interfaces.Estimator`)
    delay_s : the declared age of a measurement, s
    lag_s : the actuators' declared time constant, s
    """

    def __init__(self, inner: Estimator, delay_s: float, lag_s: float) -> None:
        require(math.isfinite(delay_s) and delay_s >= 0, "delay_s", "must be >= 0 (s)")
        require(math.isfinite(lag_s) and lag_s >= 0, "lag_s", "must be >= 0 (s)")
        self.inner = inner
        self.name = inner.name
        self.rate_hz = inner.rate_hz
        self.delay_s, self.lag_s = float(delay_s), float(lag_s)
        self.reset()

    def __getattr__(self, name: str) -> Any:
        # the wrapped estimator's attributes (bounds, config, ...) read through
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        """Forget the input history and reset the inner estimator."""
        self.inner.reset()
        #: (end time s, input): the input applied up to that time since the previous entry
        self._hist: deque[tuple[float, np.ndarray]] = deque()
        self._a: np.ndarray | None = None
        self._a_t = -math.inf

    def _aligned(self, t: float) -> np.ndarray:
        """The applied input stream at ``t - delay_s`` (s), lagged (``t`` is before the latest
        input's end); without a lag the input applied then."""
        ts = t - self.delay_s
        hist = self._hist
        if self.lag_s <= 0:
            for tk, uk in hist:
                if tk >= ts - 1e-9:
                    return uk
            return hist[-1][1]
        if self._a is None:
            self._a, self._a_t = hist[0][1].copy(), hist[0][0]
        a, ta, t_start = self._a, self._a_t, -math.inf
        for tk, uk in hist:
            lo, hi = max(t_start, ta), min(tk, ts)
            if hi > lo:
                a = uk + (a - uk) * math.exp(-(hi - lo) / self.lag_s)
            t_start = tk
        self._a, self._a_t = a, max(ta, ts)
        return a

    def update(self, t: float, measurement: np.ndarray, command: np.ndarray) -> EstimateOutput:
        """The inner estimator's update with the input aligned to ``measurement`` (class doc)."""
        if self.delay_s <= 0 and self.lag_s <= 0:
            return self.inner.update(t, measurement, command)
        self._hist.append((float(t), np.array(command, dtype=float)))
        u = self._aligned(t - 0.5 / self.rate_hz)
        # keep the entry that covers the oldest time still needed, and everything after it
        need = min(self._a_t, t - self.delay_s - 1.0 / self.rate_hz)
        while len(self._hist) > 1 and self._hist[0][0] < need:
            self._hist.popleft()
        return self.inner.update(t, measurement, u)


__all__ = ["AlignedInputs", "DelayPredictor"]
