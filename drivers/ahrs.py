"""VectorNav VN-100 AHRS: heading, attitude and body rates, ``$VNYMR`` (HARDWARE_PROTOCOLS §9.3).

The VN-100's asynchronous ASCII output (default 40 Hz at 115200 baud):

    $VNYMR,yaw,pitch,roll,magX,magY,magZ,accelX,accelY,accelZ,gyroX,gyroY,gyroZ*XX

yaw, pitch, roll [deg] (3-2-1 Euler angles of the body frame x forward, y right, z down; the
heading is magnetic unless the unit is configured otherwise), magnetic field [gauss],
acceleration [m/s²], angular rate [rad/s] in the body frame. The checksum is either ``*XX``, the
NMEA XOR of the bytes between ``$`` and ``*``, or ``*XXXX``, VectorNav's 16-bit CRC over the
same bytes (:func:`crc16`: CRC-16-CCITT, poly 0x1021, init 0, no reflection; check value
0x31C3 for ``b"123456789"``); either is required and checked.

Values (sensor ``ahrs``, radians): ``heading`` = yaw wrapped into [0, 2π); ``pitch``, ``roll``;
``rate`` = gyro z (the body yaw rate, the x4 rate), ``p``, ``q`` = gyro x, y [rad/s].
Refused: a bad checksum (``checksum``), another sentence or not 12 fields (``framing``), an
unparsable field (``field``), yaw beyond ±360°, |pitch| > 90°, |roll| > 180°, a rate beyond
``max_rate`` or an acceleration or field beyond what the sensor measures (``range``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Unpack

from .framing import decimal, nmea_checksum
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortOptions

MAX_SENTENCE = 160
"""Longest sentence kept [bytes]; a ``$VNYMR`` is ~125."""
MAX_ACCEL = 16 * 9.80665 * 1.5
"""Largest plausible |acceleration| [m/s²]: the VN-100's ±16 g range, with margin."""
MAX_FIELD = 8.0
"""Largest plausible |magnetic field| [gauss]: the VN-100 measures ±2.5 G."""

_HEX = re.compile(rb"[0-9A-Fa-f]{2}|[0-9A-Fa-f]{4}")


def crc16(data: bytes) -> int:
    """VectorNav's 16-bit checksum: CRC-16-CCITT, poly 0x1021, init 0x0000, no reflection,
    xorout 0 (the XMODEM variant; check 0x31C3 for ``b"123456789"``)."""
    c = 0
    for b in data:
        c ^= b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def split_vn(frame: bytes) -> tuple[list[str] | None, str]:
    """Check a VectorNav sentence ``$BODY*XX`` or ``$BODY*XXXX`` (CR/LF removed): (fields,
    "") or (None, reason)."""
    star = frame.rfind(b"*")
    if frame[:1] != b"$":
        return None, "framing"
    if star == -1 or not _HEX.fullmatch(frame[star + 1 :]):
        return None, "checksum"
    body, tail = frame[1:star], frame[star + 1 :]
    want = nmea_checksum(body) if len(tail) == 2 else crc16(body)
    if int(tail, 16) != want:
        return None, "checksum"
    if not body or any(c < 0x20 or c > 0x7E or c == 0x2A for c in body):
        return None, "framing"
    return body.decode("ascii").split(","), ""


class AhrsDriver(LineSensorDriver):
    """Decoder of ``$VNYMR``; values ``heading, pitch, roll`` [rad], ``rate, p, q`` [rad/s].

    Options: ``max_rate`` [rad/s] (a body rate beyond it is refused ``range``; the VN-100's
    gyros measure ±2000 °/s).
    """

    name = "ahrs"
    default_baudrate = 115200
    frame_starts = b"$"
    max_line = MAX_SENTENCE

    def __init__(
        self, url: str, *, max_rate: float = math.radians(2000.0), **port: Unpack[PortOptions]
    ) -> None:
        super().__init__(url, **port)
        self.max_rate = float(max_rate)

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one sentence without CR/LF: the measurement, or none (and a counted reason)."""
        fields, reason = split_vn(frame)
        if fields is None:
            self.health.reject(reason)
            return []
        if fields[0] != "VNYMR" or len(fields) != 13:
            self.health.reject("framing")
            return []
        v = [decimal(f) for f in fields[1:]]
        if any(x is None for x in v):
            self.health.reject("field")
            return []
        values = self._values(v)  # type: ignore[arg-type]
        if values is None:
            self.health.reject("range")
            return []
        return [Measurement(t=t, sensor=self.name, values=values)]

    def _values(self, v: Sequence[float]) -> dict[str, float] | None:
        yaw, pitch, roll = v[0:3]
        mag, accel, gyro = v[3:6], v[6:9], v[9:12]
        if abs(yaw) > 360.0 or abs(pitch) > 90.0 or abs(roll) > 180.0:
            return None
        if math.hypot(*mag) > MAX_FIELD or math.hypot(*accel) > MAX_ACCEL:
            return None
        if any(abs(w) > self.max_rate for w in gyro):
            return None
        heading = math.radians(yaw) % (2.0 * math.pi)
        return {
            "heading": heading if heading < 2.0 * math.pi else 0.0,  # -1e-17 % 2π rounds to 2π
            "pitch": math.radians(pitch),
            "roll": math.radians(roll),
            "rate": gyro[2],
            "p": gyro[0],
            "q": gyro[1],
        }


def encode_vnymr(
    yaw_deg: float,
    pitch_deg: float,
    roll_deg: float,
    mag: Sequence[float] = (0.0, 0.0, 0.0),
    accel: Sequence[float] = (0.0, 0.0, -9.81),
    gyro: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    crc: bool = False,
) -> bytes:
    """One ``$VNYMR`` sentence with CR LF, in the VN-100's field widths: angles [deg] to
    0.001°, field [gauss] to 1e-4, acceleration [m/s²] to 0.001, rates [rad/s] to 1e-6;
    ``*XX`` XOR checksum, or with ``crc`` the ``*XXXX`` CRC-16."""
    nums = [f"{x:+08.3f}" for x in (yaw_deg, pitch_deg, roll_deg)]
    nums += [f"{x:+08.4f}" for x in mag]
    nums += [f"{x:+07.3f}" for x in accel]
    nums += [f"{x:+010.6f}" for x in gyro]
    body = ("VNYMR," + ",".join(nums)).encode("ascii")
    tail = f"*{crc16(body):04X}" if crc else f"*{nmea_checksum(body):02X}"
    return b"$" + body + tail.encode() + b"\r\n"
