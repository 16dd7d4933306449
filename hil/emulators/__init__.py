"""Emulators of the second vehicle's sensors: DVL, USBL, AHRS and the supply voltage.

Each is a ``rovd.hil.sensors.Emulator`` (rate, faults, frozen and stalled frames) encoding with
the encoder beside the daemon's decoder in ``drivers/`` (``rovd.drivers.dvl.encode_wrz``,
``rovd.drivers.usbl.encode_gga``, ``rovd.drivers.ahrs.encode_vnymr``,
``rovd.drivers.power.encode_raw``). ``make`` builds one by name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from ..config import HilConfig
    from ..sensors import Emulator

EPOCH = 1_766_361_600.0
"""[s] Unix time of bench time 0 in a lock-step run (2025-12-22 00:00 UTC): the DVL's
microsecond stamps and the USBL's GGA time are Unix UTC, and the lock-step runner maps its
simulated stamps back with the same constant (``UsblDriver.utc_of``). The real-time bench sets
each emulator's ``epoch`` to the wall clock of its own t = 0 instead."""


def make(name: str, cfg: HilConfig, rng: np.random.Generator) -> Emulator:
    """The emulator of sensor ``name`` (dvl, usbl, ahrs, power)."""
    if name == "dvl":
        from .dvl import DvlEmulator

        return DvlEmulator(cfg, rng)
    if name == "usbl":
        from .usbl import UsblEmulator

        return UsblEmulator(cfg, rng)
    if name == "ahrs":
        from .ahrs import AhrsEmulator

        return AhrsEmulator(cfg, rng)
    if name == "power":
        from .power import PowerEmulator

        return PowerEmulator(cfg, rng)
    raise KeyError(f"no emulator for sensor {name!r}")
