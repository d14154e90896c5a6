"""The cascade H-/L-NMPC labels of thesis §3.4.2 and the loop delays declared to them."""

from __future__ import annotations

from dataclasses import dataclass

from aerolearn.config import require, require_number
from aerolearn.control.cascade import CascadeNmpc, CascadeNmpcConfig
from aerolearn.control.delay import AlignedInputs
from aerolearn.estimation.cascade_nmhe import CascadeNmhe, CascadeNmheConfig
from aerolearn.interfaces import Estimator
from aerolearn.models.params import VehicleParams
from aerolearn.ocp.problem import Backend
from aerolearn.recipes.labels import Built
from aerolearn.recipes.latency import compute_latency
from aerolearn.sim.disturbances import CommandDelay, MotorLag
from aerolearn.sim.profile import World

#: the run labels of the cascade H-/L-NMPC of thesis §3.4.2 (with ``-nmhe``: and its 12-state
#: NMHE), which command the rotors; they fly the Talon tricopter (``nmhe/cascade-square``)
CASCADE_LABELS = ("cascade", "cascade-nmhe")


@dataclass(frozen=True)
class LoopDelays:
    """The delays of the rotor loop declared to the cascade labels (s; 0: none).

    Attributes
    ----------
    measurement_s : age of a measurement when it arrives (the estimate's latency)
    actuator_s : time from sending a command until it reaches the rotors (the actuator chain; the
        label's own computation latency, :data:`COMPUTE_LATENCY`, is added by the recipe)
    motor_lag_s : the rotors' (and the tilt servo's) first-order time constant
    """

    measurement_s: float = 0.0
    actuator_s: float = 0.0
    motor_lag_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("measurement_s", "actuator_s", "motor_lag_s"):
            require_number(getattr(self, name), name)
            require(0 <= getattr(self, name) <= 0.5, name, "must be in [0, 0.5] s")

    @property
    def any(self) -> bool:
        """Whether any delay is declared."""
        return self.measurement_s > 0 or self.actuator_s > 0 or self.motor_lag_s > 0


def declared_delays(world: World) -> LoopDelays:
    """The delays of ``world``'s platform, declared to the cascade: its estimate latency, its
    actuator delay (every :class:`~aerolearn.sim.disturbances.CommandDelay`) and its rotors' time
    constant (:class:`~aerolearn.sim.disturbances.MotorLag`). These are what a user measures once
    on a vehicle (a step of the rotors, the latency of the estimate); on ``ideal`` all are 0."""
    actuator = sum(d.delay_s for d in world.disturbances if isinstance(d, CommandDelay))
    lags = [d.time_constant_s for d in world.disturbances if isinstance(d, MotorLag)]
    return LoopDelays(world.sensors.delay_s, float(actuator), max(lags, default=0.0))


def build_cascade(
    label: str,
    vehicle: VehicleParams,
    backend: Backend,
    use_state_estimate: bool = False,
    delays: LoopDelays | None = None,
) -> Built:
    """The cascade controller (and, for ``cascade-nmhe``, its NMHE) of ``label`` for ``vehicle``.

    ``backend`` is the OCP backend of the three solvers; ``use_state_estimate``: ``cascade-nmhe``
    feeds back the NMHE's filtered state. The bounds are the L-NMPC's rotor bounds (rad/s) and the
    NMHE's coefficient bounds; the latency is :data:`COMPUTE_LATENCY`'s.

    ``delays`` (None: none, the thesis's cascade) are the loop's declared delays
    (:func:`declared_delays` of the flown world): the controller predicts the measured state over
    the measurement's age, its own computation latency and the actuator delay, through the motor
    lag, with its model and the commands it sent
    (:class:`~aerolearn.control.delay.DelayPredictor`), and the NMHE is given, with each
    measurement, the rotor input that acted on the state it measures: the applied commands
    delayed by the measurement's age and filtered through the motor lag
    (:class:`~aerolearn.control.delay.AlignedInputs`).
    """
    require(label in CASCADE_LABELS, "label", f"expected one of {CASCADE_LABELS}, got {label!r}")
    learn = label == "cascade-nmhe"
    latency = compute_latency(label)
    d = delays or LoopDelays()
    ctrl = CascadeNmpc(
        vehicle,
        CascadeNmpcConfig(
            backend=backend,
            use_state_estimate=learn and use_state_estimate,
            measurement_delay_s=d.measurement_s,
            actuator_delay_s=d.actuator_s + latency.seconds if d.any else 0.0,
            motor_time_constant_s=d.motor_lag_s,
        ),
        name=label,
    )
    nmhe = CascadeNmhe(CascadeNmheConfig(backend=backend), vehicle=vehicle) if learn else None
    est: Estimator | None = nmhe
    if nmhe is not None and (d.measurement_s > 0 or d.motor_lag_s > 0):
        est = AlignedInputs(nmhe, d.measurement_s, d.motor_lag_s)
    return Built(
        ctrl,
        estimator=est,
        command_bounds=([float(v) for v in ctrl.lbu], [float(v) for v in ctrl.ubu]),
        estimate_bounds=dict(nmhe.bounds) if nmhe else {},
        backend=backend.value,
        compute_latency_s=latency.seconds,
        compute_latency_source=latency.source,
    )
