"""CAN thruster-amplifier backends behind one interface (HARDWARE_PROTOCOLS.md §5, §6)."""

from .base import (
    AmplifierParams,
    AmplifierStatus,
    BackendParams,
    BusParams,
    StartupError,
    ThrusterBackend,
    ThrusterError,
)
from .bus import DropOwnFrames, make_bus
from .factory import BACKENDS, make_backend

__all__ = [
    "BACKENDS",
    "AmplifierParams",
    "AmplifierStatus",
    "BackendParams",
    "BusParams",
    "DropOwnFrames",
    "StartupError",
    "ThrusterBackend",
    "ThrusterError",
    "make_backend",
    "make_bus",
]
