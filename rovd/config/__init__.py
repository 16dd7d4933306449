"""Configuration models (pydantic) and the TOML loader.

Every field says its unit; every bad value is refused with the file and the field path.
"""

from ._base import ConfigError, deep_merge, read_toml
from .control import CONTROLLERS, ControlConfig, DofControl
from .daemon import DaemonConfig, RealtimeConfig, RunLogConfig
from .root import RovdConfig, load_config
from .sim import InitialState, SimConfig
from .trajectory import HoldSpec, MoveSpec, SinusoidSpec, TrajectorySpec
from .vehicle import DofModel, DofName, VehicleConfig

__all__ = [
    "CONTROLLERS",
    "ConfigError",
    "ControlConfig",
    "DaemonConfig",
    "DofControl",
    "DofModel",
    "DofName",
    "HoldSpec",
    "InitialState",
    "MoveSpec",
    "RealtimeConfig",
    "RovdConfig",
    "RunLogConfig",
    "SimConfig",
    "SinusoidSpec",
    "TrajectorySpec",
    "VehicleConfig",
    "deep_merge",
    "load_config",
    "read_toml",
]
