"""Configuration models (pydantic) and the TOML loader.

Every field says its unit; every bad value is refused with the file and the field path.
The entry point is ``load_config(path, overlays)`` -> ``RovdConfig`` (``path=None``: the file
``find_config`` finds); ``example(name)`` is the path of a packaged example (``jhurov.toml``).

The names below load on first use (PEP 562), so that importing a light submodule
(``rovd.config.locate``, ``rovd.config.endpoints``) does not import pydantic and every model:
``rovctl estop`` reads its endpoint without them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.config.base import ConfigError, deep_merge, read_toml
    from rovd.config.control import CONTROLLERS, ControlConfig, DofControl
    from rovd.config.daemon import DaemonConfig, RealtimeConfig, RunLogConfig
    from rovd.config.endpoints import is_loopback_endpoint, resolve_endpoint, runtime_dir
    from rovd.config.estimation import (
        DepthFilterConfig,
        EstimationConfig,
        GyroResetConfig,
        KalmanDofConfig,
    )
    from rovd.config.locate import example, find_config
    from rovd.config.ops import CurveConfig, HeartbeatConfig, OpsConfig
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
        configuration_matrix,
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
    "configuration_matrix",
    "deep_merge",
    "example",
    "find_config",
    "is_loopback_endpoint",
    "load_config",
    "read_toml",
    "resolve_endpoint",
    "runtime_dir",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.config.base": ("ConfigError", "deep_merge", "read_toml"),
        "rovd.config.control": ("CONTROLLERS", "ControlConfig", "DofControl"),
        "rovd.config.daemon": ("DaemonConfig", "RealtimeConfig", "RunLogConfig"),
        "rovd.config.estimation": (
            "DepthFilterConfig",
            "EstimationConfig",
            "GyroResetConfig",
            "KalmanDofConfig",
        ),
        "rovd.config.endpoints": ("is_loopback_endpoint", "resolve_endpoint", "runtime_dir"),
        "rovd.config.locate": ("example", "find_config"),
        "rovd.config.ops": ("CurveConfig", "HeartbeatConfig", "OpsConfig"),
        "rovd.config.root": ("RovdConfig", "load_config"),
        "rovd.config.sensors": (
            "KvhSensor",
            "Ln200Sensor",
            "ParoSensor",
            "SensorPort",
            "SensorsConfig",
            "SharpsSensor",
        ),
        "rovd.config.sim": ("InitialState", "SimConfig"),
        "rovd.config.thrusters": (
            "CanBusConfig",
            "ThrusterConfig",
            "ThrustersConfig",
            "configuration_column",
            "configuration_matrix",
        ),
        "rovd.config.trajectory": ("HoldSpec", "MoveSpec", "SinusoidSpec", "TrajectorySpec"),
        "rovd.config.vehicle": ("DofModel", "DofName", "VehicleConfig"),
    },
)
