"""The plant: the 12-state rigid body, rotor dynamics and the low-level loop, compiled from CasADi.

The plant's state is the 12-state rigid body plus the low-level loop's memory and the rotors'
actual speeds (the *extended state*, :data:`EXT_SIZE` entries)::

    [ x(12) | rate integrators(3) | previous rate errors(3) | actuators(4) | max impact speed(1) ]

One *tick* is one low-level period: the attitude P + rate PID (or a direct actuator command) is
evaluated once, then ``substeps`` plant steps of ``dt`` are integrated with RK4 on
:func:`aerolearn.models.rigid_body_ode` — the same symbolic model the controllers use. Rotor speeds
follow their commands through a first-order lag, ground effect (a
:class:`~aerolearn.sim.disturbances.GroundEffect` model) scales K_F by the height, and the ground is a floor: touching it zeroes the velocities and records the impact
speed. The tick functions are generated to C with a small loop over ticks and compiled with gcc once
(< 1 s; cached by a hash of the generated source under ``$AEROLEARN_CACHE`` or
``~/.cache/aerolearn``), so a whole chunk between two controller events is one call; without a
compiler the CasADi virtual machine evaluates them tick by tick.

The runner's chunks go through :meth:`PlantModel.advance_chunk`: at every disturbance tick inside
a chunk the C loop checks the run's physical exits (stopping there) and evaluates the disturbance
effects with the flight's compiled effect function (:mod:`aerolearn.sim.effects`, a separate
library whose address it is given, so that the plant's library does not depend on the
disturbances).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import casadi as ca
import numpy as np

from aerolearn.cbuild import c_compiler, cache_dir, compile_shared
from aerolearn.config import require
from aerolearn.errors import SolverError
from aerolearn.models.allocation import allocation_matrix
from aerolearn.models.dynamics import NX, rigid_body_ode
from aerolearn.models.layout import ATT, RATES, STATE, VEL
from aerolearn.models.params import VehicleKind, VehicleParams
from aerolearn.sim.disturbances import AIR_DENSITY, GroundEffect, RotorDrag
from aerolearn.sim.lowlevel import LowLevelConfig, attitude_pid_expr

#: size of the plant's extended state
EXT_SIZE = NX + 3 + 3 + 4 + 1
#: size of the per-chunk effect vector [m, KF, Ktau, fx, fy, fz, tx, ty, tz]
EFFECT_SIZE = 9


@dataclass(frozen=True)
class PlantConfig:
    """Integration settings of the plant.

    Attributes
    ----------
    dt : plant integration step, s (default 1 ms)
    low_level : the attitude loop (its rate must divide the plant rate)
    compile : compile the step functions to C (falls back to CasADi's VM when gcc is missing)
    """

    dt: float = 0.001
    low_level: LowLevelConfig = field(default_factory=LowLevelConfig)
    compile: bool = True

    def __post_init__(self) -> None:
        require(0 < self.dt <= 0.01, "plant.dt", "must be in (0, 0.01] s")
        sub = 1.0 / (self.low_level.rate_hz * self.dt)
        require(
            abs(sub - round(sub)) < 1e-9 and round(sub) >= 1,
            "plant.low_level.rate_hz",
            f"the plant rate {1 / self.dt:g} Hz must be a multiple of the low-level rate",
        )

    @property
    def substeps(self) -> int:
        """Plant steps per low-level tick."""
        return round(1.0 / (self.low_level.rate_hz * self.dt))

    @property
    def tick(self) -> float:
        """Duration of one tick, s."""
        return self.substeps * self.dt


def _allocation_expr(vehicle: VehicleParams, fz, tau):
    inv = ca.DM(np.linalg.inv(allocation_matrix(vehicle)))
    s = inv @ ca.vertcat(fz, tau)
    wmax2 = vehicle.omega_max**2
    if vehicle.kind is VehicleKind.QUADROTOR:
        return ca.sqrt(ca.fmin(ca.fmax(s, 0), wmax2))
    o12 = ca.sqrt(ca.fmin(ca.fmax(s[0:2], 0), wmax2))
    o3 = ca.sqrt(ca.fmin(ca.sqrt(s[2] ** 2 + s[3] ** 2), wmax2))
    mu = ca.fmin(ca.fmax(ca.atan2(s[3], s[2]), -vehicle.mu_max), vehicle.mu_max)
    return ca.vertcat(o12, o3, mu)


def _clip_actuators(vehicle: VehicleParams, u):
    if vehicle.kind is VehicleKind.QUADROTOR:
        return ca.fmin(ca.fmax(u, 0), vehicle.omega_max)
    return ca.vertcat(
        ca.fmin(ca.fmax(u[0:3], 0), vehicle.omega_max),
        ca.fmin(ca.fmax(u[3], -vehicle.mu_max), vehicle.mu_max),
    )


def _drag_ode(f: ca.Function, drag: RotorDrag | None) -> ca.Function:
    """``f`` with the drag of ``drag`` added to its translational acceleration (``f`` itself
    without drag)."""
    if drag is None or (not any(drag.coefficients) and drag.drag_area_m2 == 0):
        return f
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", f.size1_in(1))
    p = ca.SX.sym("p", f.size1_in(2))
    v = x[VEL]  # body-frame velocity: the drag is written in the body frame directly
    a_rotor = -ca.DM(np.asarray(drag.coefficients, dtype=float)) * v
    speed = ca.sqrt(ca.sumsqr(v) + 1e-12)
    a_body = -0.5 * AIR_DENSITY * drag.drag_area_m2 * speed * v / p[0]
    xdot = f(x, u, p) + ca.vertcat(ca.DM.zeros(3), a_rotor + a_body, ca.DM.zeros(6))
    return ca.Function("rigid_body_drag", [x, u, p], [xdot])


def build_tick_functions(
    vehicle: VehicleParams,
    cfg: PlantConfig,
    ground_effect: GroundEffect | None,
    motor_tau: float,
    drag: RotorDrag | None = None,
) -> tuple[ca.Function, ca.Function]:
    """Symbolic one-tick functions ``(attitude_mode, actuator_mode)``: ``(z, cmd, eff) -> z+``.

    ``drag`` (:class:`~aerolearn.sim.disturbances.RotorDrag`, None: none) is added to the rigid
    body's acceleration inside the integrator, so that it acts at every 1 ms step.
    """
    f = _drag_ode(rigid_body_ode(vehicle), drag)
    z = ca.SX.sym("z", EXT_SIZE)
    cmd = ca.SX.sym("cmd", 4)
    eff = ca.SX.sym("eff", EFFECT_SIZE)
    x, integ, prev, act, impact = z[STATE], z[12:15], z[15:18], z[18:22], z[22]
    dt_ll = cfg.tick
    inertia_diag = np.diag(vehicle.inertia)
    torque, integ_new, err = attitude_pid_expr(
        cfg.low_level,
        inertia_diag,
        vehicle.max_torque,
        x[ATT],
        x[RATES],
        cmd[0:3],
        integ,
        prev,
        dt_ll,
    )
    u_att = _allocation_expr(vehicle, cmd[3], torque)
    u_act = _clip_actuators(vehicle, cmd)
    alpha = 1.0 if motor_tau <= 0 else 1.0 - math.exp(-cfg.dt / motor_tau)
    h = cfg.dt

    def integrate(u_cmd, integ_out, err_out):
        xk, ak, imp = x, act, impact
        for _ in range(cfg.substeps):
            ak = ak + alpha * (u_cmd - ak)
            kf = eff[1]
            if ground_effect is not None:
                kf = kf * ground_effect.ratio(xk[2], vehicle)
            p = ca.vertcat(eff[0], kf, eff[2], eff[3:9])
            k1 = f(xk, ak, p)
            k2 = f(xk + h / 2 * k1, ak, p)
            k3 = f(xk + h / 2 * k2, ak, p)
            k4 = f(xk + h * k3, ak, p)
            xn = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            below = xn[2] < 0
            speed = ca.norm_2(xn[VEL])
            imp = ca.if_else(below, ca.fmax(imp, speed), imp)
            floor = ca.vertcat(xn[0:2], 0, ca.DM.zeros(3), xn[ATT], ca.DM.zeros(3))
            xk = ca.if_else(below, floor, xn)
        return ca.vertcat(xk, integ_out, err_out, ak, imp)

    att = ca.Function("tick_att", [z, cmd, eff], [integrate(u_att, integ_new, err)])
    act_f = ca.Function("tick_act", [z, cmd, eff], [integrate(u_act, integ, prev)])
    return att, act_f


_WRAPPER = r"""
#include <string.h>
#include <math.h>
#include "aerolearn_plant.c"
#define AEROLEARN_EXT %(ext)d
static casadi_real aerolearn_w[%(sz_w)d];
static casadi_int aerolearn_iw[%(sz_iw)d + 1];
typedef int (*aerolearn_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
/* the disturbance ticks of a chunk (aerolearn.sim.plant.ChunkEvents) */
typedef struct {
  long long k0;          /* tick at the chunk's start */
  long long every;       /* disturbance period, ticks */
  double tick;           /* s */
  double max_impact;     /* m/s: the run's crash limits */
  double max_tilt;       /* rad */
  void* fn;              /* the effect function (aerolearn.sim.effects) or NULL */
  const double* base;    /* m, KF, Ktau, 0 */
  const double* p;       /* run parameters */
  double* rows;          /* the tables' current rows (scratch) */
  long long ntab;
  const double* tab_dt;
  const long long* tab_n;
  const long long* tab_w;
  const double* const* tab;
  casadi_int* iw;
  double* w;
} aerolearn_events;

int aerolearn_advance(casadi_real* z, const casadi_real* cmd, const casadi_real* eff, int ticks, int mode) {
  casadi_real zn[AEROLEARN_EXT];
  const casadi_real* arg[8];
  casadi_real* res[4];
  int k, flag = 0;
  for (k = 0; k < ticks; ++k) {
    arg[0] = z; arg[1] = cmd; arg[2] = eff; res[0] = zn;
    flag = mode ? tick_att(arg, res, aerolearn_iw, aerolearn_w, 0)
                : tick_act(arg, res, aerolearn_iw, aerolearn_w, 0);
    if (flag) return flag;
    memcpy(z, zn, sizeof(zn));
  }
  return 0;
}

/* the runner's physical exit (non-finite, impact, tilt), as Flight.physical_exit */
static int aerolearn_exits(const casadi_real* z, const aerolearn_events* ev) {
  int i;
  for (i = 0; i < AEROLEARN_EXT; ++i) if (!isfinite(z[i])) return 1;
  if (z[22] > ev->max_impact) return 1;
  return fabs(z[6]) > ev->max_tilt || fabs(z[7]) > ev->max_tilt;
}

/* the effects at tick k into eff: the tables' rows at t = k * tick, then the effect function */
int aerolearn_effect_at(const casadi_real* z, casadi_real* eff, long long k, const aerolearn_events* ev) {
  const casadi_real* arg[8];
  casadi_real* res[4];
  double t = (double)k * ev->tick;
  long long i, j, off = 0;
  if (!ev->fn) return 0;
  for (i = 0; i < ev->ntab; ++i) {
    j = (long long)(t / ev->tab_dt[i]);
    if (j > ev->tab_n[i] - 1) j = ev->tab_n[i] - 1;
    if (j < 0) j = 0;
    memcpy(ev->rows + off, ev->tab[i] + j * ev->tab_w[i], (size_t)ev->tab_w[i] * sizeof(double));
    off += ev->tab_w[i];
  }
  arg[0] = &t; arg[1] = z; arg[2] = ev->base; arg[3] = ev->p; arg[4] = ev->rows;
  res[0] = eff;
  return ((aerolearn_fn)ev->fn)(arg, res, ev->iw, ev->w, 0);
}

/* advance by up to `ticks` ticks; at every disturbance tick inside the chunk (and at its end) check
   the exits, stopping there, and update the effects. Returns the ticks advanced, -1 on an error. */
int aerolearn_chunk(casadi_real* z, const casadi_real* cmd, casadi_real* eff, int ticks, int mode,
                    const aerolearn_events* ev) {
  casadi_real zn[AEROLEARN_EXT];
  const casadi_real* arg[8];
  casadi_real* res[4];
  long long kk;
  int k, flag = 0;
  for (k = 1; k <= ticks; ++k) {
    arg[0] = z; arg[1] = cmd; arg[2] = eff; res[0] = zn;
    flag = mode ? tick_att(arg, res, aerolearn_iw, aerolearn_w, 0)
                : tick_act(arg, res, aerolearn_iw, aerolearn_w, 0);
    if (flag) return -1;
    memcpy(z, zn, sizeof(zn));
    kk = ev->k0 + k;
    if (ev->every > 0 && kk %% ev->every == 0) {
      if (aerolearn_exits(z, ev)) return k;
      if (aerolearn_effect_at(z, eff, kk, ev)) return -1;
    }
  }
  return ticks;
}
"""


class _EventsStruct(ctypes.Structure):
    """The C ``aerolearn_events`` of the wrapper."""

    _fields_ = [
        ("k0", ctypes.c_longlong),
        ("every", ctypes.c_longlong),
        ("tick", ctypes.c_double),
        ("max_impact", ctypes.c_double),
        ("max_tilt", ctypes.c_double),
        ("fn", ctypes.c_void_p),
        ("base", ctypes.c_void_p),
        ("p", ctypes.c_void_p),
        ("rows", ctypes.c_void_p),
        ("ntab", ctypes.c_longlong),
        ("tab_dt", ctypes.c_void_p),
        ("tab_n", ctypes.c_void_p),
        ("tab_w", ctypes.c_void_p),
        ("tab", ctypes.c_void_p),
        ("iw", ctypes.c_void_p),
        ("w", ctypes.c_void_p),
    ]


class ChunkEvents:
    """What the plant's C loop does at the disturbance ticks of one flight.

    At every tick ``k`` with ``k % every == 0`` inside a chunk (and at its end) the loop checks the
    runner's physical exits (a non-finite state, an impact faster than ``max_impact`` m/s, roll or
    pitch beyond ``max_tilt`` rad), stopping there, then evaluates the disturbance effects at
    ``t = k * tick`` with ``effect`` (an :class:`aerolearn.sim.effects.CompiledEffect`; None: the
    effects stay as they are). Holds the arrays the C side reads.
    """

    def __init__(
        self,
        every: int,
        tick: float,
        max_impact: float,
        max_tilt: float,
        effect=None,
        base: Sequence[float] = (0.0, 0.0, 0.0),
        params: np.ndarray | None = None,
        tables: Sequence[tuple[float, np.ndarray]] = (),
    ):
        st = _EventsStruct()
        st.every, st.tick = int(every), float(tick)
        st.max_impact, st.max_tilt = float(max_impact), float(max_tilt)
        self._keep: list = []

        def addr(a: np.ndarray) -> int:
            self._keep.append(a)
            return int(a.ctypes.data)

        if effect is not None:
            st.fn = effect.address
            st.base = addr(np.array([*base, 0.0], dtype=float))
            st.p = addr(np.ascontiguousarray(params if params is not None else [0.0], dtype=float))
            widths = [int(rows.shape[1]) for _, rows in tables]
            st.rows = addr(np.zeros(max(1, sum(widths))))
            st.ntab = len(tables)
            st.tab_dt = addr(np.array([dt for dt, _ in tables] or [1.0], dtype=float))
            st.tab_n = addr(np.array([len(r) for _, r in tables] or [1], dtype=np.int64))
            st.tab_w = addr(np.array(widths or [1], dtype=np.int64))
            datas = [np.ascontiguousarray(r, dtype=float) for _, r in tables]
            st.tab = addr(np.array([addr(d) for d in datas] or [0], dtype=np.uintp))
            st.iw = addr(np.zeros(max(1, effect.sz_iw) + 1, dtype=np.int64))
            st.w = addr(np.zeros(max(1, effect.sz_w) + 1))
        self.struct = st
        self.ref = ctypes.byref(st)
        self.has_effect = effect is not None


def _compile(att: ca.Function, act: ca.Function):
    """Compile both tick functions and the C loops over ticks; returns the library or None."""
    if c_compiler() is None:
        return None
    cg = ca.CodeGenerator("aerolearn_plant.c", {"with_header": False})
    cg.add(att)
    cg.add(act)
    with tempfile.TemporaryDirectory() as tmp:
        gen = Path(cg.generate(tmp + os.sep))
        sizes = {
            "ext": EXT_SIZE,
            "sz_w": max(att.sz_w(), act.sz_w()) + 1,
            "sz_iw": max(att.sz_iw(), act.sz_iw()),
        }
        wrapper = Path(tmp) / "aerolearn_advance.c"
        wrapper.write_text(_WRAPPER % sizes)
        version = ca.__version__.encode()  # type: ignore[attr-defined]  # casadi's stubs omit it
        digest = hashlib.sha256(gen.read_bytes() + wrapper.read_bytes() + version)
        so = cache_dir("plant") / f"plant_{digest.hexdigest()[:20]}.so"
        try:
            compile_shared([wrapper], so, include=[Path(tmp)])
        except SolverError as exc:
            warnings.warn(f"plant compilation failed ({exc}); using CasADi's VM", stacklevel=3)
            return None
    lib = ctypes.CDLL(str(so))
    # addresses as plain ints: ``ndarray.ctypes.data_as`` costs ~10 us a call, three per advance
    vp, ci = ctypes.c_void_p, ctypes.c_int
    lib.aerolearn_advance.argtypes = [vp, vp, vp, ci, ci]
    lib.aerolearn_advance.restype = ci
    lib.aerolearn_chunk.argtypes = [vp, vp, vp, ci, ci, vp]
    lib.aerolearn_chunk.restype = ci
    lib.aerolearn_effect_at.argtypes = [vp, vp, ctypes.c_longlong, vp]
    lib.aerolearn_effect_at.restype = ci
    return lib


class PlantModel:
    """Compiled tick functions of one vehicle and plant configuration (reusable across runs)."""

    _memo: ClassVar[dict[tuple, PlantModel]] = {}

    def __init__(
        self,
        vehicle: VehicleParams,
        cfg: PlantConfig,
        ground_effect: GroundEffect | None,
        motor_tau: float,
        drag: RotorDrag | None = None,
    ):
        self.vehicle, self.cfg = vehicle, cfg
        self._att, self._act = build_tick_functions(vehicle, cfg, ground_effect, motor_tau, drag)
        self._lib = _compile(self._att, self._act) if cfg.compile else None
        self._c = self._lib.aerolearn_advance if self._lib is not None else None
        self.compiled = self._lib is not None
        fz, tau = ca.SX.sym("fz"), ca.SX.sym("tau", 3)
        self._alloc = ca.Function("alloc", [fz, tau], [_allocation_expr(vehicle, fz, tau)])

    def steady_actuators(self, command: np.ndarray, attitude_mode: bool) -> np.ndarray:
        """The actuators (4,) that deliver ``command`` with no torque: the rotor speeds (and tail
        tilt) of its thrust in attitude mode, the clipped command itself in actuator mode. A
        flight starts with its rotors there, as a vehicle already flying has them."""
        cmd = np.asarray(command, dtype=float)
        if attitude_mode:
            return np.asarray(self._alloc(float(cmd[3]), np.zeros(3))).ravel()
        v = self.vehicle
        lo = np.array([0.0, 0.0, 0.0, -v.mu_max if v.kind is VehicleKind.TRICOPTER else 0.0])
        return np.clip(
            cmd,
            lo,
            v.omega_max if v.kind is VehicleKind.QUADROTOR else [v.omega_max] * 3 + [v.mu_max],
        )

    @classmethod
    def get(
        cls,
        vehicle: VehicleParams,
        cfg: PlantConfig,
        ground_effect: GroundEffect | None,
        motor_tau: float,
        drag: RotorDrag | None = None,
    ) -> PlantModel:
        """Memoised constructor (one compile per process and configuration)."""
        key = (vehicle, cfg, ground_effect, float(motor_tau), drag)
        if key not in cls._memo:
            cls._memo[key] = cls(vehicle, cfg, ground_effect, motor_tau, drag)
        return cls._memo[key]

    def advance(
        self, z: np.ndarray, cmd: np.ndarray, eff: np.ndarray, ticks: int, attitude_mode: bool
    ) -> np.ndarray:
        """Advance the extended state by ``ticks`` ticks with a constant command and effect.

        Returns a new array; inputs are not modified.
        """
        z = np.array(z, dtype=float)
        if ticks <= 0:
            return z
        if self._c is not None:
            c = np.ascontiguousarray(cmd, dtype=float)  # both alive across the call
            e = np.ascontiguousarray(eff, dtype=float)
            flag = self._c(
                z.ctypes.data, c.ctypes.data, e.ctypes.data, int(ticks), int(attitude_mode)
            )
            if flag:
                z[:] = np.nan
            return z
        fn = self._att if attitude_mode else self._act
        for _ in range(ticks):
            z = fn(z, cmd, eff).full().ravel()
        return z

    def advance_chunk(
        self,
        z: np.ndarray,
        cmd: np.ndarray,
        eff: np.ndarray,
        k0: int,
        ticks: int,
        attitude_mode: bool,
        events: ChunkEvents,
    ) -> int:
        """Advance ``z`` (EXT_SIZE,) in place from tick ``k0`` by up to ``ticks`` ticks with the
        constant command ``cmd``, doing ``events``' work at each disturbance tick (the exits,
        where it stops, and the effects, written into ``eff`` (EFFECT_SIZE,) in place).

        Compiled plants only (``compiled``); ``z``, ``cmd`` and ``eff`` are C-contiguous float64.
        Returns the ticks advanced (``ticks`` unless an exit stopped it); an error of the
        generated code sets ``z`` to NaN.
        """
        assert self._lib is not None
        if ticks <= 0:
            return 0
        events.struct.k0 = int(k0)
        done = self._lib.aerolearn_chunk(
            z.ctypes.data,
            cmd.ctypes.data,
            eff.ctypes.data,
            int(ticks),
            int(attitude_mode),
            events.ref,
        )
        if done < 0:
            z[:] = np.nan
            return int(ticks)
        return int(done)

    def effect_at(self, z: np.ndarray, eff: np.ndarray, k: int, events: ChunkEvents) -> None:
        """Write the effects at tick ``k`` of the state ``z`` into ``eff`` (compiled plants; what
        :meth:`advance_chunk` does at a disturbance tick)."""
        assert self._lib is not None
        if self._lib.aerolearn_effect_at(z.ctypes.data, eff.ctypes.data, int(k), events.ref):
            eff[:] = np.nan
