"""Named, seeded, reproducible experiments: the registry and the contract every experiment follows.

An experiment is a subclass of :class:`Experiment` registered with :func:`register`. It declares a
frozen config dataclass (its defaults are the thesis's setting; ``aerolearn show NAME`` prints them
as TOML), a quick variant for tests, and :meth:`Experiment.run`, which flies its runs and returns an
:class:`ExperimentResult`. :mod:`aerolearn.experiments.report` turns that into ``metrics.json``,
figures and ``report.md``.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from aerolearn.errors import UnknownExperimentError
from aerolearn.sim.log import Log


@dataclass(frozen=True)
class RunContext:
    """How an experiment is being run.

    Attributes
    ----------
    seed : base seed; derive per-run seeds with :func:`aerolearn.parallel.derive_seed`
    quick : shortened run for tests
    out_dir : where the report goes (experiments may write extra files there)
    workers : Ray workers for internal repeats/sweeps (1 = in-process)
    address : Ray cluster address, or None for a local Ray
    progress : show progress bars
    checkpoint_dir : where repeats and sweeps store finished runs (None: nowhere); a run resumed
        with the same directory skips what is already there
    resume : the run was asked to resume (``--resume``): an experiment that keeps its finished
        work beside the report (the tuning sessions' ``sessions.sqlite``) may pick it up from there
        once the checkpoints of a finished run are gone
    """

    seed: int = 0
    quick: bool = False
    out_dir: Path = Path("runs/out")
    workers: int = 1
    address: str | None = None
    progress: bool = True
    checkpoint_dir: Path | None = None
    resume: bool = False


@dataclass(frozen=True)
class ThesisRow:
    """One line of the 'thesis vs ours' table of a report."""

    quantity: str
    thesis: str
    ours: str


@dataclass
class ExperimentResult:
    """What an experiment's :meth:`~Experiment.run` returns.

    Attributes
    ----------
    runs : run label -> metrics summary (see :func:`aerolearn.experiments.metrics.summary`),
        possibly extended with experiment-specific metrics
    logs : run label -> log (saved beside the report, used for the standard figures)
    figures : file stem -> matplotlib figure (experiment-specific figures)
    extra : experiment-specific metrics for ``metrics.json``
    thesis : rows comparing the thesis's numbers with ours
    notes : free-text remarks printed in the report
    """

    runs: dict[str, dict[str, Any]]
    logs: dict[str, Log] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    thesis: list[ThesisRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class Experiment(abc.ABC):
    """Base class of every named experiment."""

    #: registry name, e.g. ``"pid/circle"``
    name: ClassVar[str]
    #: one-line description for ``aerolearn list``
    description: ClassVar[str]
    #: frozen dataclass of the configuration; every field has a default
    config_cls: ClassVar[type]

    def default_config(self) -> Any:
        """The full default configuration."""
        return self.config_cls()

    def quick_config(self, cfg: Any) -> Any:
        """A shortened variant of ``cfg`` for tests (default: unchanged)."""
        return cfg

    def describe(self, cfg: Any) -> str:
        """The report's opening sentence for a run with ``cfg``.

        Generated from the configuration that flew, so that a changed value (another fan level,
        other drops, another vehicle) is what the report says. ``description`` stays the fixed
        catalogue line of ``aerolearn list``; experiments whose description states a scenario or
        controller value override this method.
        """
        return self.description

    @abc.abstractmethod
    def run(self, cfg: Any, ctx: RunContext) -> ExperimentResult:
        """Fly the experiment's runs and return their results."""


def versus(labels: Sequence[str]) -> str:
    """The run labels of a report's opening sentence: ``"nmpc vs nmpc-nmhe"``."""
    return " vs ".join(labels) if labels else "no run label"


def grams(masses_kg: Sequence[float]) -> str:
    """Masses in kg as ``"86 -> 114 g"`` for a report sentence (``"none"`` for no mass)."""
    return " -> ".join(f"{1000 * m:.0f}" for m in masses_kg) + " g" if masses_kg else "none"


def drop_count(drops: Sequence[float]) -> str:
    """``"one payload drop"``, ``"four payload drops"``, ``"12 payload drops"``."""
    words = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine")
    n = len(drops)
    return f"{words[n] if n < len(words) else n} payload drop{'' if n == 1 else 's'}"


_REGISTRY: dict[str, type[Experiment]] = {}


def register(cls: type[Experiment]) -> type[Experiment]:
    """Class decorator adding an experiment to the registry (names are unique)."""
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"experiment {cls.name!r} registered twice")
    _REGISTRY[cls.name] = cls
    return cls


def _load_all() -> None:
    # importing the package imports every experiment module, which registers them
    import aerolearn.experiments.catalog  # noqa: F401


def names() -> list[str]:
    """All registered experiment names, sorted."""
    _load_all()
    return sorted(_REGISTRY)


def get(name: str) -> Experiment:
    """An instance of the experiment registered as ``name``."""
    _load_all()
    if name not in _REGISTRY:
        raise UnknownExperimentError(
            f"no experiment {name!r}; available: {', '.join(sorted(_REGISTRY))}"
        )
    return _REGISTRY[name]()


def describe() -> list[tuple[str, str]]:
    """``(name, description)`` of every experiment."""
    return [(n, get(n).description) for n in names()]
