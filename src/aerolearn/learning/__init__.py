"""Learning components: Gaussian-process disturbance regression of thesis chapter 5.

See :mod:`aerolearn.learning.gp` (the GP, its kernels and fit) and :mod:`aerolearn.learning.mixture`
(the long-short-term-memory mixture).
"""

from aerolearn.learning.gp import (
    GaussianProcess,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
    fit_hyperparameters,
)
from aerolearn.learning.mixture import DisturbanceMixture

__all__ = [
    "DisturbanceMixture",
    "GaussianProcess",
    "Hyperparameters",
    "KernelKind",
    "MixtureConfig",
    "fit_hyperparameters",
]
