"""Paroscientific Digiquartz depth sensor (paper Table V: 8DP-700-1, 10 ppm FS ≈ 7 mm, 8 Hz).

Protocol (HARDWARE_PROTOCOLS.md §1): ASCII, 9600 8N1 by default, lines end CR LF. A command is
``*DDSSCC[=value]`` with DD the unit address (01–98, 99 global), SS the host (00) and CC two
letters; a write is prefixed in the same line by ``EW``: ``*0100EW*0100UN=2``. A reply is
``*SSDD<payload>`` (host first): ``*0001`` followed by a number (``*00011013.2505``) or a parameter
(``*0001UN=2``). ``P4`` streams pressure continuously; any command stops it. There is no
checksum: the driver checks the pattern, both addresses, the range and the rate of change
(:class:`~rovd.drivers.framing.RateGate`: a line cut short and terminated still parses, as a
wild value) instead.

Start-up (``SerialSensorDriver.run``): the unit may already be streaming (``P4`` or a power-up
``MD``), so ``VR`` is sent twice and the input flushed; then the pressure unit is written with
``EW``/``UN`` and read back (the reply's unit is the one used for conversion), the integration
time ``PR`` is written if configured, and ``P4`` starts the stream.

Depth: ``depth = (p − p_atm) / (ρ g)`` with the configured water density ρ [kg/m³], gravity g
[m/s²] and atmospheric tare p_atm [Pa] (a hydrostatic column; UNESCO 1983 depth is a refinement
not needed at the JHUROV's depths).
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable
from typing import Any, Unpack

from .framing import RateGate
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortOptions

log = logging.getLogger(__name__)

MAX_LINE = 223
"""Longest reply kept [bytes] (the emulator's frame limit; libparo caps lines the same way)."""

UNIT_PA: dict[int, float] = {
    1: 6894.757293168,  # psi
    2: 100.0,  # hPa (mbar)
    3: 1.0e5,  # bar
    4: 1.0e3,  # kPa
    5: 1.0e6,  # MPa
    6: 3386.389,  # inHg (0 °C)
    7: 133.322387415,  # mmHg (torr)
    8: 9806.65,  # m H2O (4 °C, conventional)
}
"""Pascals per unit for the ``UN`` codes (0 = user factor ``UF``, not supported)."""

_REPLY = re.compile(rb"\*(\d\d)(\d\d)(.*)")
_NUMBER = re.compile(rb"[+-]?\d+(?:\.\d*)?")
_PARAM = re.compile(rb"([A-Z][A-Z0-9])=([ -~]*)")


class ParoDriver(LineSensorDriver):
    """Decoder and start-up of a Digiquartz in ``P4`` mode; values ``depth`` [m], ``pressure`` [Pa].

    Options: ``address`` (unit 1–98), ``host`` (0), ``unit`` (UN code, default 2 = hPa),
    ``water_density`` [kg/m³], ``gravity`` [m/s²], ``atmosphere_pa`` [Pa], ``depth_range_m``
    (min, max) [m], ``integration`` (PR value written at start-up, None = leave as is),
    ``reply_timeout_s`` [s] for start-up replies, ``max_depth_rate_m_s`` [m/s] for the
    :class:`~rovd.drivers.framing.RateGate` (None: off; refusals counted ``rate``; the first depth
    is released together with the second that agrees with it).
    """

    name = "paro"
    default_baudrate = 9600
    frame_starts = b"*"
    max_line = MAX_LINE

    def __init__(
        self,
        url: str,
        *,
        address: int = 1,
        host: int = 0,
        unit: int = 2,
        water_density: float = 1025.0,
        gravity: float = 9.80665,
        atmosphere_pa: float = 101_325.0,
        depth_range_m: tuple[float, float] = (-10.0, 1000.0),
        integration: int | None = None,
        reply_timeout_s: float = 1.0,
        max_depth_rate_m_s: float | None = 5.0,
        **port: Unpack[PortOptions],
    ) -> None:
        if unit not in UNIT_PA:
            raise ValueError(f"unsupported Paroscientific unit code UN={unit}")
        super().__init__(url, **port)
        self.address = int(address)
        self.host = int(host)
        self.unit = int(unit)
        self.water_density = float(water_density)
        self.gravity = float(gravity)
        self.atmosphere_pa = float(atmosphere_pa)
        self.depth_range_m = (float(depth_range_m[0]), float(depth_range_m[1]))
        self.integration = integration
        self.reply_timeout_s = float(reply_timeout_s)
        self.params: dict[str, str] = {}
        """Parameter replies seen (``UN``, ``SN``, ``VR``, ...), latest value by name."""
        self._src = f"{self.host:02d}{self.address:02d}".encode()
        # allowance: 10 cm, far above the 7 mm precision; min period: one 8 Hz sample
        if max_depth_rate_m_s is not None:
            self._gate = RateGate(max_depth_rate_m_s, 0.1, 0.125)

    def depth_from_pressure(self, pressure_pa: float) -> float:
        """Hydrostatic depth [m] below the surface for absolute pressure [Pa]."""
        return (pressure_pa - self.atmosphere_pa) / (self.water_density * self.gravity)

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one reply line without CR/LF; parameters go to ``params``, not a measurement.

        Returns the measurements the line releases: usually one or none; at start-up the rate
        gate holds the first depth until a second agrees, then releases both.
        """
        m = _REPLY.fullmatch(frame)
        if m is None:
            self.health.reject("framing")
            return []
        if m.group(1) + m.group(2) != self._src:
            self.health.reject("address")  # another unit or host on a shared RS-485 line
            return []
        payload = m.group(3)
        if _NUMBER.fullmatch(payload):
            value = float(payload)
            pressure = value * UNIT_PA[self.unit]
            depth = self.depth_from_pressure(pressure)
            lo, hi = self.depth_range_m
            if not (math.isfinite(depth) and lo <= depth <= hi):
                self.health.reject("range")
                return []
            meas = Measurement(t=t, sensor=self.name, values={"depth": depth, "pressure": pressure})
            return self._admit(meas, depth)
        p = _PARAM.fullmatch(payload)
        if p is not None:
            self.params[p.group(1).decode()] = p.group(2).decode().strip()
            return []
        self.health.reject("framing")
        return []

    # ---- start-up -------------------------------------------------------------------------

    def command(self, cc: str, value: str | None = None, *, write: bool = False) -> bytes:
        """The bytes of command ``cc`` to this unit, e.g. ``command("UN", "2", write=True)``."""
        head = f"*{self.address:02d}{self.host:02d}"
        body = f"{cc}={value}" if value is not None else cc
        return (f"{head}EW{head}{body}" if write else f"{head}{body}").encode() + b"\r\n"

    def _await_param(self, port: Any, name: str) -> str | None:
        """Read replies until parameter ``name`` arrives or ``reply_timeout_s`` passes."""
        self.params.pop(name, None)
        deadline = time.monotonic() + self.reply_timeout_s
        while time.monotonic() < deadline:
            data = port.read(256)
            if data:
                self.feed(data, time.monotonic())
            if name in self.params:
                return self.params[name]
        return None

    def startup(self, port: Any) -> bytes:
        """Stop any stream, select and read back the unit, set PR, start ``P4`` (blocking)."""
        for _ in range(2):  # a streaming unit may miss the first command (HARDWARE_PROTOCOLS §1)
            port.write(self.command("VR"))
            time.sleep(0.05)
        time.sleep(0.2)
        port.reset_input_buffer()
        self._framer.reset()
        port.write(self.command("UN", str(self.unit), write=True))
        reply = self._await_param(port, "UN")
        if reply is None:
            log.warning("paro at %s: no reply to UN; assuming UN=%d", self.url, self.unit)
            self.last_error = "no reply to UN at start-up"
        else:
            try:
                code = int(reply)
            except ValueError:
                code = -1
            if code in UNIT_PA:
                self.unit = code
            else:
                log.warning(
                    "paro at %s: unit UN=%s unsupported, keeping %d", self.url, reply, self.unit
                )
        if self.integration is not None:
            port.write(self.command("PR", str(int(self.integration)), write=True))
            self._await_param(port, "PR")
        port.write(self.command("P4"))
        return b""


def encode_reply(
    pressure_pa: float, *, unit: int = 2, address: int = 1, host: int = 0, decimals: int = 4
) -> bytes:
    """A pressure reply line ``*0001<value>\\r\\n``: pressure [Pa] written in UN ``unit``."""
    value = pressure_pa / UNIT_PA[unit]
    return f"*{host:02d}{address:02d}{value:.{decimals}f}\r\n".encode()


def encode_param(name: str, value: str, *, address: int = 1, host: int = 0) -> bytes:
    """A parameter reply line, e.g. ``*0001UN=2\\r\\n``."""
    return f"*{host:02d}{address:02d}{name}={value}\r\n".encode()


_COMMAND = re.compile(rb"\*(\d\d)(\d\d)(?:EW\*(\d\d)(\d\d))?([A-Z][A-Z0-9])(?:=([ -~]*))?")


class ParoEmulator:
    """A small Digiquartz double for the bench and tests (not vendor-verified).

    ``handle(bytes)`` takes what the host wrote and returns the reply bytes; ``sample()`` returns
    one ``P4`` line while streaming. Commands: ``P3`` (one pressure), ``P4`` (stream), ``SN``,
    ``VR``, ``UN``, ``PR``, ``MD`` (query, or write after ``EW``). Any command stops the stream;
    writes without ``EW`` are ignored, like the device's write protection. ``pressure`` returns the
    absolute pressure [Pa] to report.
    """

    def __init__(
        self,
        pressure: Callable[[], float],
        *,
        address: int = 1,
        unit: int = 2,
        serial_number: str = "123456",
        version: str = "R5.10",
        integration: int = 238,
        streaming: bool = False,
    ) -> None:
        self.pressure = pressure
        self.address = address
        self.params: dict[str, str] = {
            "UN": str(unit),
            "SN": serial_number,
            "VR": version,
            "PR": str(integration),
            "MD": "0",
        }
        self.streaming = streaming
        self.commands: list[bytes] = []
        self._buf = b""

    @property
    def unit(self) -> int:
        return int(self.params["UN"])

    def sample(self) -> bytes:
        """One continuous-mode pressure line, or ``b""`` when not streaming."""
        if not self.streaming:
            return b""
        return encode_reply(self.pressure(), unit=self.unit, address=self.address)

    def handle(self, data: bytes) -> bytes:
        """Consume host bytes; return the replies to every complete command line."""
        self._buf = (self._buf + data)[-4 * MAX_LINE :]
        out = b""
        *lines, self._buf = re.split(rb"\r\n|\r|\n", self._buf)
        for line in lines:
            if line:
                out += self._command(line.strip())
        return out

    def _command(self, line: bytes) -> bytes:
        m = _COMMAND.fullmatch(line)
        if m is None:
            return b""
        dest = int(m.group(1))
        if dest not in (self.address, 99):
            return b""
        self.commands.append(line)
        self.streaming = False  # any command stops continuous output
        cc = m.group(5).decode()
        value = m.group(6)
        write = m.group(3) is not None
        if cc == "P3":
            return encode_reply(self.pressure(), unit=self.unit, address=self.address)
        if cc == "P4":
            self.streaming = True
            return b""
        if cc in self.params:
            if value is not None:
                if not write:
                    return b""
                v = value.decode().strip()
                if cc == "UN" and (not v.isdigit() or int(v) not in UNIT_PA):
                    return b""
                self.params[cc] = v
            return encode_param(cc, self.params[cc], address=self.address)
        return b""
