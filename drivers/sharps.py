"""SHARPS acoustic XYZ position (paper Table V: 5 mm, 10 Hz) as a ``$PSIMSSB`` sentence.

There is no public SHARPS wire format (HARDWARE_PROTOCOLS.md §4); the project reads the
Kongsberg-style NMEA-0183 sentence

    $PSIMSSB,<time>,<name>,<A|V>,<err>,<C|P|U>,<H|N|E>,<M|F|P>,<x>,<y>,<depth>,<acc>,<add>,...*hh

Field 1 ``hhmmss.ss`` fix time, 2 transponder, 3 ``A`` ok / ``V`` bad, 4 error code, 5 coordinate
system (``C`` Cartesian), 6 orientation (``N`` north-up, ``E`` east-up, ``H`` heading-up), 7
``M`` measured / ``F`` filtered / ``P`` predicted, 8 x [m], 9 y [m], 10 depth [m], 11 expected
accuracy [m], 12… additional fields (accepted and ignored).

Mapping to the world frame of the paper (x1, x2 world, z = depth, positive down): with ``N``
the sentence's x is x1 and y is x2; with ``E`` (x east, y north) they are swapped. ``H``
(vehicle-relative) and non-Cartesian fixes are refused (``framing``). Status ``V``, an error code
or a fix type not in ``accept_fix_types`` is refused (``status``); empty x/y/depth (``field``);
values beyond ``max_abs_xy_m`` / ``depth_range_m`` (``range``).
"""

from __future__ import annotations

import math
import re
from typing import Unpack

from .framing import nmea_checksum, split_nmea
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortOptions

MAX_SENTENCE = 164
"""Longest sentence kept [bytes]; NMEA allows 82, ``$PSIMSSB`` with long add-info exceeds it."""


_NUMBER = re.compile(r"[+-]?\d{1,9}(?:\.\d*)?")


def _num(s: str) -> float | None:
    """A plain decimal number; ``float`` alone would also take "1_000", " 1", "inf", "1e3"."""
    if not _NUMBER.fullmatch(s):
        return None
    v = float(s)
    return v if math.isfinite(v) else None


class SharpsDriver(LineSensorDriver):
    """Decoder of ``$PSIMSSB`` position fixes; values ``x, y, z`` [m] world, ``accuracy`` [m].

    Options: ``require_checksum`` (default True; some bridges omit ``*hh``), ``accept_fix_types``
    (default ``"MF"``: measured and filtered, not predicted), ``max_abs_xy_m`` [m],
    ``depth_range_m`` (min, max) [m].
    """

    name = "sharps"
    default_baudrate = 9600
    frame_starts = b"$"
    max_line = MAX_SENTENCE

    def __init__(
        self,
        url: str,
        *,
        require_checksum: bool = True,
        accept_fix_types: str = "MF",
        max_abs_xy_m: float = 10_000.0,
        depth_range_m: tuple[float, float] = (-20.0, 12_000.0),
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        self.require_checksum = require_checksum
        self.accept_fix_types = accept_fix_types
        self.max_abs_xy_m = float(max_abs_xy_m)
        self.depth_range_m = (float(depth_range_m[0]), float(depth_range_m[1]))

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one sentence without CR/LF: the fix, or none (and a counted reason)."""
        fields, reason = split_nmea(frame, require_checksum=self.require_checksum)
        if fields is None:
            self.health.reject(reason)
            return []
        if fields[0] != "PSIMSSB":
            self.health.reject("framing")  # another sentence on the line: not a position fix
            return []
        if len(fields) < 12:
            self.health.reject("framing")
            return []
        status, err, coord, orient, kind = fields[3], fields[4], fields[5], fields[6], fields[7]
        if coord != "C" or orient not in ("N", "E"):
            self.health.reject("framing")
            return []
        fix_ok = len(kind) == 1 and kind in self.accept_fix_types
        if status != "A" or err.strip() not in ("", "0") or not fix_ok:
            self.health.reject("status")
            return []
        a, b, z = _num(fields[8]), _num(fields[9]), _num(fields[10])
        if a is None or b is None or z is None:
            self.health.reject("field")
            return []
        x, y = (a, b) if orient == "N" else (b, a)
        lo, hi = self.depth_range_m
        if abs(x) > self.max_abs_xy_m or abs(y) > self.max_abs_xy_m or not lo <= z <= hi:
            self.health.reject("range")
            return []
        values = {"x": x, "y": y, "z": z}
        acc = _num(fields[11])
        if acc is not None:
            values["accuracy"] = acc
        return [Measurement(t=t, sensor=self.name, values=values)]


def encode_psimssb(
    x: float,
    y: float,
    z: float,
    *,
    t: float = 0.0,
    transponder: str = "B01",
    status: str = "A",
    fix_type: str = "M",
    accuracy: float = 0.005,
    checksum: bool = True,
) -> bytes:
    """One ``$PSIMSSB`` sentence, north-up Cartesian, with CR LF.

    x, y: world position [m] (x1, x2); z: depth [m], positive down; t: time of day of the fix
    [s since midnight], written ``hhmmss.sss``; accuracy [m]. Positions are written to 1 mm.
    """
    t = t % 86400.0
    hh, rem = divmod(t, 3600.0)
    mm, ss = divmod(rem, 60.0)
    stamp = f"{int(hh):02d}{int(mm):02d}{ss:06.3f}"
    body = (
        f"PSIMSSB,{stamp},{transponder},{status},,C,N,{fix_type},"
        f"{x:.3f},{y:.3f},{z:.3f},{accuracy:.3f},N,,"
    ).encode("ascii")
    tail = f"*{nmea_checksum(body):02X}".encode() if checksum else b""
    return b"$" + body + tail + b"\r\n"
