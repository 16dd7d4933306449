"""Emulators of the second vehicle's sensors: DVL, USBL, AHRS and the supply voltage.

Each is a ``rovd.hil.emulator_base.Emulator`` (rate, faults, frozen and stalled frames) encoding
with the encoder beside the daemon's decoder in ``drivers/`` (``rovd.drivers.dvl.encode_wrz``,
``rovd.drivers.usbl.encode_gga``, ``rovd.drivers.ahrs.encode_vnymr``,
``rovd.drivers.power.encode_raw``). ``make`` builds one by name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .epoch import EPOCH

if TYPE_CHECKING:
    from numpy.random import Generator

    from ..config import HilConfig
    from ..emulator_base import Emulator

__all__ = ["EPOCH", "make"]


def make(name: str, cfg: HilConfig, rng: Generator) -> Emulator:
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
