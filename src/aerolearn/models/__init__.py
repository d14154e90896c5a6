"""Vehicle parameter sets and the symbolic (CasADi) models every other part derives from."""

from aerolearn.models.allocation import Allocator, allocation_matrix, cascade_allocation
from aerolearn.models.dynamics import (
    RB_PARAM_NAMES,
    STATE_NAMES,
    TRANS_INPUT_NAMES,
    TRANS_PARAM_NAMES,
    TRANS_STATE_NAMES,
    nominal_params,
    rigid_body_ode,
    rk4,
    rk4_variable_step,
    rotation_zyx,
    to_translational,
    translational_ode,
    wrench_function,
)
from aerolearn.models.params import (
    GRAVITY,
    VehicleKind,
    VehicleParams,
    available_vehicles,
    load_vehicle,
    resolve_vehicle,
    vehicle_from_toml,
)
from aerolearn.models.trim import Trim, hover_trim

__all__ = [
    "GRAVITY",
    "RB_PARAM_NAMES",
    "STATE_NAMES",
    "TRANS_INPUT_NAMES",
    "TRANS_PARAM_NAMES",
    "TRANS_STATE_NAMES",
    "Allocator",
    "Trim",
    "VehicleKind",
    "VehicleParams",
    "allocation_matrix",
    "available_vehicles",
    "cascade_allocation",
    "hover_trim",
    "load_vehicle",
    "nominal_params",
    "resolve_vehicle",
    "rigid_body_ode",
    "rk4",
    "rk4_variable_step",
    "rotation_zyx",
    "to_translational",
    "translational_ode",
    "vehicle_from_toml",
    "wrench_function",
]
