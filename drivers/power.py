"""Supply (battery) voltage from a Linux IIO ADC channel, read through sysfs.

What it is for: the thrust curves' voltage compensation (``rovd.control.thrust_curve``); the
daemon hands the fresh voltage to the allocator every tick.

The device. A power-sense board divides the battery voltage down into an ADC input; the kernel's
IIO driver of that ADC exposes each channel as text files (Linux ABI,
``Documentation/ABI/testing/sysfs-bus-iio``):

* ``in_voltageN_raw``: the channel's code, an integer in ASCII followed by a newline;
* ``in_voltageN_scale`` (or ``in_voltage_scale``, shared by every channel): millivolts per code;
* ``in_voltageN_offset`` (optional, absent when 0): codes added before scaling.

So the voltage at the ADC pin is ``(raw + offset) · scale`` [mV], and the supply is that times
the board's divider ratio. Blue Robotics' Power Sense Module divides by 11.0 V/V: the voltage
scale factor Blue Robotics gives for it, and the ``BATT_VOLT_MULT = 11.0`` that ArduSub setups
use with it. The value is taken from those published settings, not measured here (an
assumption to check against a multimeter on the vehicle); another board sets ``divider``.

Reading: each poll opens the raw file, reads it whole and closes it (a sysfs attribute is
produced afresh on each read from offset 0), in a worker thread (``asyncio.to_thread``): a
slow bus (an I2C ADC converts on demand, milliseconds) never holds the event loop. Polls run on
an absolute grid at ``rate_hz``. The file going away (the ADC's driver unbound, an I2C error
surfacing as ``EIO``) is a lost port: ``last_error`` says why, the driver keeps polling every
``reconnect_delay_s`` and counts ``health.reconnects`` when the file is back (and re-reads the
scale, which a re-bound driver may report anew).

Bytes in (:meth:`PowerDriver.feed`) are the raw file's text; :func:`encode_raw` makes that text
for a voltage, for the bench's emulator. Bytes fed without :meth:`PowerDriver.run` (the
lock-step bench) have no scale file behind them: such a driver needs ``scale_mv``. Rejected
(counted in ``health``): not an integer (``framing``), empty or with no scale known yet
(``field``), a voltage outside ``[min_volts, max_volts]`` (``range``: a disconnected sense line
reads near 0 V). ``values``: ``voltage`` [V].
"""

from __future__ import annotations

import asyncio
import logging
import math
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Unpack

from .measurement import Measurement
from .serial_base import PortOptions, SerialSensorDriver

log = logging.getLogger(__name__)

# Blue Robotics Power Sense Module: published voltage scale factor [V/V] (see the module).
PSM_DIVIDER = 11.0
_RAW = re.compile(rb"[+-]?\d{1,12}")
_RAW_NAME = re.compile(r"^(in_voltage)(\d+)_raw$")


def encode_raw(
    volts: float, *, scale_mv: float, divider: float = PSM_DIVIDER, offset: int = 0
) -> bytes:
    """The text of ``in_voltageN_raw`` for a supply of ``volts`` [V]: the nearest code for an
    ADC of ``scale_mv`` [mV per code] and ``offset`` [codes] behind a ``divider`` [V/V], and a
    newline (what the kernel prints)."""
    if not (math.isfinite(volts) and scale_mv > 0.0 and divider > 0.0):
        raise ValueError("volts must be finite, scale_mv and divider positive")
    code = round(volts / divider * 1000.0 / scale_mv) - offset
    return f"{code}\n".encode("ascii")


class PowerDriver(SerialSensorDriver):
    """The supply voltage from an IIO channel's ``in_voltageN_raw`` file.

    Args:
        url: path of the channel's raw file, e.g.
            ``/sys/bus/iio/devices/iio:device0/in_voltage0_raw``.
        divider: the power-sense board's ratio [V/V] (supply per ADC-pin voltage).
        scale_mv: millivolts per code; None reads ``in_voltageN_scale`` (else
            ``in_voltage_scale``) beside the raw file whenever the file is (re)found.
        rate_hz: polls per second.
        min_volts, max_volts: the plausible range [V]; a reading outside is refused (``range``).
        baudrate, reconnect_delay_s: the port options every driver takes (the baud rate is
            unused: there is no line); the delay is the pause between polls while the file is
            absent [s].

    Raises:
        ValueError: an option out of its range (non-positive divider, scale or rate, or
            ``min_volts >= max_volts``).
    """

    name = "power"
    default_baudrate = 9600

    def __init__(
        self,
        url: str,
        *,
        divider: float = PSM_DIVIDER,
        scale_mv: float | None = None,
        rate_hz: float = 10.0,
        min_volts: float = 5.0,
        max_volts: float = 36.0,
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        if not (divider > 0.0 and rate_hz > 0.0 and (scale_mv is None or scale_mv > 0.0)):
            raise ValueError("divider, rate_hz and scale_mv must be positive")
        if not min_volts < max_volts:
            raise ValueError("min_volts must be below max_volts")
        self.divider = float(divider)
        self.fixed_scale = scale_mv
        self.scale_mv: float | None = scale_mv
        self.offset = 0
        self.rate_hz = float(rate_hz)
        self.min_volts, self.max_volts = float(min_volts), float(max_volts)
        self.path = Path(url)

    # ---- byte level -----------------------------------------------------------------------

    def _decode(self, data: bytes, t: float) -> list[Measurement]:
        text = data.strip()
        if not text:
            self.health.reject("field")
            return []
        if _RAW.fullmatch(text) is None:
            self.health.reject("framing")
            return []
        if self.scale_mv is None:  # no scale known yet: the reading cannot be converted
            if not self.health.rejected.get("field"):
                log.warning(
                    "%s: no ADC scale known (run() reads the scale file; bytes fed without it "
                    "need scale_mv): readings refused",
                    self.name,
                )
            self.health.reject("field")
            return []
        volts = (int(text) + self.offset) * self.scale_mv * 1e-3 * self.divider
        if not self.min_volts <= volts <= self.max_volts:
            self.health.reject("range")
            return []
        return [Measurement(t, self.name, {"voltage": volts})]

    # ---- file level -----------------------------------------------------------------------

    @property
    def is_device(self) -> bool:
        """A sysfs file, not a serial device: nothing to lock."""
        return False

    def held_elsewhere(self) -> str | None:
        """Never: a sysfs attribute is read by anyone, nothing holds it."""
        return None

    def _siblings(self, suffix: str) -> list[Path]:
        """The channel's own ``in_voltageN_<suffix>``, then the shared ``in_voltage_<suffix>``."""
        m = _RAW_NAME.match(self.path.name)
        if m is None:
            return [self.path.with_name(f"in_voltage_{suffix}")]
        return [
            self.path.with_name(f"{m.group(1)}{m.group(2)}_{suffix}"),
            self.path.with_name(f"{m.group(1)}_{suffix}"),
        ]

    def read_calibration(self) -> None:
        """Read scale (unless fixed) and offset beside the raw file; blocking.

        Raises:
            OSError: no raw file, no scale file (and no fixed scale), or one unreadable.
            ValueError: a scale or offset that is not a number (or a scale not positive).
        """
        self.path.stat()  # the channel itself first: without it there is nothing to calibrate
        if self.fixed_scale is None:
            found = [p for p in self._siblings("scale") if p.exists()]
            if not found:
                raise FileNotFoundError(f"no scale file beside {self.path} (set scale_mv)")
            scale = float(found[0].read_text().strip())
            if not (math.isfinite(scale) and scale > 0.0):
                raise ValueError(f"{found[0]}: scale {scale!r} is not positive")
            self.scale_mv = scale
        offsets = [p for p in self._siblings("offset") if p.exists()]
        self.offset = int(float(offsets[0].read_text().strip())) if offsets else 0

    def read_once(self) -> bytes:
        """The raw file's text now; blocking (sysfs: open, read whole, close).

        Raises:
            OSError: the file is absent or the read failed (``EIO`` from the bus).
        """
        with open(self.path, "rb") as f:
            return f.read(64)

    async def run(self, on_measurement: Callable[[Measurement], None]) -> None:
        """Poll the raw file at ``rate_hz`` forever, calling ``on_measurement`` for every
        accepted reading; every file access in a worker thread. Cancel the task to stop."""
        period = 1.0 / self.rate_hz
        connected, lost_before = False, False
        self._closing = False
        next_t = time.monotonic()
        while not self._closing:
            if not connected:
                try:
                    await asyncio.to_thread(self.read_calibration)
                except (OSError, ValueError) as e:
                    self._lost(f"{self.path}: {e}", connected)
                    await asyncio.sleep(self.reconnect_delay_s)
                    continue
                connected = True
                if lost_before:
                    self.health.reconnects += 1
                next_t = time.monotonic()
            t = time.monotonic()  # the request's time: a sysfs read converts on demand
            try:
                data = await asyncio.to_thread(self.read_once)
            except OSError as e:
                self._lost(f"{self.path}: {e}", connected)
                connected, lost_before = False, True
                await asyncio.sleep(self.reconnect_delay_s)
                continue
            for m in self.feed(data, t):
                on_measurement(m)
            # An absolute grid: a slow read shortens the wait, it does not shift later polls.
            next_t += period
            now = time.monotonic()
            if next_t < now:
                next_t = now
            await asyncio.sleep(next_t - now)

    def _lost(self, why: str, was_connected: bool) -> None:
        if was_connected or why != self.last_error:
            log.warning("%s: %s; retrying", self.name, why)
        self.last_error = why

    def close(self) -> None:
        """Stop polling; safe to call more than once."""
        self._closing = True
