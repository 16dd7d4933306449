"""The Water Linked DVL's wire format, read: the line framer, the CRC-8, and the decoding of
serial packets and JSON objects into rovd's values (``drivers/dvl.py`` has the driver and the
meaning of every value; HARDWARE_PROTOCOLS §9.1 the protocol).

:class:`DvlDecoder` is pure: a line in, (values, refusal reason, command reply) out; it keeps
no state beyond its range limits.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from typing import Any, NamedTuple

from .framing import LineFramer, decimal
from .measurement import SensorHealth

TCP_PORT = 16171
"""The DVL's JSON stream server port."""
MAX_PACKET = 200
"""Longest serial packet kept [bytes]; a ``wrz`` with its covariance is ~130."""
MAX_JSON = 4096
"""Longest JSON line kept [bytes]; a velocity report with four transducers is ~900."""
REPLIES = {"wra": "ack", "wrv": "version", "wrw": "product", "wrc": "config"}
"""The DVL's answers to commands that are not errors, by packet type."""
ERRORS = {"wr?": "malformed", "wr!": "checksum"}
"""The DVL's refusals of a command, by packet type."""

_HEX2 = re.compile(rb"[0-9A-Fa-f]{2}")
_STAMP = re.compile(r"\d{1,19}")


def crc8(data: bytes) -> int:
    """CRC-8 of ``data``: poly 0x07, init 0x00, no reflection, xorout 0x00 (check: 0xf4 for
    ``b"123456789"``), the Water Linked serial protocol's checksum."""
    c = 0
    for b in data:
        c ^= b
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
    return c


def with_crc(body: str) -> bytes:
    """``body`` as a packet: its CRC-8 as ``*xx`` and LF (a command, or a reply in tests)."""
    raw = body.encode("ascii")
    return raw + f"*{crc8(raw):02x}\n".encode()


def split_packet(frame: bytes) -> tuple[list[str] | None, str]:
    """Check a serial packet ``w...*xx`` (CR/LF removed): (fields, "") or (None, reason)."""
    star = frame.rfind(b"*")
    if star == -1 or not _HEX2.fullmatch(frame[star + 1 :]):
        return None, "checksum"
    body = frame[:star]
    if int(frame[star + 1 :], 16) != crc8(body):
        return None, "checksum"
    if any(c < 0x20 or c > 0x7E or c == 0x2A for c in body):
        return None, "framing"
    return body.decode("ascii").split(","), ""


class DvlFramer(LineFramer):
    """Cut the DVL's bytes into lines: a serial packet starts at ``w`` (a ``w`` or ``{`` inside
    one cuts it short: counted ``framing``) and a JSON object at ``{`` (braces nest inside it,
    so only CR/LF ends it). Over-long lines are dropped (``overflow``); each line carries the
    arrival time of the chunk in which its first byte came."""

    def __init__(self, health: SensorHealth) -> None:
        super().__init__(b"w{", MAX_PACKET, health, opaque={ord("{"): MAX_JSON})


class Decoded(NamedTuple):
    """What one line is: ``values`` (a measurement's), else a refusal ``reason``, else a
    command ``reply`` (its fields; JSON responses as ``["response"]``)."""

    values: dict[str, float] | None
    reason: str = ""
    reply: list[str] | None = None


class DvlDecoder:
    """Serial packets (``wrz``, ``wrx``, ``wrp``, replies) and JSON objects (``velocity``,
    ``position_local``, responses) to values; ``max_speed_m_s`` [m/s] and ``max_altitude_m``
    [m] are its range limits."""

    def __init__(self, max_speed_m_s: float, max_altitude_m: float) -> None:
        self.max_speed_m_s = float(max_speed_m_s)
        self.max_altitude_m = float(max_altitude_m)

    def decode(self, frame: bytes) -> Decoded:
        """One line without CR/LF."""
        if frame[:1] == b"{":
            return self._json(frame)
        fields, reason = split_packet(frame)
        if fields is None:
            return Decoded(None, reason)
        kind = fields[0]
        if kind in REPLIES or kind in ERRORS:
            return Decoded(None, "", fields)
        if kind == "wrz" and len(fields) >= 12:
            return self._velocity(
                fields[1:4], fields[4], fields[5], fields[6], fields[7].split(";"), *fields[8:12]
            )
        if kind == "wrx" and len(fields) >= 9:  # time,vx,vy,vz,fom,altitude,valid,status
            return self._velocity(
                fields[2:5], fields[7], fields[6], fields[5], None, "", "", fields[1], fields[8]
            )
        if kind == "wrp" and len(fields) >= 10:
            if decimal(fields[1]) is None:  # the time stamp: not reported, but a number
                return Decoded(None, "field")
            return self._dead_reckoning(fields[2:6], fields[6:9], fields[9])
        return Decoded(None, "framing")

    def _velocity(
        self,
        v: Sequence[str],
        valid: str,
        altitude: str,
        fom: str,
        cov: Sequence[str] | None,
        tov: str,
        tot: str,
        dt_ms: str,
        status: str,
    ) -> Decoded:
        if valid not in ("y", "n") or decimal(dt_ms) is None:  # the time since the last report
            return Decoded(None, "field")  # is not reported, but it must be a number
        ok = valid == "y"
        alt, merit, st = decimal(altitude), decimal(fom), _status(status)
        variances = [math.nan] * 3
        if cov is not None:
            c = [decimal(x, exponent=True) for x in cov]
            if len(c) != 9 or any(x is None for x in c):
                return Decoded(None, "field")
            variances = [c[0], c[4], c[8]]  # type: ignore[list-item]
        if alt is None or merit is None or st is None:
            return Decoded(None, "field")
        vel = [math.nan] * 3
        if ok:  # a report without bottom lock carries no velocity, whatever its fields say
            parsed = [decimal(x) for x in v]
            if any(x is None for x in parsed):
                return Decoded(None, "field")
            vel = parsed  # type: ignore[assignment]
        latency = _latency(tov, tot)
        if latency is None:
            return Decoded(None, "field")
        return self._velocity_values(ok, vel, alt, merit, variances, latency, st)

    def _velocity_values(
        self,
        ok: bool,
        vel: Sequence[float],
        alt: float,
        merit: float,
        variances: Sequence[float],
        latency: float,
        status: float,
    ) -> Decoded:
        if ok and any(abs(x) > self.max_speed_m_s for x in vel):
            return Decoded(None, "range")
        if alt > self.max_altitude_m or merit < 0.0 or any(x < 0.0 for x in variances):
            return Decoded(None, "range")
        values = {"vx": vel[0], "vy": vel[1], "vz": vel[2], "valid": 1.0 if ok else 0.0}
        values["altitude"] = alt if alt > 0.0 else math.nan
        values["fom"] = merit
        values.update(zip(("var_vx", "var_vy", "var_vz"), variances, strict=True))
        values["latency"] = latency
        values["status"] = status
        return Decoded(values)

    def _dead_reckoning(self, pos: Sequence[str], angles: Sequence[str], status: str) -> Decoded:
        p = [decimal(x) for x in pos]
        a = [decimal(x) for x in angles]
        st = _status(status)
        if any(x is None for x in p) or any(x is None for x in a) or st is None:
            return Decoded(None, "field")
        return self._dr_values(p, a, st)  # type: ignore[arg-type]

    def _dr_values(
        self, pos: Sequence[float], angles_deg: Sequence[float], status: float
    ) -> Decoded:
        if pos[3] < 0.0 or any(abs(x) > 360.0 for x in angles_deg):
            return Decoded(None, "range")
        values = dict(zip(("dr_x", "dr_y", "dr_z", "dr_std"), pos, strict=True))
        for k, deg in zip(("dr_roll", "dr_pitch", "dr_yaw"), angles_deg, strict=True):
            values[k] = math.radians(deg)
        values["status"] = status
        return Decoded(values)

    def _json(self, frame: bytes) -> Decoded:
        try:
            obj = json.loads(frame)
        except (ValueError, RecursionError):  # bad JSON, bad UTF-8, nesting too deep
            return Decoded(None, "framing")
        if not isinstance(obj, dict):
            return Decoded(None, "framing")
        kind = obj.get("type")
        if kind == "velocity":
            return self._json_velocity(obj)
        if kind == "position_local":
            p = [_json_num(obj.get(k)) for k in ("x", "y", "z", "std")]
            a = [_json_num(obj.get(k)) for k in ("roll", "pitch", "yaw")]
            st = _json_status(obj.get("status"))
            if any(x is None for x in p) or any(x is None for x in a) or st is None:
                return Decoded(None, "field")
            return self._dr_values(p, a, st)  # type: ignore[arg-type]
        if "response_to" in obj:  # the answer to a JSON command: not a measurement
            return Decoded(None, "", ["response"])
        return Decoded(None, "framing")

    def _json_velocity(self, obj: dict[str, Any]) -> Decoded:
        valid = obj.get("velocity_valid")
        if not isinstance(valid, bool):
            return Decoded(None, "field")
        alt, merit = _json_num(obj.get("altitude")), _json_num(obj.get("fom"))
        st = _json_status(obj.get("status"))
        cov = obj.get("covariance")
        if isinstance(cov, list) and len(cov) == 3 and all(isinstance(r, list) for r in cov):
            cov = [x for row in cov for x in row]
        c = [_json_num(x) for x in cov] if isinstance(cov, list) else []
        if alt is None or merit is None or st is None or len(c) != 9 or None in c:
            return Decoded(None, "field")
        vel = [math.nan] * 3
        if valid:
            parsed = [_json_num(obj.get(k)) for k in ("vx", "vy", "vz")]
            if None in parsed:
                return Decoded(None, "field")
            vel = parsed  # type: ignore[assignment]
        latency = _json_latency(obj.get("time_of_validity"), obj.get("time_of_transmission"))
        if latency is None:
            return Decoded(None, "field")
        var = [c[0], c[4], c[8]]
        return self._velocity_values(valid, vel, alt, merit, var, latency, st)  # type: ignore[arg-type]


def _status(s: str) -> float | None:
    return float(s) if s in ("0", "1") else None


def _latency(tov: str, tot: str) -> float | None:
    """(time of transmission − time of validity) [s]; NaN when a stamp is absent or the
    difference is not positive; None when a stamp is not a number."""
    if tov == "" or tot == "":
        return math.nan
    if not (_STAMP.fullmatch(tov) and _STAMP.fullmatch(tot)):
        return None
    return _json_latency(int(tov), int(tot))


def _json_latency(tov: Any, tot: Any) -> float | None:
    if tov is None or tot is None:
        return math.nan
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in (tov, tot)):
        return None
    if tov <= 0 or tot < tov or tot - tov > 10**8:  # unset clock, or more than 100 s late
        return math.nan
    return (tot - tov) * 1e-6


def _json_num(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    try:
        v = float(x)
    except OverflowError:  # an integer beyond any float
        return None
    return v if math.isfinite(v) else None


def _json_status(x: Any) -> float | None:
    return float(x) if x in (0, 1) and not isinstance(x, bool) else None
