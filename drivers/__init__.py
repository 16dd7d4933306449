"""Hardware I/O behind small interfaces: serial sensor drivers with their protocol encoders,
and CAN amplifier backends (``rovd.drivers.can``).

Nothing here imports ``rovd``. Drivers are looked up lazily by name through :data:`SENSORS`
(name → (module, class)), so a missing optional dependency only matters for the sensor asking
for it.
"""

from __future__ import annotations

import importlib

from .measurement import Measurement, SensorHealth
from .serial_base import SerialSensorDriver

SENSORS: dict[str, tuple[str, str]] = {
    "sharps": ("rovd.drivers.sharps", "SharpsDriver"),
    "paro": ("rovd.drivers.paro", "ParoDriver"),
    "kvh": ("rovd.drivers.kvh", "KvhDriver"),
    "ln200": ("rovd.drivers.ln200", "Ln200Driver"),
    "dvl": ("rovd.drivers.dvl", "DvlDriver"),
    "usbl": ("rovd.drivers.usbl", "UsblDriver"),
    "ahrs": ("rovd.drivers.ahrs", "AhrsDriver"),
    "power": ("rovd.drivers.power", "PowerDriver"),
}
"""Sensor name → (module, driver class)."""


def sensor_driver_class(name: str) -> type:
    """The driver class registered under ``name``.

    Raises:
        KeyError: no sensor of that name; the message lists the known ones.
    """
    try:
        module, cls = SENSORS[name]
    except KeyError:
        raise KeyError(f"unknown sensor {name!r}; known: {', '.join(SENSORS)}") from None
    return getattr(importlib.import_module(module), cls)


__all__ = ["SENSORS", "Measurement", "SensorHealth", "SerialSensorDriver", "sensor_driver_class"]
