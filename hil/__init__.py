"""The hardware-in-the-loop bench: plant simulator, sensor and amplifier emulators.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from .bench import Bench
    from .config import HilConfig, load_hil_config
    from .emulator_base import Truth
    from .lockstep import LockstepRun
    from .metrics import paper_norms, tracking_norms
    from .plant import Plant, ThrusterTruth, ThrustLag, plant_from_config
    from .sensors import make_emulators

__all__ = [
    "Bench",
    "HilConfig",
    "LockstepRun",
    "Plant",
    "ThrustLag",
    "ThrusterTruth",
    "Truth",
    "load_hil_config",
    "make_emulators",
    "paper_norms",
    "plant_from_config",
    "tracking_norms",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.hil.bench": ("Bench",),
        "rovd.hil.config": ("HilConfig", "load_hil_config"),
        "rovd.hil.lockstep": ("LockstepRun",),
        "rovd.hil.metrics": ("paper_norms", "tracking_norms"),
        "rovd.hil.plant": ("Plant", "ThrustLag", "ThrusterTruth", "plant_from_config"),
        "rovd.hil.emulator_base": ("Truth",),
        "rovd.hil.sensors": ("make_emulators",),
    },
)
