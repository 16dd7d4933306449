"""Configuration models (pydantic) and the TOML loader.

Every field says its unit; every bad value is refused with the file and the field path.
"""

from rovd.config.base import ConfigError, deep_merge, read_toml
from rovd.config.control import CONTROLLERS, ControlConfig, DofControl
from rovd.config.daemon import DaemonConfig, RealtimeConfig, RunLogConfig
from rovd.config.estimation import (
    DepthFilterConfig,
    EstimationConfig,
    GyroResetConfig,
    KalmanDofConfig,
)
from rovd.config.ops import (
    CurveConfig,
    HeartbeatConfig,
    OpsConfig,
    is_loopback_endpoint,
    resolve_endpoint,
    runtime_dir,
)
from rovd.config.root import RovdConfig, load_config
from rovd.config.sensors import (
    KvhSensor,
    Ln200Sensor,
    ParoSensor,
    SensorPort,
    SensorsConfig,
    SharpsSensor,
)
from rovd.config.sim import InitialState, SimConfig
from rovd.config.thrusters import (
    CanBusConfig,
    ThrusterConfig,
    ThrustersConfig,
    configuration_column,
)
from rovd.config.trajectory import HoldSpec, MoveSpec, SinusoidSpec, TrajectorySpec
from rovd.config.vehicle import DofModel, DofName, VehicleConfig

__all__ = [
    "CONTROLLERS",
    "CanBusConfig",
    "ConfigError",
    "ControlConfig",
    "CurveConfig",
    "DaemonConfig",
    "DepthFilterConfig",
    "DofControl",
    "DofModel",
    "DofName",
    "EstimationConfig",
    "GyroResetConfig",
    "HeartbeatConfig",
    "HoldSpec",
    "InitialState",
    "KalmanDofConfig",
    "KvhSensor",
    "Ln200Sensor",
    "MoveSpec",
    "OpsConfig",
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
    "is_loopback_endpoint",
    "load_config",
    "read_toml",
    "resolve_endpoint",
    "runtime_dir",
]
