"""Water Linked DVL-A50 / A125: bottom-track velocity and dead reckoning (HARDWARE_PROTOCOLS §9.1).

One driver, two transports, chosen by the URL:

* a pyserial URL (``/dev/ttyUSB0``, ``/dev/pts/N``, ``loop://``): the serial protocol 2.x,
  115200 8N1. Packets are ``w`` + direction (``r`` from the DVL) + a letter, ``,``-separated
  fields and ``*xx``, a CRC-8 (poly 0x07, init 0, no reflection, xorout 0; :func:`crc8`) of
  every byte before the ``*`` as two hex digits, required on everything the DVL sends;
* ``tcp://host[:port]`` (port 16171 by default): the newline-delimited JSON stream, read through
  pyserial's ``socket://``, so the base class's reconnect loop reopens a dropped link (a DVL in
  thermal shutdown drops it), and one silent for ``silence_reconnect_s`` (half-open).

Either kind of line is decoded whichever transport carried it (a ``w`` starts a packet, ``{`` a
JSON object), so bytes handed to :meth:`~rovd.drivers.serial_base.SerialSensorDriver.feed` by
the bench need no option.

Measurements (sensor ``dvl``; rovd's contract with the estimator):

* velocity (``wrz``; the deprecated ``wrx``; JSON ``"type": "velocity"``): ``vx, vy, vz`` [m/s]
  in the DVL's mounted frame (x forward, y right, z down), **NaN when the report is not valid**
  (``valid = n`` / ``velocity_valid: false``: no bottom lock; never a zero velocity);
  ``valid`` 1.0 / 0.0; ``altitude`` [m] (NaN when the DVL gives ≤ 0); ``fom`` figure of merit
  [m/s]; ``var_vx, var_vy, var_vz`` [m²/s²] (the covariance's diagonal; NaN from ``wrx``, which
  has none); ``latency`` [s] = time of transmission − time of validity from the DVL's own µs
  stamps (NaN when absent, when the time of validity is 0 or after the transmission, or the
  difference above 100 s: an unset or stepped clock); ``status`` 0 ok, 1 high temperature;
* dead reckoning (``wrp``; JSON ``"type": "position_local"``): ``dr_x, dr_y, dr_z`` [m] (NED
  about the last reset), ``dr_std`` [m], ``dr_roll, dr_pitch, dr_yaw`` [rad], ``status``.

A high-temperature report is accepted, not refused: ``status`` is 1, ``high_temperature`` is
True until a report says 0, and ``high_temperature_reports`` counts them. The DVL's answers to
commands (``wra``, ``wrv``, ``wrw``, ``wrc``; ``wr?`` malformed, ``wr!`` bad checksum) are not
measurements; they are counted in ``replies``. Refused lines are counted in ``health``:
``checksum``, ``framing`` (unknown packet, wrong field count, bad JSON), ``field`` (an
unparsable field), ``range`` (a speed beyond ``max_speed_m_s``, an altitude beyond
``max_altitude_m``, a negative figure of merit or variance, an angle beyond ±360°).

Start-up over a serial line (``check_version``): ``wcv`` is sent and the reply ``wrv,2.x.y``
awaited for ``version_timeout_s`` in the worker thread that runs
:meth:`~rovd.drivers.serial_base.SerialSensorDriver.startup` (the event loop is not blocked).
Protocol major version other than 2: the port is closed and retried (``last_error`` says why);
no reply: the stream is read anyway (``protocol_version`` stays None). The bytes read while
waiting are dropped (their arrival stamps would be late) except those after the reply.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, Unpack

from .dvl_decode import (
    ERRORS,
    MAX_JSON,
    MAX_PACKET,
    REPLIES,
    TCP_PORT,
    DvlDecoder,
    DvlFramer,
    crc8,
    split_packet,
    with_crc,
)
from .dvl_encode import (
    encode_json_position,
    encode_json_velocity,
    encode_wrp,
    encode_wrx,
    encode_wrz,
)
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortLost, PortOptions

log = logging.getLogger(__name__)

_VERSION_REPLY = re.compile(rb"wrv,[^\r\n]*\r?\n")

__all__ = [
    "MAX_JSON",
    "MAX_PACKET",
    "TCP_PORT",
    "DvlDriver",
    "DvlVersionError",
    "crc8",
    "encode_json_position",
    "encode_json_velocity",
    "encode_wrp",
    "encode_wrx",
    "encode_wrz",
]


class DvlVersionError(OSError):
    """The DVL answered ``wcv`` with a protocol major version this driver does not read."""


class DvlDriver(LineSensorDriver):
    """Decoder of the Water Linked DVL's serial packets and JSON stream (see the module).

    Options: ``max_speed_m_s`` [m/s] (a valid velocity component beyond it is refused
    ``range``), ``max_altitude_m`` [m], ``check_version`` (send ``wcv`` at start-up on a serial
    line), ``version_timeout_s`` [s], ``silence_reconnect_s`` [s] (over TCP: no byte for this
    long and the link is taken as lost and reopened, because a DVL that loses power leaves a
    half-open connection that never reports its end; the DVL reports at ≥ 2 Hz with or without
    bottom lock; None: wait forever).

    Attributes (besides the base's): ``high_temperature`` (the last report's status was 1),
    ``high_temperature_reports`` (how many reports said so), ``replies`` (answers to commands
    by kind: ``ack``, ``version``, ``product``, ``config``, ``malformed``, ``checksum``),
    ``protocol_version`` (from ``wrv``, or None).
    """

    name = "dvl"
    default_baudrate = 115200

    def __init__(
        self,
        url: str,
        *,
        max_speed_m_s: float = 5.0,
        max_altitude_m: float = 1000.0,
        check_version: bool = True,
        version_timeout_s: float = 1.0,
        silence_reconnect_s: float | None = 5.0,
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        self._framer = DvlFramer(self.health)
        self.socket_url = _socket_url(url)
        self._decoder = DvlDecoder(max_speed_m_s, max_altitude_m)
        self.check_version = bool(check_version)
        self.version_timeout_s = float(version_timeout_s)
        self.silence_reconnect_s = (
            None if silence_reconnect_s is None else float(silence_reconnect_s)
        )
        self._last_bytes = 0.0
        self.high_temperature = False
        self.high_temperature_reports = 0
        self.replies: Counter[str] = Counter()
        self.protocol_version: str | None = None

    # ---- lines ----------------------------------------------------------------------------

    def _is_state(self, m: Measurement) -> bool:
        """Velocity reports are the state; dead-reckoning reports go to ``side_report``."""
        return "dr_x" not in m.values

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one line without CR/LF (a serial packet or a JSON object)."""
        values, reason, reply = self._decoder.decode(frame)
        if reply is not None:
            self._reply(reply)
        if values is None:
            if reason:
                self.health.reject(reason)
            return []
        hot = values["status"] == 1.0
        if hot and not self.high_temperature:
            log.warning("dvl: high temperature reported (status 1); it may shut down")
        self.high_temperature = hot
        self.high_temperature_reports += hot
        return [Measurement(t=t, sensor=self.name, values=values)]

    def _reply(self, fields: list[str]) -> None:
        kind = fields[0]
        if kind in ERRORS:
            self.last_error = f"the DVL refused a command ({kind}: {ERRORS[kind]})"
            self.replies[ERRORS[kind]] += 1
            return
        self.replies[REPLIES.get(kind, kind)] += 1
        if kind == "wrv" and len(fields) >= 2:
            self.protocol_version = fields[1]

    # ---- port -----------------------------------------------------------------------------

    def _open(self) -> Any:
        if self.socket_url is None:
            return super()._open()
        import serial  # a dependency of the daemon; the decoders import without it

        return serial.serial_for_url(self.socket_url, timeout=0.1)

    def held_elsewhere(self) -> str | None:
        """A serial line as the base class checks it; a TCP stream is never "held" (the DVL
        serves several clients, and connecting to an absent one could take seconds)."""
        return None if self.socket_url is not None else super().held_elsewhere()

    def _deliver(
        self, data: bytes, t: float, on_measurement: Callable[[Measurement], None]
    ) -> None:
        self._last_bytes = t
        super()._deliver(data, t, on_measurement)

    async def _read_until_lost(
        self,
        loop: asyncio.AbstractEventLoop,
        port: Any,
        on_measurement: Callable[[Measurement], None],
    ) -> None:
        limit = self.silence_reconnect_s
        if self.socket_url is None or limit is None:
            return await super()._read_until_lost(loop, port, on_measurement)
        self._last_bytes = time.monotonic()
        reading = asyncio.ensure_future(super()._read_until_lost(loop, port, on_measurement))
        try:
            while True:
                done, _ = await asyncio.wait({reading}, timeout=min(0.25, limit / 4))
                if done:
                    return reading.result()
                if time.monotonic() - self._last_bytes > limit:
                    raise PortLost(f"no bytes for {limit:g} s (a half-open link?)")
        finally:
            if not reading.done():
                reading.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await reading

    def startup(self, port: Any) -> bytes:
        """On a serial line with ``check_version``: ``wcv``, then the ``wrv`` reply (blocking,
        in the worker thread). Returns the bytes that followed the reply."""
        if self.socket_url is not None or not self.check_version:
            return b""
        port.write(with_crc("wcv"))
        buf = bytearray()
        deadline = time.monotonic() + self.version_timeout_s
        while time.monotonic() < deadline:
            buf += port.read(max(1, port.in_waiting))
            m = _VERSION_REPLY.search(buf)
            if m is None:
                continue
            fields, _ = split_packet(m.group().rstrip(b"\r\n"))
            if fields is None or len(fields) < 2:  # corrupted: look for the next reply
                del buf[: m.end()]
                continue
            self.replies["version"] += 1
            self.protocol_version = fields[1]
            if fields[1].split(".")[0] != "2":
                raise DvlVersionError(f"protocol version {fields[1]}; this driver reads 2.x")
            return bytes(buf[m.end() :])
        log.info("dvl at %s: no reply to wcv; reading the stream as protocol 2", self.url)
        return b""


def _socket_url(url: str) -> str | None:
    """``tcp://host[:port]`` → ``socket://host:port`` (pyserial); None for any other URL."""
    if not url.startswith("tcp://"):
        return None
    rest = url[len("tcp://") :].rstrip("/")
    host, sep, port = rest.rpartition(":")
    if not sep:
        host, port = rest, str(TCP_PORT)
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"DVL URL {url!r}: expected tcp://host[:port]")
    return f"socket://{host}:{int(port)}"
