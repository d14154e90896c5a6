"""Each run label's declared computation latency, with its source (:data:`COMPUTE_LATENCY`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aerolearn.config import require


@dataclass(frozen=True)
class ComputeLatency:
    """A run label's declared computation latency.

    Attributes
    ----------
    seconds : the latency of one controller step, s
    source : where the number comes from, in plain words
    """

    seconds: float
    source: str

    @property
    def ms(self) -> float:
        """The latency, ms."""
        return 1e3 * self.seconds


#: where the measured medians below were taken (``model name`` in /proc/cpuinfo reads "AMD EPYC";
#: CPU family 25, model 1: Zen 3, an EPYC 7xx3 "Milan")
MEASURED_ON = (
    "median step time measured on a 2-core AMD EPYC (CPU family 25 model 1, Zen 3 'Milan' "
    "7xx3; /proc/cpuinfo gives no model number) (aerolearn, 2026-12), rounded up to 0.1 ms"
)

#: declared computation latency of every shipped run label (and the cascade labels of
#: ``nmhe/cascade-square``), chosen before any run; the one home of these numbers. The measured
#: medians (a 10 s hover of the tricopter-3dp, FrozenHold included): pid 0.232 ms, flc 0.141 ms,
#: flc-i 0.140 ms, sl-flc 0.144 ms.
COMPUTE_LATENCY: dict[str, ComputeLatency] = {
    "pid": ComputeLatency(0.3e-3, f"{MEASURED_ON}: 0.23 ms"),
    "flc": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "flc-i": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "sl-flc": ComputeLatency(0.2e-3, f"{MEASURED_ON}: 0.14 ms"),
    "nmpc": ComputeLatency(
        4.3e-3,
        "thesis §3.4.1.3 (Fig. 3.8h): average NMPC execution time 4.3 ms on the Raspberry Pi 3 "
        "(ACADO code)",
    ),
    "nmpc-nmhe": ComputeLatency(
        4.4e-3,
        "thesis §3.4.1.3 (Fig. 3.8h): the NMPC within NMPC-NMHE 4.4 ms on the Raspberry Pi 3 "
        "(ACADO code); the NMHE's 6.2 ms is not modelled (its estimate reaches the NMPC at once)",
    ),
    "gp-nmpc": ComputeLatency(
        6.3e-3,
        "the thesis's 4.3 ms NMPC (§3.4.1.3, Fig. 3.8h, Raspberry Pi 3, ACADO code) plus 2.0 ms "
        "for the GP update and horizon prediction, measured with `aerolearn bench gp` on a "
        "2-core AMD EPYC",
    ),
    "cascade": ComputeLatency(
        1.3e-3,
        "thesis §3.4.2: 0.6 ms H-NMPC + 0.7 ms L-NMPC on a 3.4 GHz i7 (ACADO code)",
    ),
    "cascade-nmhe": ComputeLatency(
        1.3e-3,
        "thesis §3.4.2: 0.6 ms H-NMPC + 0.7 ms L-NMPC on a 3.4 GHz i7 (ACADO code); the cascade "
        "NMHE's 2.0 ms is not modelled (its estimate reaches the controllers at once)",
    ),
}

#: the source of a user label's latency
USER_LATENCY_SOURCE = "user label: its class's compute_latency_s attribute"
USER_NO_LATENCY_SOURCE = "user label without a compute_latency_s attribute: 0"


def compute_latency(label: str, controller: Any = None) -> ComputeLatency:
    """The declared computation latency of run label ``label`` (:data:`COMPUTE_LATENCY`); for any
    other label, ``controller``'s ``compute_latency_s`` attribute (s), else 0."""
    if label in COMPUTE_LATENCY:
        return COMPUTE_LATENCY[label]
    if controller is not None:
        own = getattr(controller, "compute_latency_s", None)
        if isinstance(own, int | float) and not isinstance(own, bool):
            require(
                own >= 0 and np.isfinite(own),
                f"{label}.compute_latency_s",
                "must be a finite number of seconds >= 0",
            )
            return ComputeLatency(float(own), USER_LATENCY_SOURCE)
    return ComputeLatency(0.0, USER_NO_LATENCY_SOURCE)
