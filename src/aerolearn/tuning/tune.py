"""``aerolearn tune``: tune the ch. 6 NMPC for a user's vehicle and flight character.

Steps: a DNN model (given, trained from the user's flight logs or CSV/Parquet table, or trained on physics-plant
flights of the vehicle), ``sessions`` active-exploration sessions on the DNN plant (Algorithm 1,
eps 0.5, lambda 20 %, heuristic on) graded with the chosen :class:`FlightCharacter`, and the best
sets written as :class:`~aerolearn.control.nmpc.PositionNmpcConfig` TOML files (``OUT`` is the
best, ``OUT`` with ``-2``, ``-3``... before the suffix the next ones).
"""

from __future__ import annotations

from pathlib import Path

from aerolearn.atomic import write_text
from aerolearn.config import dumps_toml
from aerolearn.models.params import VehicleParams
from aerolearn.parallel import derive_seed, pmap
from aerolearn.sim.profile import PlantProfile
from aerolearn.tuning.episodes import FlightModesConfig
from aerolearn.tuning.exploration import ExplorationConfig, SearchSpace
from aerolearn.tuning.grading import FlightCharacter, GradingConfig
from aerolearn.tuning.nmpc import WeightSet, nmpc_config
from aerolearn.tuning.training import TrainModelConfig, quick_train_config, train_dnn
from aerolearn.tuning.tuner import SessionSpec, session_task, vehicle_of


def tune(
    vehicle: str,
    out: str | Path,
    character: FlightCharacter = FlightCharacter.NEUTRAL,
    episodes: int = 500,
    sessions: int = 1,
    n_best: int = 3,
    model: str | None = None,
    data: str | None = None,
    logs: list[str] | None = None,
    seed: int = 0,
    workers: int = 1,
    address: str | None = None,
    quick: bool = False,
    progress: bool = True,
    space: SearchSpace | None = None,
    profile: PlantProfile = PlantProfile.FLIGHT,
) -> list[Path]:
    """Tune and write the best weight sets; returns the written TOML paths (best first).

    Parameters
    ----------
    vehicle : vehicle name or TOML path
    out : TOML file of the best set
    character : flight character (criterion weights)
    episodes, sessions : episodes per session, sessions (in parallel with ``workers``)
    n_best : how many sets to write
    model : DNN checkpoint (else one is trained next to ``out``)
    data : user table (CSV/Parquet, :mod:`aerolearn.tuning.data` layout) to train the model from
    logs : flight logs (``.ulg``, ``.csv``/``.parquet`` of ``docs/logs.md``) to train it from
        (else physics-plant flights); their thrust is scaled with the vehicle's mass
    seed : base seed; workers, address : Ray
    quick : small data and training (a smoke test)
    progress : progress bars
    space : the search space (6.4) (default: the micro quadrotor's, :class:`SearchSpace`, with
        its thrust-weight scale adapted to the vehicle's mass, :meth:`SearchSpace.for_mass`)
    profile : the world of the physics-plant training flights and of the sessions' measurement
        (:class:`~aerolearn.sim.profile.PlantProfile`; see :mod:`aerolearn.experiments.tuning`)
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = out.parent / f"{out.stem}-work"
    veh = vehicle_of(vehicle)
    space = space or SearchSpace().for_mass(veh.mass)
    if not model:
        cfg = TrainModelConfig(
            vehicle=vehicle, csv=data or "", logs=tuple(logs or ()), space=space, profile=profile
        )
        if quick:
            cfg = quick_train_config(cfg)
        train_dnn(cfg, work, derive_seed(seed, "data"), progress)
        model = str(work / "model.pt")
    specs = [
        SessionSpec(
            f"tune_{i}",
            str(work / "sessions.sqlite"),
            model,
            vehicle,
            ExplorationConfig(episodes=episodes, seed=derive_seed(seed, "tune", i), space=space),
            modes=FlightModesConfig(profile=profile),
            grading=GradingConfig(character=character),
        )
        for i in range(sessions)
    ]
    results = pmap(session_task, specs, workers, address, "sessions", progress)
    table = sorted((e for r in results for e in r.table), key=lambda e: -e.grade)
    return write_sets(veh, [(e.weights, e.grade) for e in table[:n_best]], out, character.value)


def write_sets(
    vehicle: VehicleParams,
    sets: list[tuple[list[float], float]],
    out: str | Path,
    label: str = "",
) -> list[Path]:
    """Write ``(weights (10,), grade)`` sets, best first, as PositionNmpcConfig TOML files.

    ``out`` gets the first; ``out`` with ``-2``, ``-3``... before the suffix the next ones.
    """
    out = Path(out)
    paths = []
    for k, (w, g) in enumerate(sets):
        p = out if k == 0 else out.with_name(f"{out.stem}-{k + 1}{out.suffix}")
        cfg_n = nmpc_config(vehicle, WeightSet.from_vector(w))
        head = f"# aerolearn tune: {vehicle.name}, {label}, grade {g:.3f}\n"
        write_text(p, head + dumps_toml(cfg_n))
        paths.append(p)
    return paths
