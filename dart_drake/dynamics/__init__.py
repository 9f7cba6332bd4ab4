"""Object-on-tray dynamics models used as the MPC's state-transition constraint."""

from dart_drake.dynamics.base import (
    INPUT_NAMES,
    INTEGRATORS,
    NUM_INPUTS,
    NUM_STATES,
    STATE_NAMES,
    ObjectTrayModel,
    ParameterSpec,
    gravity_in_tray,
    inertial_acceleration,
    tray_angular_acceleration,
    tray_angular_velocity,
)
from dart_drake.dynamics.physics import (
    FRICTION_DIRECTIONS,
    SOLID_ROLLING_INERTIA,
    TRAY_HALF_THICKNESS,
    PhysicsModelConfig,
    PhysicsObjectTrayModel,
)

__all__ = [
    "FRICTION_DIRECTIONS",
    "INPUT_NAMES",
    "INTEGRATORS",
    "NUM_INPUTS",
    "NUM_STATES",
    "SOLID_ROLLING_INERTIA",
    "STATE_NAMES",
    "TRAY_HALF_THICKNESS",
    "ObjectTrayModel",
    "ParameterSpec",
    "PhysicsModelConfig",
    "PhysicsObjectTrayModel",
    "gravity_in_tray",
    "inertial_acceleration",
    "tray_angular_acceleration",
    "tray_angular_velocity",
]
