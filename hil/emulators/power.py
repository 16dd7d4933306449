"""The supply voltage as the bench emulates it: the ADC's sysfs file, rewritten at 10 Hz.

The daemon's power driver (``rovd.drivers.power``) reads the file the kernel's IIO driver
exposes; on the bench that is an ordinary file in a temporary folder (``FilePort``), whose
contents are what ``rovd.drivers.power.encode_raw`` makes of the battery's true terminal
voltage (``hil.battery.Battery``, carried in ``Truth.volts``) plus the ADC's noise.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..config import HilConfig
from ..emulator_base import Emulator, Truth


class PowerEmulator(Emulator):
    """The voltage file's contents at ``rate_hz``; nothing while the truth has no voltage."""

    name = "power"
    port_kind = "file"

    def __init__(self, cfg: HilConfig, rng: np.random.Generator):
        c = cfg.sensors.power
        super().__init__(c.rate_hz, cfg.faults, rng)
        self.cfg = c

    def encode(self, truth: Truth) -> bytes:
        from rovd.drivers import power  # the supply driver's own encoder

        c = self.cfg
        noise = c.sigma_v * float(self.rng.normal())
        if not math.isfinite(truth.volts):
            return b""
        return power.encode_raw(truth.volts + noise, scale_mv=c.scale_mv, divider=c.divider)


class FilePort:
    """A file the bench rewrites whole on every write (as sysfs shows a fresh value on each
    read); ``name`` is its path, for the daemon's overlay. Replaced atomically, so a reader
    never sees half a value."""

    def __init__(self, folder: str | Path | None = None, filename: str = "in_voltage0_raw"):
        self._dir = None
        if folder is None:
            self._dir = tempfile.TemporaryDirectory(prefix="rov-hil-power-")
            folder = self._dir.name
        self.path = Path(folder) / filename
        self.path.write_bytes(b"")
        self.name = str(self.path)
        self.master = None  # nothing to read back: the daemon never writes to it
        self.written = 0
        self.dropped = 0

    def write(self, data: bytes) -> None:
        if not data:
            return
        tmp = self.path.with_suffix(".tmp")
        tmp.write_bytes(data)
        os.replace(tmp, self.path)
        self.written += len(data)

    def read(self) -> bytes:
        return b""

    def close(self) -> None:
        if self._dir is not None:
            self._dir.cleanup()
            self._dir = None
