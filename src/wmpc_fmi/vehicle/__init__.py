"""Vehicle parameters and the single CasADi vehicle model everything else is generated from."""

from .model import (
    DERIVED_NAMES,
    NMPC_INPUT_NAMES,
    NMPC_STATE_NAMES,
    PLANT_INPUT_NAMES,
    PLANT_PARAM_NAMES,
    PLANT_STATE_NAMES,
    SIM_DT,
    SIM_SUBSTEPS,
    gg_ratio,
    gg_ratio_expr,
    param_vector,
    plant_ode_function,
    plant_step_function,
    prediction_ode,
)
from .params import GGV, VEHICLE_ENV, Chassis, Limits, Tyre, VehicleParams, load_vehicle_params, use_vehicle

__all__ = [
    "DERIVED_NAMES", "NMPC_INPUT_NAMES", "NMPC_STATE_NAMES", "PLANT_INPUT_NAMES", "PLANT_PARAM_NAMES",
    "PLANT_STATE_NAMES", "SIM_DT", "SIM_SUBSTEPS", "VEHICLE_ENV", "GGV", "Chassis", "Limits", "Tyre", "VehicleParams",
    "gg_ratio", "gg_ratio_expr", "load_vehicle_params", "param_vector", "plant_ode_function",
    "plant_step_function", "prediction_ode", "use_vehicle",
]
