"""Exception hierarchy of aerolearn.

Every error raised on bad user input is an :class:`AerolearnError`; the message names the offending
field so that a user can fix a configuration without reading the source.
"""

from __future__ import annotations


class AerolearnError(Exception):
    """Base class of every error raised by aerolearn."""


class ConfigError(AerolearnError, ValueError):
    """A configuration (TOML file, dataclass field, CLI option) is unknown, malformed or out of range."""


class ParameterError(ConfigError):
    """A physical parameter set is not physical (e.g. non-positive mass, indefinite inertia)."""


class ShapeError(AerolearnError, ValueError):
    """An array has the wrong shape or contains non-finite values."""


class SolverError(AerolearnError, RuntimeError):
    """A solver could not be built or failed in a way that cannot be recovered by a fallback."""


class BackendUnavailableError(SolverError):
    """An optional backend (acados, do-mpc) is not installed or cannot be loaded."""


class UnknownExperimentError(AerolearnError, KeyError):
    """No experiment is registered under the requested name."""

    def __str__(self) -> str:
        # KeyError's own str() wraps the message in quotes (it expects the key, not a sentence)
        return str(self.args[0]) if len(self.args) == 1 else super().__str__()


class LogFormatError(AerolearnError, ValueError):
    """A log cannot be read: a damaged run log (:meth:`aerolearn.log.Log.save`), or a flight
    log that is truncated, misses a topic or column, or has bad timestamps."""


class OutputError(AerolearnError):
    """An artefact cannot be written: the disk is full, or another run holds the output directory.

    What was there before stays intact (artefacts are replaced atomically); ``aerolearn`` exits
    with status 4.
    """


class DiskFullError(OutputError):
    """The file system ran out of space (``ENOSPC``/``EDQUOT``) while an artefact was written."""


class OutputBusyError(OutputError):
    """Another process holds the lock of the output directory (one run per ``--out`` at a time)."""
