"""Training the DNN robot model of thesis §6.4.1: its configuration, and flight data (or a user's
table or logs) to ``dataset.npz`` and ``model.pt`` (the ``tuning/train-model`` experiment and
``aerolearn tune`` both train through :func:`train_dnn`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from aerolearn import __version__
from aerolearn.atomic import write_text
from aerolearn.config import as_enum, require
from aerolearn.io.learning import ThrustModel
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning.data import collect_flights, from_logs, load_table
from aerolearn.tuning.exploration import SearchSpace
from aerolearn.tuning.model import TrainConfig, train_model
from aerolearn.tuning.tuner import vehicle_of


@dataclass(frozen=True)
class TrainModelConfig:
    """Flight data collection and DNN training.

    Attributes
    ----------
    vehicle : vehicle name or TOML path (thesis: the micro quadrotor)
    n_flights : physics-plant flights; duration : s per flight
    csv : a user log (CSV/Parquet layout of :mod:`aerolearn.tuning.data`) to train from instead
    logs : flight logs to train from instead (``.ulg``, ``.csv``/``.parquet`` in the layout of
        ``docs/logs.md``, aerolearn ``.npz`` logs; :func:`aerolearn.tuning.data.from_logs`); a
        normalized thrust becomes newtons with the vehicle's mass and ``hover_thrust``
    log_chunk_s : the logs' segments are cut into flights of at most this long, s (the
        validation split is by flight)
    hover_thrust : normalized hover thrust of the logged vehicle (0: from each log)
    max_thrust_N : thrust at full command, N (0: ``mass g / hover_thrust``)
    train : training settings
    space : the search space whose random weight sets fly half of the physics-plant flights
    profile : the world the physics-plant flights fly in (:class:`PlantProfile`): ``flight`` (the
        vehicle's mismatches; the dataset holds the sensing setup's estimate, what the NMPC saw)
        or ``ideal`` (the model's plant, the exact state)
    """

    vehicle: str = "quad-micro"
    n_flights: int = 120
    duration: float = 20.0
    csv: str = ""
    logs: tuple[str, ...] = ()
    log_chunk_s: float = 5.0
    hover_thrust: float = 0.0
    max_thrust_N: float = 0.0
    train: TrainConfig = field(default_factory=lambda: TrainConfig(max_epochs=150, patience=15))
    space: SearchSpace = field(default_factory=SearchSpace)
    profile: PlantProfile = PlantProfile.FLIGHT

    def __post_init__(self) -> None:
        object.__setattr__(self, "profile", as_enum(PlantProfile, self.profile, "profile"))
        require(self.n_flights >= 2, "n_flights", "must be >= 2")
        require(self.duration > 1, "duration", "must exceed 1 s")
        require(not (self.csv and self.logs), "logs", "give either csv or logs, not both")
        require(self.log_chunk_s >= 0, "log_chunk_s", "must be >= 0 (s; 0 = no cut)")
        require(0 <= self.hover_thrust <= 1, "hover_thrust", "must be in [0, 1] (0 = from log)")
        require(self.max_thrust_N >= 0, "max_thrust_N", "must be >= 0 (N)")


def training_provenance(cfg: TrainModelConfig, seed: int) -> dict[str, str]:
    """What a checkpoint trained from ``cfg`` records of its data (:attr:`DnnModel.provenance`)."""
    out = {"aerolearn": __version__, "seed": str(seed)}
    if cfg.csv:
        return out | {"source": "csv", "path": str(cfg.csv)}
    if cfg.logs:
        return out | {"source": "logs", "paths": ", ".join(str(p) for p in cfg.logs)}
    return out | {
        "source": "flights",
        "vehicle": str(cfg.vehicle),
        "profile": cfg.profile.value,
        "flights": str(cfg.n_flights),
        "duration_s": f"{cfg.duration:g}",
    }


def train_dnn(cfg: TrainModelConfig, out_dir: Path, seed: int, progress: bool) -> Any:
    """Collect (or read) the data, train, and write ``dataset.npz`` and ``model.pt`` to ``out_dir``."""

    out_dir.mkdir(parents=True, exist_ok=True)
    if cfg.csv:
        ds = load_table(cfg.csv)
    elif cfg.logs:
        thrust = ThrustModel(vehicle_of(cfg.vehicle).mass, cfg.hover_thrust, cfg.max_thrust_N)
        ds, notes = from_logs(
            list(cfg.logs),
            thrust=thrust,
            chunk_s=cfg.log_chunk_s,
            min_s=(cfg.train.window + 2) / 50,
        )
        write_text(out_dir / "dataset-notes.txt", "\n".join(notes) + "\n")
    else:
        ds = collect_flights(
            vehicle_of(cfg.vehicle),
            cfg.n_flights,
            cfg.duration,
            seed=seed,
            progress=progress,
            space=cfg.space,
            profile=cfg.profile,
        )
    ds.save(out_dir / "dataset.npz")
    model = train_model(ds, replace(cfg.train, seed=seed), progress=progress)
    model.provenance = training_provenance(cfg, seed)
    model.save(out_dir / "model.pt")
    return model


def quick_train_config(cfg: TrainModelConfig) -> TrainModelConfig:
    """The quick (smoke-test) version of ``cfg``: 40 flights of 20 s, at most 40 epochs.

    The smallest measured that still flies: trained on 12 flights of 10 s (the quick run before
    issue #22), every random draw flew away or crashed in some mode on the DNN plant, so a quick
    benchmark could find no positive set; on 40 flights of 20 s, 8 of 12 draws finish.
    """
    return replace(
        cfg, n_flights=40, duration=20.0, train=replace(cfg.train, max_epochs=40, patience=5)
    )
