"""Configuration models (pydantic) and the TOML loader.

Every field says its unit; every bad value is refused with the file and the field path.

The names below load on first use (PEP 562), so that importing a light submodule
(``rovd.config.locate``, ``rovd.config.endpoints``) does not import pydantic and every model:
``rovctl estop`` reads its endpoint without them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

_WHERE: dict[str, str] = {
    "CONTROLLERS": "rovd.config.control",
    "CanBusConfig": "rovd.config.thrusters",
    "ConfigError": "rovd.config.base",
    "ControlConfig": "rovd.config.control",
    "CurveConfig": "rovd.config.ops",
    "DaemonConfig": "rovd.config.daemon",
    "DepthFilterConfig": "rovd.config.estimation",
    "DofControl": "rovd.config.control",
    "DofModel": "rovd.config.vehicle",
    "DofName": "rovd.config.vehicle",
    "EstimationConfig": "rovd.config.estimation",
    "GyroResetConfig": "rovd.config.estimation",
    "HeartbeatConfig": "rovd.config.ops",
    "HoldSpec": "rovd.config.trajectory",
    "InitialState": "rovd.config.sim",
    "KalmanDofConfig": "rovd.config.estimation",
    "KvhSensor": "rovd.config.sensors",
    "Ln200Sensor": "rovd.config.sensors",
    "MoveSpec": "rovd.config.trajectory",
    "OpsConfig": "rovd.config.ops",
    "ParoSensor": "rovd.config.sensors",
    "RealtimeConfig": "rovd.config.daemon",
    "RovdConfig": "rovd.config.root",
    "RunLogConfig": "rovd.config.daemon",
    "SensorPort": "rovd.config.sensors",
    "SensorsConfig": "rovd.config.sensors",
    "SharpsSensor": "rovd.config.sensors",
    "SimConfig": "rovd.config.sim",
    "SinusoidSpec": "rovd.config.trajectory",
    "ThrusterConfig": "rovd.config.thrusters",
    "ThrustersConfig": "rovd.config.thrusters",
    "TrajectorySpec": "rovd.config.trajectory",
    "VehicleConfig": "rovd.config.vehicle",
    "configuration_column": "rovd.config.thrusters",
    "deep_merge": "rovd.config.base",
    "is_loopback_endpoint": "rovd.config.ops",
    "load_config": "rovd.config.root",
    "read_toml": "rovd.config.base",
    "resolve_endpoint": "rovd.config.ops",
    "runtime_dir": "rovd.config.ops",
}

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


def __getattr__(name: str) -> Any:
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'rovd.config' has no attribute {name!r}")
    value = getattr(importlib.import_module(where), name)
    globals()[name] = value  # once: later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_WHERE})
