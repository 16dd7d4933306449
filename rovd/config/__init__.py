"""Configuration models (pydantic) and the TOML loader.

Every field says its unit; every bad value is refused with the file and the field path.
"""

from ._base import ConfigError, deep_merge, read_toml
from .control import CONTROLLERS, ControlConfig, DofControl
from .daemon import DaemonConfig, RealtimeConfig, RunLogConfig
from .estimation import DepthFilterConfig, EstimationConfig, GyroResetConfig, KalmanDofConfig
from .root import RovdConfig, load_config
from .sensors import (
    KvhSensor,
    Ln200Sensor,
    ParoSensor,
    SensorPort,
    SensorsConfig,
    SharpsSensor,
)
from .sim import InitialState, SimConfig
from .thrusters import CanBusConfig, ThrusterConfig, ThrustersConfig, configuration_column
from .trajectory import HoldSpec, MoveSpec, SinusoidSpec, TrajectorySpec
from .vehicle import DofModel, DofName, VehicleConfig

__all__ = [
    "CONTROLLERS",
    "CanBusConfig",
    "ConfigError",
    "ControlConfig",
    "DaemonConfig",
    "DepthFilterConfig",
    "DofControl",
    "DofModel",
    "DofName",
    "EstimationConfig",
    "GyroResetConfig",
    "HoldSpec",
    "InitialState",
    "KalmanDofConfig",
    "KvhSensor",
    "Ln200Sensor",
    "MoveSpec",
    "ParoSensor",
    "RealtimeConfig",
    "RovdConfig",
    "RunLogConfig",
    "SensorPort",
    "SensorsConfig",
    "SharpsSensor",
    "SimConfig",
    "SinusoidSpec",
    "ThrusterConfig",
    "ThrustersConfig",
    "TrajectorySpec",
    "VehicleConfig",
    "configuration_column",
    "deep_merge",
    "load_config",
    "read_toml",
]
