"""USBL position fix as NMEA 0183 ``GGA`` from the topside (HARDWARE_PROTOCOLS §9.2).

Every USBL topside (Water Linked Underwater GPS, SeaTrac's PC software, Kongsberg bridges) can
write the vehicle's position as a standard GGA sentence, any talker (``$GPGGA``, ``$GNGGA``):

    $--GGA,hhmmss.ss,ddmm.mmmm,N|S,dddmm.mmmm,E|W,quality,satellites,hdop,altitude,M,
           geoid separation,M,age of differential,station*hh

The XOR checksum is required. Fix quality 0 (invalid) is refused ``status``; empty latitude or
longitude (no fix) ``field``; other sentences on the line ``framing``; a position farther than
``max_range_m`` from the origin ``range``. Extra trailing fields are accepted, and a sentence
cut after the altitude's unit is still read (some bridges drop the empty tail).

Values (sensor ``usbl``): ``x`` north and ``y`` east [m] of the fix in the WGS-84 local tangent
plane about the configured origin (:class:`~rovd.drivers.geodesy.LocalTangentPlane`; the
flat-frame error bound is stated there: the plane is exact, and a 1 km range is where an
equirectangular shortcut would be off by ~8 cm); ``z`` down [m] = −(altitude − origin
altitude) when the altitude field is present, else absent (the plane's own ``d`` is not used:
it departs from the sea surface by r²/2R, 7.8 cm at 1 km); ``age`` [s] = UTC of arrival −
UTC of the fix when the sentence has a time (midnight wrap handled: the fix is taken within
±12 h of the arrival), NaN otherwise; ``quality`` (the GGA fix quality); ``hdop`` (NaN when
empty; a USBL writes its own meaning there, or nothing).

The arrival's UTC comes from :attr:`UsblDriver.utc_of`, a map from the monotonic arrival stamp
to Unix UTC seconds (the lock-step bench replaces it with its simulated clock).
"""

from __future__ import annotations

import logging
import math
import re
import time
from collections.abc import Callable
from typing import Unpack

from .framing import decimal, nmea_checksum, split_nmea
from .geodesy import LocalTangentPlane
from .measurement import Measurement
from .serial_base import LineSensorDriver, PortOptions

log = logging.getLogger(__name__)

MAX_SENTENCE = 120
"""Longest sentence kept [bytes]; NMEA allows 82, some topsides write more decimals."""

_ADDRESS = re.compile(r"[A-Z]{2}GGA")
_TIME = re.compile(r"(\d\d)(\d\d)(\d\d(?:\.\d{1,6})?)")
_LAT = re.compile(r"(\d\d)(\d\d(?:\.\d{1,9})?)")
_LON = re.compile(r"(\d{3})(\d\d(?:\.\d{1,9})?)")
_DAY = 86400.0


def _wall_clock(t: float) -> float:
    """Unix UTC [s] of monotonic stamp ``t``."""
    return time.time() - (time.monotonic() - t)


def _angle(
    text: str, hemi: str, pattern: re.Pattern[str], limit: float, signs: str
) -> float | None:
    """Degrees of ``ddmm.mmmm`` / ``dddmm.mmmm`` with its hemisphere letter (``signs``: the
    positive letter, then the negative one); None when malformed or out of range."""
    m = pattern.fullmatch(text)
    if m is None or hemi not in signs:
        return None
    minutes = float(m.group(2))
    deg = int(m.group(1)) + minutes / 60.0
    if minutes >= 60.0 or deg > limit:
        return None
    return deg if hemi == signs[0] else -deg


def _seconds_of_day(text: str) -> float | None:
    m = _TIME.fullmatch(text)
    if m is None:
        return None
    h, mi, s = int(m.group(1)), int(m.group(2)), float(m.group(3))
    if h > 23 or mi > 59 or s >= 61.0:  # 60.x: a leap second
        return None
    return h * 3600.0 + mi * 60.0 + s


class UsblDriver(LineSensorDriver):
    """Decoder of GGA fixes into local NED (see the module).

    Options: ``origin_lat``, ``origin_lon`` [deg] and ``origin_alt`` [m] of the local frame
    (the config requires the origin when the sensor is enabled; without one, as in
    ``rovd probe usbl`` on a default config, the first accepted fix becomes the origin,
    logged); ``max_range_m`` [m] from the origin; ``require_checksum``.

    Attributes: ``utc_of`` (monotonic stamp → Unix UTC [s]; default: the wall clock now, less
    the stamp's age), ``plane`` (the local tangent plane, None until there is an origin).
    """

    name = "usbl"
    default_baudrate = 4800
    frame_starts = b"$"
    max_line = MAX_SENTENCE

    def __init__(
        self,
        url: str,
        *,
        origin_lat: float | None = None,
        origin_lon: float | None = None,
        origin_alt: float = 0.0,
        max_range_m: float = 10_000.0,
        require_checksum: bool = True,
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        if (origin_lat is None) != (origin_lon is None):
            raise ValueError("origin_lat and origin_lon: both or neither")
        self.origin_alt = float(origin_alt)
        self.plane: LocalTangentPlane | None = None
        if origin_lat is not None and origin_lon is not None:
            self.plane = LocalTangentPlane(origin_lat, origin_lon, self.origin_alt)
        self.max_range_m = float(max_range_m)
        self.require_checksum = bool(require_checksum)
        self.utc_of: Callable[[float], float] = _wall_clock

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one sentence without CR/LF: the fix, or none (and a counted reason)."""
        fields, reason = split_nmea(frame, require_checksum=self.require_checksum)
        if fields is None:
            self.health.reject(reason)
            return []
        if not _ADDRESS.fullmatch(fields[0]) or len(fields) < 11:
            self.health.reject("framing")
            return []
        quality = fields[6]
        if not quality.isdigit() or len(quality) > 1:
            self.health.reject("field")
            return []
        if quality == "0":
            self.health.reject("status")
            return []
        lat = _angle(fields[2], fields[3], _LAT, 90.0, "NS")
        lon = _angle(fields[4], fields[5], _LON, 180.0, "EW")
        if lat is None or lon is None:
            self.health.reject("field")
            return []
        alt, unit = fields[9], fields[10]
        altitude = decimal(alt) if alt else None
        hdop = decimal(fields[8]) if fields[8] else math.nan
        age = self._age(fields[1], t)
        if (alt and altitude is None) or unit not in ("M", "") or hdop is None or age is None:
            self.health.reject("field")
            return []
        values = self._position(lat, lon, altitude)
        if values is None:
            self.health.reject("range")
            return []
        values.update(age=age, quality=float(quality), hdop=hdop)
        return [Measurement(t=t, sensor=self.name, values=values)]

    def _position(self, lat: float, lon: float, altitude: float | None) -> dict[str, float] | None:
        """``x, y`` [m] (and ``z`` with an altitude) about the origin; None beyond range."""
        if self.plane is None:
            log.info("usbl: no configured origin; the first fix (%.7f, %.7f) is it", lat, lon)
            self.plane = LocalTangentPlane(lat, lon, self.origin_alt)
        n, e, _ = self.plane.to_ned(lat, lon, self.origin_alt if altitude is None else altitude)
        if math.hypot(n, e) > self.max_range_m:
            return None
        values = {"x": n, "y": e}
        if altitude is not None:
            values["z"] = -(altitude - self.origin_alt)
        return values

    def _age(self, text: str, t: float) -> float | None:
        """Arrival UTC − fix UTC [s], wrapped into ±12 h (a fix just before midnight read just
        after it); NaN without a time; None when the time is malformed."""
        if not text:
            return math.nan
        fix = _seconds_of_day(text)
        if fix is None:
            return None
        age = (self.utc_of(t) - fix) % _DAY
        return age - _DAY if age > _DAY / 2 else age


def _ddmm(value: float, width: int) -> tuple[str, bool]:
    """``ddmm.mmmmmm`` (``width`` degree digits) of |value| [deg] to 1e-6 minute (~2 mm), and
    whether ``value`` is negative."""
    micro_min = round(abs(value) * 60e6)
    deg, rem = divmod(micro_min, 60_000_000)
    mins, frac = divmod(rem, 1_000_000)
    return f"{deg:0{width}d}{mins:02d}.{frac:06d}", value < 0


def encode_gga(
    lat_deg: float,
    lon_deg: float,
    utc_s: float | None,
    quality: int = 1,
    satellites: int | None = None,
    hdop: float | None = None,
    altitude_m: float | None = None,
    talker: str = "GP",
) -> bytes:
    """One ``$--GGA`` sentence with its XOR checksum and CR LF.

    lat_deg, lon_deg: WGS-84 [deg] (written to 1e-6 minute, ~2 mm); utc_s: seconds since
    midnight UTC of the fix (None: empty time field; written to 1 ms); quality: fix quality
    (0 invalid); satellites, hdop: None for empty fields; altitude_m: [m] above the geoid
    (None: empty).
    """
    lat, south = _ddmm(lat_deg, 2)
    lon, west = _ddmm(lon_deg, 3)
    stamp = ""
    if utc_s is not None:
        ms = round(utc_s * 1000.0) % 86_400_000
        h, rem = divmod(ms, 3_600_000)
        mi, rem = divmod(rem, 60_000)
        stamp = f"{h:02d}{mi:02d}{rem // 1000:02d}.{rem % 1000:03d}"
    sats = "" if satellites is None else f"{int(satellites):02d}"
    dop = "" if hdop is None else f"{hdop:.1f}"
    alt = "" if altitude_m is None else f"{altitude_m:.3f}"
    body = (
        f"{talker}GGA,{stamp},{lat},{'S' if south else 'N'},{lon},{'W' if west else 'E'},"
        f"{int(quality)},{sats},{dop},{alt},M,,M,,"
    ).encode("ascii")
    return b"$" + body + f"*{nmea_checksum(body):02X}\r\n".encode()
