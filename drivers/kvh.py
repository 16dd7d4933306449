"""KVH Azimuth Digital Gyro Compass: heading (1°), pitch and roll (0.1°) at 20 Hz (Table V).

There is no public ADGC specification (HARDWARE_PROTOCOLS.md §2); the project reads the two
GyroTrac/ADCU output formats of §2.2:

* NMEA heading ``$HCHDT,XXX.X,T*hh`` (true), ``$HCHDM,XXX.X,M*hh`` (magnetic) and
  ``$HCHDG,XXX.X,,,,*hh``: the XOR checksum is required; which sentences are accepted is an
  option (default HDT and HDM); talkers ``HC``, ``HE``, ``GP``.
* KVH attitude ``%PPPP,RRRR,AAAA``: pitch, roll and azimuth in signed tenths of a degree, no
  checksum, so the pattern and ranges are strict: |pitch| ≤ 90°, |roll| ≤ 180°, 0 ≤ azimuth < 360°.

Values (radians): ``heading`` in [0, 2π) from either format, plus ``pitch`` and ``roll`` from
attitude frames.
"""

from __future__ import annotations

import math
import re
from typing import Unpack

from .framing import RateGate, nmea_checksum, split_nmea
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortOptions

MAX_LINE = 82  # NMEA 0183 sentence limit, CR LF included

_ATT = re.compile(rb"%([+-]?\d{1,4}),([+-]?\d{1,4}),([+-]?\d{1,4})")
_HEADING = re.compile(r"\d{1,3}(?:\.\d*)?")
_TALKERS = ("HC", "HE", "GP")
_UNIT_LETTER = {"HDT": "T", "HDM": "M"}


class KvhDriver(LineSensorDriver):
    """Decoder of KVH heading sentences and ``%`` attitude frames.

    Options: ``sentences`` (accepted NMEA heading sentence types, default ``("HDT", "HDM")``),
    ``attitude`` (accept ``%`` frames, default True), ``max_turn_rate`` [rad/s] of the
    :class:`~rovd.drivers.framing.RateGate` on the heading (None: off; refusals counted
    ``rate``); it guards the checksum-less ``%`` frames (a checksummed heading seeds it).
    """

    name = "kvh"
    default_baudrate = 9600
    frame_starts = b"$%"
    max_line = MAX_LINE

    def __init__(
        self,
        url: str,
        *,
        sentences: tuple[str, ...] = ("HDT", "HDM"),
        attitude: bool = True,
        max_turn_rate: float | None = math.radians(60.0),
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        self.sentences = tuple(sentences)
        self.attitude = attitude
        # allowance: 3 deg, above the compass's 1 deg precision; min period: one 20 Hz frame
        if max_turn_rate is not None:
            self._gate = RateGate(max_turn_rate, math.radians(3.0), 0.05, wrap=2 * math.pi)

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one frame without CR/LF: the measurements it releases (see the rate gate)."""
        if frame[:1] == b"%":
            return self._parse_attitude(frame, t)
        fields, reason = split_nmea(frame, require_checksum=True)
        if fields is None:
            self.health.reject(reason)
            return []
        addr = fields[0]
        kind = addr[2:]
        if len(addr) != 5 or addr[:2] not in _TALKERS or kind not in self.sentences:
            self.health.reject("framing")
            return []
        if len(fields) < 2 or not _HEADING.fullmatch(fields[1]):
            self.health.reject("field")
            return []
        want = _UNIT_LETTER.get(kind)
        if want is not None and (len(fields) < 3 or fields[2] != want):
            self.health.reject("framing")
            return []
        deg = float(fields[1])
        if not 0.0 <= deg < 360.0:
            self.health.reject("range")
            return []
        m = Measurement(t=t, sensor=self.name, values={"heading": math.radians(deg)})
        return self._admit(m, m.values["heading"], trusted=True)  # checksummed: seeds at once

    def _parse_attitude(self, frame: bytes, t: float) -> list[Measurement]:
        if not self.attitude:
            self.health.reject("framing")
            return []
        m = _ATT.fullmatch(frame)
        if m is None:
            self.health.reject("framing")
            return []
        pitch, roll, azimuth = (int(g) for g in m.groups())
        if abs(pitch) > 900 or abs(roll) > 1800 or not 0 <= azimuth < 3600:
            self.health.reject("range")
            return []
        values = {
            "heading": math.radians(azimuth / 10.0),
            "pitch": math.radians(pitch / 10.0),
            "roll": math.radians(roll / 10.0),
        }
        m = Measurement(t=t, sensor=self.name, values=values)
        return self._admit(m, values["heading"])


def encode_hdt(heading: float, *, sentence: str = "HDT", talker: str = "HC") -> bytes:
    """``$HCHDT,XXX.X,T*hh\\r\\n`` for ``heading`` [rad] (any value; written in [0, 360) deg)."""
    deg = round(math.degrees(heading) % 360.0, 1) % 360.0
    letter = _UNIT_LETTER.get(sentence, "")
    body = f"{talker}{sentence},{deg:05.1f},{letter}".encode()
    return b"$" + body + f"*{nmea_checksum(body):02X}\r\n".encode()


def encode_attitude(pitch: float, roll: float, heading: float) -> bytes:
    """``%PPPP,RRRR,AAAA\\r\\n``: pitch, roll, heading [rad] as signed tenths of a degree."""
    p = round(math.degrees(pitch) * 10.0)
    r = round(math.degrees(roll) * 10.0)
    a = round(math.degrees(heading) % 360.0 * 10.0) % 3600
    return f"%{p:+04d},{r:+04d},{a:04d}\r\n".encode()
