"""Plant profiles: how far the simulated world is from the controllers' model.

The ``ideal`` profile is the plant exactly as the controllers model it, plus only what a scenario
adds (its disturbances, its measurement noise). The ``flight`` profile, the default, adds what a
real flight of the thesis's vehicles brings and no scenario mentions:

* rotor drag, linear in the body-frame airspeed, and parasitic (body) drag, quadratic
  (:class:`~aerolearn.sim.disturbances.RotorDrag`, evaluated inside the compiled plant step);
* a thrust-map error: the true K_F a few percent off the model's
  (:class:`~aerolearn.sim.disturbances.ThrustMapError`) and battery sag over the flight
  (:class:`~aerolearn.sim.disturbances.BatterySag`);
* the rotors' first-order speed lag (:class:`~aerolearn.sim.disturbances.MotorLag`) and the
  actuator delay between the companion computer and the rotors
  (:class:`~aerolearn.sim.disturbances.CommandDelay`);
* an estimator-like measurement (:class:`~aerolearn.sim.sensors.SensorConfig`): a state estimate
  at the estimator's rate, after its latency, with coloured noise, for one of two sensing setups
  (:class:`SensingSetup`): motion capture indoors (thesis chapters 3, 4 and 6) or GNSS/IMU fusion
  outdoors (chapter 5);
* the attitude loop as it is in the ideal plant (the P-PID of the thesis).

Each value has one home, :data:`VALUES` (per vehicle class) and :data:`SENSING` (per setup), with
its source; ``aerolearn show profile`` prints them. The values were chosen before any experiment
was flown on this profile and are not tuned to any result. A vehicle TOML overrides any of them
in its ``[world]`` table, a scenario in its ``[flight.world]`` table (:class:`WorldOverrides`;
the scenario's win).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

from aerolearn.config import require
from aerolearn.models.params import VehicleKind, VehicleParams
from aerolearn.sim import disturbances as dist
from aerolearn.sim.sensors import SensorConfig


class PlantProfile(enum.Enum):
    """Which simulated world a flight flies in (module docstring)."""

    #: the mismatches of a real flight (the default)
    FLIGHT = "flight"
    #: the plant as the controllers model it (aerolearn's only world before the flight profile)
    IDEAL = "ideal"


class SensingSetup(enum.Enum):
    """Where the state estimate comes from in the ``flight`` profile."""

    #: OptiTrack motion capture and an EKF, over Wi-Fi (thesis chapters 3, 4, 6)
    MOTION_CAPTURE = "motion-capture"
    #: RTK GNSS, IMU, LIDAR and optical flow fused by the autopilot's EKF (thesis chapter 5)
    GNSS_IMU = "gnss-imu"


class VehicleClass(enum.Enum):
    """The vehicle classes the ``flight`` profile has values for."""

    #: the 1.4 kg tilt-rotor tricopters of chapters 3 and 4
    TRICOPTER = "tricopter"
    #: the 0.89 kg micro quadrotor of chapter 6
    MICRO_QUAD = "micro-quadrotor"
    #: the 3.8 kg DJI Matrice 100 of chapter 5
    MEDIUM_QUAD = "medium-quadrotor"


def vehicle_class(vehicle: VehicleParams) -> VehicleClass:
    """The class whose values fly ``vehicle``: a tricopter is a tricopter; a quadrotor below 2 kg
    is a micro quadrotor, heavier ones medium (the thesis's 0.89 kg and 3.8 kg quadrotors)."""
    if vehicle.kind is VehicleKind.TRICOPTER:
        return VehicleClass.TRICOPTER
    return VehicleClass.MICRO_QUAD if vehicle.mass < 2.0 else VehicleClass.MEDIUM_QUAD


@dataclass(frozen=True)
class Value:
    """One value of the profile with its unit and source."""

    value: float | tuple[float, ...]
    unit: str
    source: str


@dataclass(frozen=True)
class ClassValues:
    """The plant mismatches of one vehicle class (each a :class:`Value`)."""

    rotor_drag: Value
    drag_area_m2: Value
    thrust_map_error: Value
    battery_sag: Value
    battery_time_s: Value
    motor_time_constant_s: Value
    actuator_delay_s: Value
    sensing: SensingSetup


@dataclass(frozen=True)
class SensingValues:
    """The estimate of one sensing setup (each a :class:`Value`)."""

    rate_hz: Value
    latency_s: Value
    noise_std: Value
    noise_tau_s: Value


_FAESSLER = (
    "Faessler, Franchi, Scaramuzza, 'Differential flatness of quadrotor dynamics subject to "
    "rotor drag for accurate tracking of high-speed trajectories', IEEE RA-L 3(2), 2018; "
    "identified values in uzh-rpg/rpg_quadrotor_control (d_x 0.544, d_y 0.386, d_z 0, a ~0.8 kg "
    "quadrotor with 5-inch rotors)"
)
_DRAG_SCALED = (
    "Faessler et al. (RA-L 2018) scaled to the vehicle with the thrust-proportional rotor-drag "
    "form d = n k_d Omega_hover / m (Kai et al. 2017; Svacha et al. 2017); cross-checks: RotorS "
    "iris 0.14, RotorPy Hummingbird 0.45, PX4 EKF2_MCOEF default 0.15 1/s (estimate)"
)
_BCOEF = (
    "PX4 EKF2_BCOEF_X/Y default ballistic coefficient m / (C_d A) = 100 kg/m^2 "
    "(docs.px4.io parameter reference), so C_d A = m / 100"
)
_KF = (
    "engineering estimate: installed rotors deliver a few percent less than a thrust-stand map "
    "(frame blockage); PX4's hover-thrust estimate in the shared SITL log sits 1.9 % below "
    "MPC_THR_HOVER (a lower bound); the thesis's Talon study drifts K_F by 20 %"
)
_SAG = (
    "engineering estimate: thrust ~ V^2 at a fixed command, loaded LiPo 4.1 -> 3.7 V per cell "
    "from full to 30 % charge gives 14-19 % (PX4 MC_BAT_SCALE_EN and ArduPilot MOT_BAT_VOLT_MAX "
    "exist to compensate it); spread over a 10-minute pack"
)
_TAU = (
    "engineering estimate by rotor size, bracketed by RotorS (12.5 ms up / 25 ms down) and PX4 "
    "SIH_T_TAU (50 ms)"
)
_DELAY = (
    "engineering estimate: ROS / MAVROS queueing, the serial frame to the autopilot, the PX4 "
    "rate loop (<= 4 ms) and the ESC frame (<= 2.5 ms); 10-30 ms in the literature"
)

#: the ``flight`` profile's plant values per vehicle class, with their sources (chosen before
#: any experiment flew on this profile, from the sources named; not moved afterwards)
VALUES: Mapping[VehicleClass, ClassValues] = {
    VehicleClass.TRICOPTER: ClassValues(
        rotor_drag=Value((0.30, 0.30, 0.0), "1/s", _DRAG_SCALED),
        drag_area_m2=Value(0.0144, "m^2", _BCOEF + " (1.442 kg)"),
        thrust_map_error=Value(-0.05, "", _KF),
        battery_sag=Value(0.15, "", _SAG),
        battery_time_s=Value(600.0, "s", _SAG),
        motor_time_constant_s=Value(0.04, "s", _TAU + " (9-10 inch rotors)"),
        actuator_delay_s=Value(0.02, "s", _DELAY + " (Raspberry Pi 3 -> Pixhawk, thesis 3.5)"),
        sensing=SensingSetup.MOTION_CAPTURE,
    ),
    VehicleClass.MICRO_QUAD: ClassValues(
        rotor_drag=Value((0.544, 0.386, 0.0), "1/s", _FAESSLER),
        drag_area_m2=Value(0.0089, "m^2", _BCOEF + " (0.89 kg)"),
        thrust_map_error=Value(-0.05, "", _KF),
        battery_sag=Value(0.15, "", _SAG),
        battery_time_s=Value(600.0, "s", _SAG),
        motor_time_constant_s=Value(0.025, "s", _TAU + " (5-inch rotors)"),
        actuator_delay_s=Value(0.02, "s", _DELAY + " (Odroid XU4 -> Pixhawk, thesis 6)"),
        sensing=SensingSetup.MOTION_CAPTURE,
    ),
    VehicleClass.MEDIUM_QUAD: ClassValues(
        rotor_drag=Value((0.25, 0.25, 0.0), "1/s", _DRAG_SCALED),
        drag_area_m2=Value(0.038, "m^2", _BCOEF + " (3.8 kg)"),
        thrust_map_error=Value(-0.05, "", _KF),
        battery_sag=Value(0.10, "", _SAG + " (a larger pack: 10 %)"),
        battery_time_s=Value(600.0, "s", _SAG),
        motor_time_constant_s=Value(0.07, "s", _TAU + " (13-inch rotors)"),
        actuator_delay_s=Value(0.015, "s", _DELAY + " (Jetson TX2 -> DJI N1, thesis 5)"),
        sensing=SensingSetup.GNSS_IMU,
    ),
}

_MOCAP_LATENCY = (
    "engineering estimate for OptiTrack (240 FPS) -> EKF -> Wi-Fi -> ROS (thesis 3.4.1.3): 6-7 ms "
    "measured end to end for a wired Qualisys at 200 Hz (ETH Zurich), about 25 ms for a wireless "
    "chain (NIME 2021)"
)
_GNSS = (
    "engineering estimate for RTK GNSS (u-blox NEO-M8P, cm-level when fixed) fused with the IMU "
    "by the autopilot's EKF (PX4 EKF2: GPS delay 110 ms compensated by the output predictor, "
    "EKF2_TAU_POS/VEL 0.25 s; EKF2_GPS_P_NOISE 0.5 m, EKF2_GPS_V_NOISE 0.3 m/s); RTK position "
    "errors wander with a correlation time of tens of seconds"
)

#: the ``flight`` profile's estimate per sensing setup, with its sources
SENSING: Mapping[SensingSetup, SensingValues] = {
    SensingSetup.MOTION_CAPTURE: SensingValues(
        rate_hz=Value(
            100.0,
            "Hz",
            "engineering estimate: the EKF's output over ROS (the "
            "thesis's controllers ran at 50-100 Hz, its cameras at 240 FPS)",
        ),
        latency_s=Value(0.02, "s", _MOCAP_LATENCY),
        noise_std=Value(
            (0.001,) * 3 + (0.01,) * 3 + (0.002,) * 3 + (0.02,) * 3,
            "m, m/s, rad, rad/s",
            "engineering estimate for a mocap-fed EKF (sub-mm camera noise; velocity and rates "
            "from differentiation and the IMU)",
        ),
        noise_tau_s=Value(
            (0.0,) * 3 + (0.05,) * 3 + (0.0,) * 3 + (0.05,) * 3,
            "s",
            "engineering estimate: position and attitude nearly white; the EKF's velocity and "
            "rate noise low-passed over 0.05-0.1 s",
        ),
    ),
    SensingSetup.GNSS_IMU: SensingValues(
        rate_hz=Value(
            50.0,
            "Hz",
            "the thesis's controller rate on the TX2 (5.5.2); PX4 "
            "publishes the output predictor at the IMU rate",
        ),
        latency_s=Value(0.02, "s", _GNSS),
        noise_std=Value(
            (0.02, 0.02, 0.03) + (0.03,) * 3 + (0.005,) * 3 + (0.02,) * 3,
            "m, m/s, rad, rad/s",
            _GNSS,
        ),
        noise_tau_s=Value((30.0,) * 3 + (0.25,) * 3 + (0.25,) * 3 + (0.0,) * 3, "s", _GNSS),
    ),
}


@dataclass(frozen=True)
class WorldOverrides:
    """A scenario's overrides of the ``flight`` profile (``[flight.world]``; unset: the profile's
    value for the flown vehicle's class).

    Attributes
    ----------
    rotor_drag : (d_x, d_y, d_z) of the rotor drag, 1/s
    drag_area_m2 : C_d A of the airframe, m^2
    thrust_map_error : relative error of the true K_F against the model's (-0.03: 3 % less thrust)
    battery_sag : relative K_F lost over ``battery_time_s``
    battery_time_s : the time over which the battery sags by ``battery_sag``, s
    motor_time_constant_s : the rotors' first-order lag, s
    actuator_delay_s : delay between a command and the rotors, s
    estimate_rate_hz : rate of the state estimate, Hz
    estimate_noise_tau_s : correlation time of the estimate's noise, s (one, or one per state)
    """

    rotor_drag: tuple[float, float, float] | None = None
    drag_area_m2: float | None = None
    thrust_map_error: float | None = None
    battery_sag: float | None = None
    battery_time_s: float | None = None
    motor_time_constant_s: float | None = None
    actuator_delay_s: float | None = None
    estimate_rate_hz: float | None = None
    estimate_noise_tau_s: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            vals = v if isinstance(v, tuple) else (v,)
            require(
                all(isinstance(a, int | float) and math.isfinite(a) for a in vals),
                f"flight.world.{f.name}",
                "must be finite",
            )
        # ranges: the disturbances and the sensor check theirs when the world is resolved


@dataclass(frozen=True)
class Mismatch:
    """One active mismatch of a flight: its name, value, unit and source (for reports)."""

    name: str
    value: float | tuple[float, ...]
    unit: str
    source: str

    def as_dict(self) -> dict[str, object]:
        """Plain data for ``metrics.json``."""
        v = list(self.value) if isinstance(self.value, tuple) else self.value
        return {"name": self.name, "value": v, "unit": self.unit, "source": self.source}


@dataclass(frozen=True)
class World:
    """A resolved profile for one vehicle: the disturbances it adds, its measurement model and the
    list of what differs from the model.

    Attributes
    ----------
    profile : ``flight`` or ``ideal``
    vehicle_class : the class whose values were used (None on ``ideal``)
    sensing : the sensing setup (None on ``ideal``)
    disturbances : the mismatches as plant disturbances (added to the scenario's)
    sensors : the measurement model
    mismatches : every active mismatch with its value and source
    """

    profile: PlantProfile
    vehicle_class: VehicleClass | None
    sensing: SensingSetup | None
    disturbances: tuple[dist.Disturbance, ...]
    sensors: SensorConfig
    mismatches: tuple[Mismatch, ...]

    def meta(self) -> dict[str, object]:
        """``plant`` entry of a log's meta and of ``metrics.json``."""
        return {
            "profile": self.profile.value,
            "vehicle_class": self.vehicle_class.value if self.vehicle_class else None,
            "sensing": self.sensing.value if self.sensing else None,
            "mismatches": [m.as_dict() for m in self.mismatches],
        }


#: the measurement of the ideal profile where a scenario gives none: aerolearn's default before
#: the flight profile (white noise: 2 mm, 1 cm/s, 2 mrad, 0.01 rad/s)
IDEAL_NOISE = (0.002,) * 3 + (0.01,) * 3 + (0.002,) * 3 + (0.01,) * 3


def resolve_world(
    vehicle: VehicleParams,
    profile: PlantProfile = PlantProfile.FLIGHT,
    *,
    sensing: SensingSetup | None = None,
    overrides: WorldOverrides | None = None,
    vehicle_overrides: WorldOverrides | None = None,
    noise_std: tuple[float, ...] | None = None,
    sensor_delay_s: float | None = None,
    dropout: float = 0.0,
) -> World:
    """The world ``profile`` for ``vehicle``.

    Parameters
    ----------
    vehicle : the flown (true) vehicle
    profile : ``flight`` (the default) or ``ideal``
    sensing : the sensing setup (None: the vehicle class's, see :data:`VALUES`)
    overrides : a scenario's ``[flight.world]`` values (they win over the vehicle's)
    vehicle_overrides : a vehicle TOML's ``[world]`` values
    noise_std : the measurement noise per state channel (None: the setup's on ``flight``,
        :data:`IDEAL_NOISE` on ``ideal``)
    sensor_delay_s : the measurement latency, s (None: the setup's on ``flight``, 0 on ``ideal``)
    dropout : measurement dropout probability
    """
    ov = overrides or WorldOverrides()
    vov = vehicle_overrides or WorldOverrides()
    if profile is PlantProfile.IDEAL:
        mism: list[Mismatch] = []
        sensors = SensorConfig(
            noise_std=noise_std if noise_std is not None else IDEAL_NOISE,
            delay_s=sensor_delay_s or 0.0,
            dropout=dropout,
        )
        if sensors.delay_s > 0:
            mism.append(Mismatch("estimate latency", sensors.delay_s, "s", "scenario"))
        return World(profile, None, None, (), sensors, tuple(mism))
    cls = vehicle_class(vehicle)
    cv = VALUES[cls]
    setup = sensing or cv.sensing
    sv = SENSING[setup]

    def pick(name: str, value: Value) -> tuple[float | tuple[float, ...], str]:
        v = getattr(ov, name, None)
        if v is not None:
            return v, "scenario override"
        v = getattr(vov, name, None)
        return (value.value, value.source) if v is None else (v, "vehicle TOML override")

    mism = []

    def add(label: str, name: str, value: Value) -> float | tuple[float, ...]:
        v, src = pick(name, value)
        mism.append(Mismatch(label, v, value.unit, src))
        return v

    def num(label: str, name: str, value: Value) -> float:
        v = add(label, name, value)
        assert not isinstance(v, tuple), name
        return float(v)

    drag = add("rotor drag", "rotor_drag", cv.rotor_drag)
    cda = num("parasitic drag area", "drag_area_m2", cv.drag_area_m2)
    kf = num("thrust-map error", "thrust_map_error", cv.thrust_map_error)
    sag = num("battery sag", "battery_sag", cv.battery_sag)
    sag_t = num("battery sag time", "battery_time_s", cv.battery_time_s)
    tau = num("motor time constant", "motor_time_constant_s", cv.motor_time_constant_s)
    delay = num("actuator delay", "actuator_delay_s", cv.actuator_delay_s)
    rate = num(f"estimate rate ({setup.value})", "estimate_rate_hz", sv.rate_hz)
    latency: float
    if sensor_delay_s is None:
        scalar = sv.latency_s.value
        assert not isinstance(scalar, tuple)  # the latency is a scalar Value
        latency = float(scalar)
        mism.append(Mismatch("estimate latency", latency, "s", sv.latency_s.source))
    else:
        latency = sensor_delay_s
        mism.append(Mismatch("estimate latency", latency, "s", "scenario (flight.sensor_delay_s)"))
    if noise_std is None:
        std = sv.noise_std.value
        mism.append(Mismatch("estimate noise std", std, sv.noise_std.unit, sv.noise_std.source))
    else:
        std = noise_std
        mism.append(Mismatch("estimate noise std", std, sv.noise_std.unit, "scenario"))
    ntau = add("estimate noise correlation time", "estimate_noise_tau_s", sv.noise_tau_s)
    assert isinstance(drag, tuple) and isinstance(std, tuple)
    disturbances: tuple[dist.Disturbance, ...] = (
        dist.RotorDrag(coefficients=(drag[0], drag[1], drag[2]), drag_area_m2=cda),
        dist.ThrustMapError(error=kf),
        dist.BatterySag(loss=sag, duration=sag_t),
        dist.MotorLag(time_constant_s=tau),
        dist.CommandDelay(delay_s=delay),
    )
    sensors = SensorConfig(
        noise_std=tuple(float(s) for s in std),
        delay_s=latency,
        dropout=dropout,
        rate_hz=rate,
        noise_tau_s=tuple(float(v) for v in ntau) if isinstance(ntau, tuple) else float(ntau),
    )
    return World(profile, cls, setup, disturbances, sensors, tuple(mism))


def profile_table(vehicle: VehicleParams | None = None) -> str:
    """Every value of the ``flight`` profile with its unit and source, as Markdown (one vehicle's
    class, or every class)."""
    rows = ["| class / setup | quantity | value | unit | source |", "|---|---|---|---|---|"]
    classes = [vehicle_class(vehicle)] if vehicle is not None else list(VALUES)
    for cls in classes:
        cv = VALUES[cls]
        for f in dataclasses.fields(ClassValues):
            v = getattr(cv, f.name)
            if isinstance(v, Value):
                rows.append(f"| {cls.value} | {f.name} | {_fmt(v.value)} | {v.unit} | {v.source} |")
        rows.append(f"| {cls.value} | sensing | {cv.sensing.value} | | |")
    setups = [VALUES[classes[0]].sensing] if vehicle is not None else list(SENSING)
    for setup in setups:
        sv = SENSING[setup]
        for f in dataclasses.fields(SensingValues):
            v = getattr(sv, f.name)
            rows.append(f"| {setup.value} | {f.name} | {_fmt(v.value)} | {v.unit} | {v.source} |")
    return "\n".join(rows)


def _fmt(v: float | tuple[float, ...]) -> str:
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{a:g}" for a in v) + "]"
    return f"{v:g}"


__all__ = [
    "IDEAL_NOISE",
    "SENSING",
    "VALUES",
    "ClassValues",
    "Mismatch",
    "PlantProfile",
    "SensingSetup",
    "SensingValues",
    "Value",
    "VehicleClass",
    "World",
    "WorldOverrides",
    "profile_table",
    "resolve_world",
    "vehicle_class",
]
