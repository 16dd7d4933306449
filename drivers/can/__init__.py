"""CAN thruster-amplifier backends behind one interface (HARDWARE_PROTOCOLS.md §5, §6).

``make_backend(cfg)`` picks ``cia402`` (:mod:`.cia402`, CANopen CiA 402 current-mode drives:
the frames :mod:`.cia402_pdo`, the state machine :mod:`.cia402_states`, the supervision
:mod:`.cia402_supervision`, the SDO bring-up :mod:`.cia402_setup`) or ``vesc`` (:mod:`.vesc`)
by ``cfg.backend``; both implement :class:`ThrusterBackend`.
:mod:`.buswatch` tells rovd's own frames from foreign ones on the identifiers only the master
may use; :mod:`.logfilter` rate-limits canopen's log lines.
"""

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
