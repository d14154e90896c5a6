"""Learning components: Gaussian-process disturbance regression of thesis chapter 5.

See :mod:`aerolearn.learning.gp`.
"""

from aerolearn.learning.gp import (
    DisturbanceMixture,
    GaussianProcess,
    Hyperparameters,
    KernelKind,
    MixtureConfig,
    fit_hyperparameters,
)

__all__ = [
    "DisturbanceMixture",
    "GaussianProcess",
    "Hyperparameters",
    "KernelKind",
    "MixtureConfig",
    "fit_hyperparameters",
]
