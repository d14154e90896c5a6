"""atheris fuzz target: the run-log loader ``Log.load`` (``make fuzz``; see targets.py)."""

import sys

import atheris

# coverage is measured in aerolearn and in the parsers the loader relies on (npz, zip)
with atheris.instrument_imports(include=["aerolearn", "numpy.lib", "zipfile"]):
    import aerolearn.log  # noqa: F401

from targets import log_bytes


def main() -> None:
    """Run the fuzzer on :func:`targets.log_bytes` (atheris arguments from the command line)."""
    atheris.Setup(sys.argv, log_bytes)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
