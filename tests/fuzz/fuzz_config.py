"""atheris fuzz target: the TOML config loader (``make fuzz``; see targets.py)."""

import sys

import atheris

# the heavy dependencies first, uninstrumented: coverage is measured in aerolearn and the TOML
# parser
import casadi  # noqa: F401
import matplotlib  # noqa: F401
import numpy  # noqa: F401
import scipy.signal
import scipy.spatial  # noqa: F401

with atheris.instrument_imports(include=["aerolearn", "tomllib"]):
    import aerolearn.config
    import aerolearn.experiments.report  # noqa: F401

from targets import config_bytes


def main() -> None:
    """Run the fuzzer on :func:`targets.config_bytes` (atheris arguments from the command line)."""
    atheris.Setup(sys.argv, config_bytes)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
