"""Flight data for the DNN robot model (thesis §6.4.1): collection, storage, user CSV/Parquet logs.

A :class:`FlightDataset` holds flights sampled at 50 Hz: for each flight the 12-state
``[x, y, z, u, v, w, phi, theta, psi, p, q, r]`` (m, m/s body, rad, rad/s) and the high-level
command ``[phi, theta, psi, F_z]`` (rad, rad, rad, N) applied from that sample to the next.
It saves to one ``.npz`` and has a content hash (:meth:`FlightDataset.hash`) that model checkpoints
carry.

Flight logs (:func:`dataset_from_log`, :func:`from_logs`): any aerolearn
:class:`~aerolearn.log.Log` — a simulator log, or a PX4 ULog / CSV / Parquet flight log in the
layout of ``docs/logs.md`` read by :mod:`aerolearn.io` — resampled to 50 Hz, with the
normalized thrust converted to newtons (``docs/learn-from-log.md``).

User tables of the dataset (:func:`load_table`, :meth:`FlightDataset.to_table`): the dataset
variant of the one table layout of :mod:`aerolearn.io.tabular` (its columns, units, reader and
writer): one row per 50 Hz sample with the named columns of
:data:`~aerolearn.io.tabular.DATASET_COLUMNS` (any order, extra columns ignored) and an optional
integer ``flight`` column separating flights (rows of one flight consecutive, in time order);
``.csv`` or ``.parquet``.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aerolearn.atomic import atomic_open
from aerolearn.config import as_enum
from aerolearn.errors import ConfigError, LogFormatError, ShapeError
from aerolearn.interfaces import ControlOutput
from aerolearn.io import load_flight_log
from aerolearn.io.learning import learning_segments
from aerolearn.io.tabular import (
    DATASET_COLUMNS,
    DATASET_COMMAND_COLUMNS,
    DATASET_STATE_COLUMNS,
    read_columns,
    write_columns,
)
from aerolearn.parallel import derive_seed
from aerolearn.references.trajectories import SequentialSetpoints, random_setpoints
from aerolearn.sim.profile import PlantProfile, World, resolve_world
from aerolearn.sim.runner import FeasibilityWarning, simulate
from aerolearn.sim.settings import RunnerConfig
from aerolearn.tuning.exploration import SearchSpace
from aerolearn.tuning.nmpc import DEFAULT_WEIGHTS, TunedNmpc, WeightSet

if TYPE_CHECKING:
    from aerolearn.tuning.exploration import SearchSpace


@dataclass
class FlightDataset:
    """Flights at a fixed sample rate.

    Attributes
    ----------
    states : list of (n_i, 12) arrays (see the module docstring)
    commands : list of (n_i, 4) arrays, the command applied from sample k to k + 1
    rate_hz : sample rate, Hz
    """

    states: list[np.ndarray]
    commands: list[np.ndarray]
    rate_hz: float = 50.0

    def __post_init__(self) -> None:
        if len(self.states) != len(self.commands) or not self.states:
            raise ShapeError("states and commands: need the same, non-zero number of flights")
        for i, (s, c) in enumerate(zip(self.states, self.commands, strict=True)):
            if s.ndim != 2 or s.shape[1] != 12 or c.shape != (s.shape[0], 4):
                raise ShapeError(f"flight {i}: expected (n, 12) states and (n, 4) commands")
            if not (np.all(np.isfinite(s)) and np.all(np.isfinite(c))):
                raise ShapeError(f"flight {i}: non-finite samples")

    @property
    def n_samples(self) -> int:
        """Total samples."""
        return int(sum(s.shape[0] for s in self.states))

    def hash(self) -> str:
        """SHA-256 (hex) of the rate and every flight's arrays."""
        h = hashlib.sha256(np.float64(self.rate_hz).tobytes())
        for s, c in zip(self.states, self.commands, strict=True):
            h.update(np.ascontiguousarray(s, np.float64).tobytes())
            h.update(np.ascontiguousarray(c, np.float64).tobytes())
        return h.hexdigest()

    def save(self, path: str | Path) -> None:
        """Save to ``path`` (.npz)."""
        arrays: dict[str, Any] = {"rate_hz": np.float64(self.rate_hz)}
        for i, (s, c) in enumerate(zip(self.states, self.commands, strict=True)):
            arrays[f"state_{i}"] = s
            arrays[f"command_{i}"] = c
        with atomic_open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> FlightDataset:
        """Load a dataset written by :meth:`save`."""
        with np.load(Path(path)) as z:
            n = sum(1 for k in z.files if k.startswith("state_"))
            return cls(
                [z[f"state_{i}"] for i in range(n)],
                [z[f"command_{i}"] for i in range(n)],
                float(z["rate_hz"]),
            )

    def split(self, val_fraction: float, seed: int = 0) -> tuple[FlightDataset, FlightDataset]:
        """Split by flight into (train, validation); at least one flight each."""
        n = len(self.states)
        if n < 2:
            raise ConfigError("split: needs at least two flights")
        order = np.random.default_rng(seed).permutation(n)
        n_val = min(n - 1, max(1, round(val_fraction * n)))
        val, tr = sorted(order[:n_val]), sorted(order[n_val:])
        return (
            FlightDataset(
                [self.states[i] for i in tr], [self.commands[i] for i in tr], self.rate_hz
            ),
            FlightDataset(
                [self.states[i] for i in val], [self.commands[i] for i in val], self.rate_hz
            ),
        )

    def to_table(self, path: str | Path) -> Path:
        """Write the dataset as a table (``.csv`` or ``.parquet``) of the dataset variant of
        :mod:`aerolearn.io.tabular` (:data:`~aerolearn.io.tabular.DATASET_COLUMNS` after
        ``flight`` and ``t``, s since the flight's start), atomically; returns the path."""
        rows = []
        for i, (s, c) in enumerate(zip(self.states, self.commands, strict=True)):
            t = np.arange(s.shape[0]) / self.rate_hz
            rows.append(np.column_stack([np.full(len(t), i), t, s, c]))
        table = np.vstack(rows)
        names = ("flight", "t", *DATASET_COLUMNS)
        return write_columns(path, {n: table[:, j] for j, n in enumerate(names)})


def load_table(path: str | Path, rate_hz: float = 50.0) -> FlightDataset:
    """Read a dataset table (CSV or Parquet, see the module docstring) as a :class:`FlightDataset`.

    Parameters
    ----------
    path : ``.csv`` or ``.parquet`` file
    rate_hz : the table's sample rate, Hz (one row per sample)

    Raises
    ------
    LogFormatError
        naming a missing column, or the file (see :func:`aerolearn.io.tabular.read_columns`).
    """
    p = Path(path)
    cols = read_columns(p)
    missing = [c for c in DATASET_COLUMNS if c not in cols]
    if missing:
        raise LogFormatError(f"{p}: missing column(s) {', '.join(missing)}")
    state = np.column_stack([cols[c] for c in DATASET_STATE_COLUMNS])
    cmd = np.column_stack([cols[c] for c in DATASET_COMMAND_COLUMNS])
    flight = cols.get("flight", np.zeros(state.shape[0]))
    cuts = np.nonzero(np.diff(flight) != 0)[0] + 1
    idx = np.split(np.arange(state.shape[0]), cuts)
    return FlightDataset([state[i] for i in idx], [cmd[i] for i in idx], rate_hz)


def dataset_from_log(
    log,
    rate_hz: float = 50.0,
    thrust=None,
    chunk_s: float = 0.0,
    min_s: float = 1.0,
    airborne: bool | None = None,
    use_meas: bool = False,
) -> tuple[FlightDataset, list[str]]:
    """The 50 Hz dataset of one aerolearn :class:`~aerolearn.log.Log`, and notes on it.

    Any log works: a simulator log with attitude-thrust commands (N), or a flight log read by
    :func:`aerolearn.io.load_flight_log` (ULog, CSV/Parquet: normalized thrust, converted with
    ``thrust``, a :class:`~aerolearn.io.learning.ThrustModel`). The log is resampled onto
    ``rate_hz`` (states linearly, commands held), the airborne part of a recorded flight kept, and
    split into flights at gaps and non-finite samples (:func:`aerolearn.io.learning.learning_segments`).

    Parameters
    ----------
    log : the log
    rate_hz : dataset rate, Hz (the DNN's: 50)
    thrust : normalized thrust -> N (recorded flights); None: mass unknown (then an error)
    chunk_s : cut each segment into flights of at most this many seconds (0: no cut), so that a
        single log gives the several flights that :meth:`FlightDataset.split` validates on
    min_s : segments (and chunks) shorter than this are dropped, s (at least the DNN's window)
    airborne, use_meas : see :func:`~aerolearn.io.learning.learning_segments`

    Raises
    ------
    LogFormatError
        naming what is missing (command kind, thrust scale, airborne part, long-enough segment).
    """

    n_min = max(2, round(min_s * rate_hz))
    data = learning_segments(
        log, rate_hz, thrust, airborne=airborne, use_meas=use_meas, min_samples=n_min
    )
    states, cmds = [], []
    step = round(chunk_s * rate_hz) if chunk_s > 0 else 0
    for seg in data.segments:
        n = len(seg.t)
        cuts = range(0, n, step) if step else [0]
        for a in cuts:
            b = min(n, a + step) if step else n
            if b - a >= n_min:
                states.append(seg.state[a:b])
                cmds.append(seg.command[a:b])
    if not states:
        raise LogFormatError(f"no flight of {min_s:g} s after cutting into {chunk_s:g} s chunks")
    notes = [*data.notes, f"{len(states)} flight(s), {sum(len(s) for s in states)} samples"]
    return FlightDataset(states, cmds, float(rate_hz)), notes


def from_logs(
    paths,
    rate_hz: float = 50.0,
    thrust=None,
    chunk_s: float = 0.0,
    min_s: float = 1.0,
) -> tuple[FlightDataset, list[str]]:
    """One dataset of several flight logs (paths or :class:`~aerolearn.log.Log` objects).

    Each log is read with :func:`aerolearn.io.load_flight_log` (``.ulg``, ``.csv``,
    ``.parquet``, ``.npz``) and converted by :func:`dataset_from_log` (same parameters); errors
    name the file.
    """

    states, cmds, notes = [], [], []
    for p in paths:
        name = getattr(p, "meta", {}).get("label", "log") if not isinstance(p, str | Path) else p
        try:
            log = p if not isinstance(p, str | Path) else load_flight_log(p, rate_hz=rate_hz)
            ds, n = dataset_from_log(log, rate_hz, thrust, chunk_s, min_s)
        except LogFormatError as exc:
            raise LogFormatError(f"{name}: {exc}") from None
        states += ds.states
        cmds += ds.commands
        notes += [f"{Path(str(name)).name}: {x}" for x in n]
    if not states:
        raise LogFormatError("from_logs: no log given")
    return FlightDataset(states, cmds, float(rate_hz)), notes


def _random_weights(rng: np.random.Generator, space: SearchSpace | None = None):
    """A log-uniform weight set over the search space (6.4), x/y within 10 % of each other."""

    sp = space or SearchSpace()

    def lu(i: int) -> float:
        lo, hi = sp.int_low * sp.scales[i], (sp.int_high + 1) * sp.scales[i]
        return float(np.exp(rng.uniform(np.log(lo), np.log(hi), 1))[0])

    wxy, wv, wa = lu(0), lu(3), lu(6)
    return WeightSet(
        (wxy, wxy * rng.uniform(0.9, 1.1), lu(2), wv, wv * rng.uniform(0.9, 1.1), lu(5)),
        (wa, wa * rng.uniform(0.9, 1.1), lu(8), lu(9)),
    )


class _Excited:
    """A controller wrapper adding seeded Gaussian noise to the command (persistent excitation)."""

    def __init__(self, inner, std: np.ndarray, seed: int) -> None:
        self.inner, self.std, self.seed = inner, np.asarray(std, float), seed
        self.name, self.rate_hz = inner.name, inner.rate_hz
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        self.inner.reset()
        self.rng = np.random.default_rng(self.seed)

    def step(self, t, measurement, reference, estimate):

        out = self.inner.step(t, measurement, reference, estimate)
        cmd = np.clip(
            out.command + self.std * self.rng.normal(size=4), self.inner.lbu, self.inner.ubu
        )
        return ControlOutput(cmd, out.kind, out.info)


def training_flight(
    vehicle,
    index: int,
    world: World,
    duration: float = 20.0,
    seed: int = 0,
    excitation: tuple[float, float, float, float] = (0.03, 0.03, 0.0, 0.3),
    random_weight_fraction: float = 0.5,
    space: SearchSpace | None = None,
    nmpc=None,
):
    """Flight ``index`` of :func:`collect_flights` (its parameters): the
    :class:`~aerolearn.log.Log` of the ch. 6 NMPC flown in ``world``
    (:func:`~aerolearn.sim.profile.resolve_world`: its mismatches as disturbances, its
    measurement given to the controller; ``meta["plant"]`` says which). ``nmpc``: a
    :class:`~aerolearn.tuning.nmpc.TunedNmpc` of ``vehicle`` to reuse (None: one is built).
    """

    tn = nmpc or TunedNmpc(vehicle)
    i = index
    rng = np.random.default_rng(derive_seed(seed, "flight", i))
    w = _random_weights(rng, space) if rng.uniform() < random_weight_fraction else DEFAULT_WEIGHTS
    ctrl = _Excited(tn.apply(w), np.asarray(excitation), derive_seed(seed, "noise", i))
    dwell = float(rng.uniform(1.5, 4.0))
    n_pts = max(2, int(np.ceil(duration / dwell)))
    start = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(0.8, 1.8)))
    pts = random_setpoints(n_pts, seed=int(rng.integers(1 << 30)), start=start, min_step=0.3)
    trans = float(rng.choice([0.0, rng.uniform(0.5, min(2.0, dwell))]))
    ref = SequentialSetpoints(points=pts, dwell=dwell, transition=trans)
    with warnings.catch_warnings():
        # stepped setpoints are infeasible by design (the data should show how the NMPC
        # handles them); the runner's warning would repeat for most of the flights
        warnings.simplefilter("ignore", FeasibilityWarning)
        return simulate(
            vehicle,
            ctrl,
            ref,
            min(duration, ref.duration),
            disturbances=world.disturbances,
            config=RunnerConfig(fly_away_m=4.0, sensors=world.sensors),
            seed=derive_seed(seed, "sim", i),
            meta={"plant": world.meta()},
        )


def collect_flights(
    vehicle,
    n_flights: int = 60,
    duration: float = 20.0,
    seed: int = 0,
    excitation: tuple[float, float, float, float] = (0.03, 0.03, 0.0, 0.3),
    random_weight_fraction: float = 0.5,
    progress: bool = False,
    space: SearchSpace | None = None,
    profile: PlantProfile = PlantProfile.FLIGHT,
) -> FlightDataset:
    """Fly the ch. 6 NMPC on the physics plant over varied trajectories and log them at 50 Hz.

    Each flight follows seeded random setpoints 0.3–1.2 m apart (held 1.5–4 s, stepped or moved
    in 0.5–2 s) starting from a random point; the NMPC uses the pre-tuned
    :data:`~aerolearn.tuning.nmpc.DEFAULT_WEIGHTS` or, in ``random_weight_fraction`` of the
    flights, a random weight set of the search space (6.4) so that the data covers the behaviour
    of the sets the tuner will try; Gaussian command noise (``excitation``: rad, rad, rad, N
    standard deviations) adds persistent excitation. A flight that crashes ends there.

    The flights fly in the world of ``profile`` for ``vehicle``
    (:func:`~aerolearn.sim.profile.resolve_world`). On ``flight`` (the default) the physics plant
    has the vehicle's mismatches, the NMPC sees the sensing setup's estimate, and the dataset
    holds that estimate (``log.meas``): the DNN learns from the estimates, as it would from a
    robot's logs (thesis §6.4.1). On ``ideal`` the plant is the model's, the NMPC sees the exact
    state, and the dataset holds it (``log.state``).

    Parameters
    ----------
    vehicle : the physics plant's vehicle
    n_flights : number of flights; duration : s per flight; seed : base seed
    excitation : command noise standard deviations (rad, rad, rad, N)
    random_weight_fraction : share of flights with a random weight set
    progress : progress bar
    space : the search space the random sets come from
        (:class:`~aerolearn.tuning.exploration.SearchSpace`; default the micro quadrotor's)
    profile : the world the flights fly in (:class:`~aerolearn.sim.profile.PlantProfile`)
    """
    from tqdm.auto import tqdm

    world = training_world(vehicle, profile)
    tn = TunedNmpc(vehicle)
    states, cmds = [], []
    for i in tqdm(range(n_flights), desc="flights", disable=not progress):
        log = training_flight(
            vehicle, i, world, duration, seed, excitation, random_weight_fraction, space, tn
        )
        seen = training_states(log)
        ok = np.all(np.isfinite(seen), axis=1) & np.all(np.isfinite(log.command), axis=1)
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        if n >= 60:
            states.append(np.asarray(seen[:n]))
            cmds.append(np.asarray(log.command[:n]))
    return FlightDataset(states, cmds, 50.0)


def training_world(vehicle, profile: PlantProfile = PlantProfile.FLIGHT) -> World:
    """The world the DNN's training flights fly in: ``profile``'s for ``vehicle``; on ``ideal``
    an exact measurement (the training flights of aerolearn before the profiles)."""
    if as_enum(PlantProfile, profile, "profile") is PlantProfile.IDEAL:
        return resolve_world(vehicle, PlantProfile.IDEAL, noise_std=(0.0,) * 12)
    return resolve_world(vehicle, PlantProfile.FLIGHT)


def training_states(log) -> np.ndarray:
    """The states a training flight's dataset holds: the estimate the controller saw
    (``log.meas``) on the ``flight`` profile, the true state (``log.state``) on ``ideal``."""
    plant = log.meta.get("plant") or {}
    return log.meas if plant.get("profile") == PlantProfile.FLIGHT.value else log.state
