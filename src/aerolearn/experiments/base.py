"""Named, seeded, reproducible experiments: the registry and the contract every experiment follows.

An experiment is a subclass of :class:`Experiment` registered with :func:`register` (the lookups,
``names``, ``get`` and ``describe``, are :mod:`aerolearn.experiments.catalog`'s, which imports
every experiment). It declares a
frozen config dataclass (its defaults are the thesis's setting; ``aerolearn show NAME`` prints them
as TOML), a quick variant for tests, and :meth:`Experiment.run`, which flies its runs and returns an
:class:`ExperimentResult`. :mod:`aerolearn.experiments.report` turns that into ``metrics.json``,
figures and ``report.md``.
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from aerolearn.interfaces import ComputeTiming
from aerolearn.log import Log

if TYPE_CHECKING:
    from _typeshed import DataclassInstance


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
    compute : how every flight of the run times its controller
        (:class:`~aerolearn.interfaces.ComputeTiming`; ``aerolearn run --realtime``:
        ``REALTIME``); :func:`aerolearn.experiments.run.run_experiment` flies
        :meth:`Experiment.run` inside :func:`aerolearn.sim.runner.compute_timing` with it, so an
        experiment need not pass it on
    """

    seed: int = 0
    quick: bool = False
    out_dir: Path = Path("runs/out")
    workers: int = 1
    address: str | None = None
    progress: bool = True
    checkpoint_dir: Path | None = None
    resume: bool = False
    compute: ComputeTiming = ComputeTiming.DECLARED


@dataclass(frozen=True)
class ThesisRow:
    """One line of the 'thesis vs ours' table of a report."""

    quantity: str
    thesis: str
    ours: str
    #: ours on the other plant profile (``aerolearn run --beside``), None when not flown
    beside: str | None = None


@dataclass
class ExperimentResult:
    """What an experiment's :meth:`~Experiment.run` returns.

    Attributes
    ----------
    runs : run label -> metrics row (see :meth:`aerolearn.experiments.metrics.RunSummary.to_json`),
        possibly extended with experiment-specific metrics
    logs : run label -> log (saved beside the report, used for the standard figures)
    figures : file stem -> matplotlib figure (experiment-specific figures)
    extra : experiment-specific metrics for ``metrics.json``
    thesis : rows comparing the thesis's numbers with ours
    notes : free-text remarks printed in the report
    beside : the same experiment flown on another plant profile (``aerolearn run --beside``):
        ``profile``, ``report`` (its own report, relative to this one), ``runs`` (its metrics
        summaries) and ``failed_runs``; None when not flown
    """

    runs: dict[str, dict[str, Any]]
    logs: dict[str, Log] = field(default_factory=dict)
    figures: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    thesis: list[ThesisRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    beside: dict[str, Any] | None = None


class FailurePolicy(enum.Enum):
    """Which runs make ``aerolearn run`` exit with status 3 (see :func:`failed_runs`)."""

    #: every run must end ``ok`` (the default): a diverged, crashed or raising run fails
    EVERY_RUN_OK = "every-run-ok"
    #: failures are what the study measures (the fault campaign): only a run that raised or
    #: commanded a non-finite value fails
    NO_EXCEPTION_NO_NON_FINITE = "no-exception-no-non-finite"


def _count(v: Any) -> float:
    """A count metric, plain or aggregated over repeats (the sum of the repeats' values)."""
    if isinstance(v, Mapping):
        return float(sum(x for x in v.get("values") or [] if isinstance(x, int | float)))
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else 0.0


def _not_ok(status: Any, what: str = "repeats") -> str | None:
    """Why an ``exit_status`` (a string, or the ``counts`` of repeats or of a cell's ``what``) is
    not all ``ok``."""
    if isinstance(status, str):
        return None if status == "ok" else status
    if isinstance(status, Mapping):
        counts = status.get("counts") or {}
        bad = {k: n for k, n in counts.items() if k not in ("ok", "None") and n}
        if bad:
            total = sum(counts.values())
            return ", ".join(f"{k} in {n} of {total} {what}" for k, n in sorted(bad.items()))
    return None


def failed_runs(
    runs: Mapping[str, Mapping[str, Any]], policy: FailurePolicy = FailurePolicy.EVERY_RUN_OK
) -> dict[str, str]:
    """Run label -> why it failed, for the runs of an :class:`ExperimentResult` (plain or
    aggregated over repeats) under ``policy``; empty when every run passes.

    A run raised when it has an ``error`` (:func:`aerolearn.experiments.flight.error_run`) or
    counts ``exceptions``; it commanded non-finite values when it counts ``non_finite_commands``;
    under :attr:`FailurePolicy.EVERY_RUN_OK` it also fails when its ``exit_status`` (or, for a
    cell of several runs such as the fault campaign's, any of its ``statuses`` counts) is not
    ``ok``.
    A run without any of these keys (a non-flight experiment) passes.
    """
    out: dict[str, str] = {}
    for label, run in runs.items():
        m = run["metrics"] if isinstance(run.get("metrics"), Mapping) else run
        why: list[str] = []
        err = m.get("error")
        if isinstance(err, Mapping):
            err = next((e for e in err.get("values") or [] if e), None)
        if err:
            why.append(f"error: {err}")
        if _count(m.get("exceptions")):
            why.append(f"raised in {_count(m.get('exceptions')):g} runs")
        if _count(m.get("non_finite_commands")):
            why.append(f"{_count(m.get('non_finite_commands')):g} non-finite commands")
        if policy is FailurePolicy.EVERY_RUN_OK and not err:
            status = _not_ok(m.get("exit_status"))
            if status:
                why.append(status)
            lost = _not_ok({"counts": m.get("statuses")}, "runs")  # a cell of several runs
            if isinstance(m.get("statuses"), Mapping) and lost:
                why.append(lost)
        if why:
            out[label] = "; ".join(why)
    return out


class Experiment(abc.ABC):
    """Base class of every named experiment."""

    #: which runs count as failures for the exit status of ``aerolearn run``
    failure_policy: ClassVar[FailurePolicy] = FailurePolicy.EVERY_RUN_OK

    #: registry name, e.g. ``"pid/circle"``
    name: ClassVar[str]
    #: one-line description for ``aerolearn list``
    description: ClassVar[str]
    #: frozen dataclass of the configuration; every field has a default
    config_cls: ClassVar[type[DataclassInstance]]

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


#: registry name -> experiment class; filled by :func:`register` as each experiment module is
#: imported. Look experiments up through :mod:`aerolearn.experiments.catalog`, which imports them
#: all.
_REGISTRY: dict[str, type[Experiment]] = {}


def register(cls: type[Experiment]) -> type[Experiment]:
    """Class decorator adding an experiment to the registry (names are unique)."""
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"experiment {cls.name!r} registered twice")
    _REGISTRY[cls.name] = cls
    return cls
