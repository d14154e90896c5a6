"""Repeats and sweeps: a local Ray by default, an existing cluster by address, in-process for one worker."""

from aerolearn.parallel.pool import derive_seed, pmap

__all__ = ["derive_seed", "pmap"]
