"""The run log: fixed-shape NumPy arrays plus JSON metadata, saved and loaded losslessly.

A :class:`Log` is what a simulation produces and what metrics, plots, learning and tuning read.
All arrays share the first dimension ``n`` (one row per log sample, taken at the controller's
rate). Fields:

========================  ==========  ============================================================
name                      shape       meaning
========================  ==========  ============================================================
``t``                     (n,)        time, s
``state``                 (n, 12)     true plant state ``[x,y,z,u,v,w,phi,theta,psi,p,q,r]``
``meas``                  (n, 12)     measurement given to the controller (NaN where dropped)
``ref_pos``               (n, 3)      reference position, m
``ref_vel``               (n, 3)      reference world velocity, m/s
``ref_yaw``               (n,)        reference yaw, rad
``command``               (n, 4)      the controller's command (meaning: ``meta["command_kind"]``)
``actuators``             (n, 4)      actuator command sent to the rotors (rad/s; mu in rad)
``truth``                 (n, k)      true values of the quantities estimators learn
                                      (names in ``meta["truth_names"]``: m, Fx, Fy, Fz, KF, Ktau)
``estimate``              (n, e)      latest estimate (names ``meta["estimate_names"]``; e may be 0)
``ctrl/<key>``            (n,)        one column per key of the controller's info record
``est/<key>``             (n,)        one column per key of the estimator's info record
========================  ==========  ============================================================

``meta`` is JSON-serialisable: experiment, label (run label such as ``nmpc-nmhe``), seed, vehicle,
rates, ``command_lower``/``command_upper`` (bounds of ``command``), ``exit_status``, ``exit_time``,
``estimate_bounds`` (per estimate name, [lo, hi]) and anything an experiment adds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.errors import AerolearnError, LogFormatError, ShapeError

TRUTH_NAMES = ("m", "Fx", "Fy", "Fz", "KF", "Ktau")

_CORE = (
    "t",
    "state",
    "meas",
    "ref_pos",
    "ref_vel",
    "ref_yaw",
    "command",
    "actuators",
    "truth",
    "estimate",
)


#: dimensions of the core fields: 1 = (n,), 2 = (n, k); a fixed k where it is known
_CORE_DIMS: dict[str, tuple[int, int | None]] = {
    "t": (1, None),
    "state": (2, 12),
    "meas": (2, 12),
    "ref_pos": (2, 3),
    "ref_vel": (2, 3),
    "ref_yaw": (1, None),
    "command": (2, None),
    "actuators": (2, None),
    "truth": (2, None),
    "estimate": (2, None),
}


def _check_loaded(
    p: Path,
    core: dict[str, np.ndarray],
    ctrl: dict[str, np.ndarray],
    est: dict[str, np.ndarray],
    meta: Any,
) -> None:
    """Refuse loaded arrays that no :meth:`Log.save` wrote (wrong type, rank or width)."""
    for name, a in [*core.items(), *ctrl.items(), *est.items()]:
        if a.dtype.kind not in "fiu":
            raise LogFormatError(f"{p}: field {name} has type {a.dtype}, expected numbers")
    for name, (ndim, width) in _CORE_DIMS.items():
        a = core[name]
        if a.ndim != ndim or (width is not None and a.shape[1] != width):
            raise LogFormatError(f"{p}: field {name} has shape {a.shape}")
    if not isinstance(meta, dict):
        raise LogFormatError(f"{p}: metadata is not a JSON object")


@dataclass
class Log:
    """A simulation log (see the module docstring for the fields)."""

    t: np.ndarray
    state: np.ndarray
    meas: np.ndarray
    ref_pos: np.ndarray
    ref_vel: np.ndarray
    ref_yaw: np.ndarray
    command: np.ndarray
    actuators: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    ctrl: dict[str, np.ndarray] = field(default_factory=dict)
    est: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in _CORE:
            a = getattr(self, name)
            if a.shape[0] != n:
                raise ShapeError(f"log field {name} has {a.shape[0]} rows, t has {n}")
        for group in (self.ctrl, self.est):
            for k, a in group.items():
                if a.shape != (n,):
                    raise ShapeError(f"log column {k} has shape {a.shape}, expected ({n},)")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def pos(self) -> np.ndarray:
        """True position (n, 3), m."""
        return self.state[:, 0:3]

    def truth_of(self, name: str) -> np.ndarray:
        """Column of ``truth`` by name."""
        return self.truth[:, list(self.meta["truth_names"]).index(name)]

    def estimate_of(self, name: str) -> np.ndarray:
        """Column of ``estimate`` by name."""
        return self.estimate[:, list(self.meta["estimate_names"]).index(name)]

    def window(self, t0: float = -np.inf, t1: float = np.inf) -> Log:
        """The rows with ``t0 <= t < t1`` (same meta)."""
        m = (self.t >= t0) & (self.t < t1)
        return Log(
            **{k: getattr(self, k)[m] for k in _CORE},
            ctrl={k: v[m] for k, v in self.ctrl.items()},
            est={k: v[m] for k, v in self.est.items()},
            meta=dict(self.meta),
        )

    def save(self, path: str | Path) -> Path:
        """Save as a compressed ``.npz`` (arrays + JSON meta); :meth:`load` restores it exactly."""
        p = Path(path)
        arrays = {k: getattr(self, k) for k in _CORE}
        arrays.update({f"ctrl/{k}": v for k, v in self.ctrl.items()})
        arrays.update({f"est/{k}": v for k, v in self.est.items()})
        arrays["__meta__"] = np.array(json.dumps(self.meta, sort_keys=True))
        with atomic_open(p, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return p

    @classmethod
    def load(cls, path: str | Path) -> Log:
        """Load a log saved by :meth:`save`.

        Raises
        ------
        LogFormatError
            if the file is missing, is not such a log, or is damaged (wrong fields, shapes or
            types, unreadable metadata); never another exception, whatever the file holds.
        """
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                if not isinstance(z, np.lib.npyio.NpzFile):
                    raise LogFormatError(f"{p}: not an .npz archive of a log")
                missing = [k for k in (*_CORE, "__meta__") if k not in z.files]
                if missing:
                    raise LogFormatError(f"{p}: not a saved log, missing {missing}")
                core = {k: z[k] for k in _CORE}
                ctrl = {k[5:]: z[k] for k in z.files if k.startswith("ctrl/")}
                est = {k[4:]: z[k] for k in z.files if k.startswith("est/")}
                meta = json.loads(str(z["__meta__"]))
            _check_loaded(p, core, ctrl, est, meta)
            return cls(**core, ctrl=ctrl, est=est, meta=meta)
        except AerolearnError as exc:
            if isinstance(exc, LogFormatError):
                raise
            raise LogFormatError(f"{p}: {exc}") from None
        except FileNotFoundError:
            raise LogFormatError(f"{p}: no such log file") from None
        except Exception as exc:  # an untrusted file may fail in any parser below us
            raise LogFormatError(
                f"{p}: not a readable saved log ({type(exc).__name__}: {exc})"
            ) from None

    def equals(self, other: Log, ignore: tuple[str, ...] = ()) -> bool:
        """Bitwise equality of all arrays and meta, except columns/meta keys named in ``ignore``."""
        for k in _CORE:
            if not np.array_equal(getattr(self, k), getattr(other, k), equal_nan=True):
                return False
        for a, b in ((self.ctrl, other.ctrl), (self.est, other.est)):
            keys = {k for k in a if k not in ignore}
            if keys != {k for k in b if k not in ignore}:
                return False
            if any(not np.array_equal(a[k], b[k], equal_nan=True) for k in keys):
                return False
        ma = {k: v for k, v in self.meta.items() if k not in ignore}
        mb = {k: v for k, v in other.meta.items() if k not in ignore}
        return ma == mb
