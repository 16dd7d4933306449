"""Water Linked DVL-A50 / A125: bottom-track velocity and dead reckoning (HARDWARE_PROTOCOLS §9.1).

One driver, two transports, chosen by the URL:

* a pyserial URL (``/dev/ttyUSB0``, ``/dev/pts/N``, ``loop://``): the serial protocol 2.x,
  115200 8N1. Packets are ``w`` + direction (``r`` from the DVL) + a letter, ``,``-separated
  fields and ``*xx``, a CRC-8 (poly 0x07, init 0, no reflection, xorout 0; :func:`crc8`) of
  every byte before the ``*`` as two hex digits, required on everything the DVL sends;
* ``tcp://host[:port]`` (port 16171 by default): the newline-delimited JSON stream, read through
  pyserial's ``socket://``, so the base class's reconnect loop reopens a dropped link (a DVL in
  thermal shutdown drops it).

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

import json
import logging
import math
import re
import time
from collections import Counter
from collections.abc import Sequence
from typing import Any, Unpack

from .framing import decimal
from .measurement import Measurement, SensorHealth
from .serial_base import LineSensorDriver, PortOptions

log = logging.getLogger(__name__)

TCP_PORT = 16171
"""The DVL's JSON stream server port."""
MAX_PACKET = 200
"""Longest serial packet kept [bytes]; a ``wrz`` with its covariance is ~130."""
MAX_JSON = 4096
"""Longest JSON line kept [bytes]; a velocity report with four transducers is ~900."""

_HEX2 = re.compile(rb"[0-9A-Fa-f]{2}")
_STAMP = re.compile(r"\d{1,19}")
_REPLIES = {"wra": "ack", "wrv": "version", "wrw": "product", "wrc": "config"}
_ERRORS = {"wr?": "malformed", "wr!": "checksum"}


def crc8(data: bytes) -> int:
    """CRC-8 of ``data``: poly 0x07, init 0x00, no reflection, xorout 0x00 (check: 0xf4 for
    ``b"123456789"``), the Water Linked serial protocol's checksum."""
    c = 0
    for b in data:
        c ^= b
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
    return c


def _with_crc(body: str) -> bytes:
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


class DvlFramer:
    """Cut the DVL's bytes into lines: a serial packet starts at ``w`` (a ``w`` or ``{`` inside
    one cuts it short: counted ``framing``) and a JSON object at ``{`` (braces nest inside it,
    so only CR/LF ends it). Over-long lines are dropped (``overflow``); each line carries the
    arrival time of the chunk in which its first byte came."""

    _HUNT = re.compile(rb"[w{]")
    _STOPS = {ord("w"): re.compile(rb"[w{\r\n]"), ord("{"): re.compile(rb"[\r\n]")}
    _CAPS = {ord("w"): MAX_PACKET, ord("{"): MAX_JSON}

    def __init__(self, health: SensorHealth) -> None:
        self._health = health
        self._buf = bytearray()
        self._kind: int | None = None
        self._t = 0.0
        self.skipped = 0

    def reset(self) -> None:
        self._buf.clear()
        self._kind = None

    def _skip(self, segment: bytes) -> None:
        self.skipped += len(segment) - segment.count(b"\r") - segment.count(b"\n")

    def push(self, data: bytes, t: float) -> list[tuple[bytes, float]]:
        frames: list[tuple[bytes, float]] = []
        i, n = 0, len(data)
        while i < n:
            if self._kind is None:
                m = self._HUNT.search(data, i)
                if m is None:
                    self._skip(data[i:])
                    break
                self._skip(data[i : m.start()])
                self._kind = data[m.start()]
                self._buf = bytearray(data[m.start() : m.start() + 1])
                self._t = t
                i = m.start() + 1
                continue
            m = self._STOPS[self._kind].search(data, i)
            end = n if m is None else m.start()
            if len(self._buf) + (end - i) > self._CAPS[self._kind]:
                self._health.reject("overflow")
                self.reset()
                i = n if m is None else end
                continue
            self._buf += data[i:end]
            if m is None:
                break
            if data[end] not in (13, 10):  # a new start byte: the packet was cut short
                self._health.reject("framing")
                self._kind = None
                i = end
                continue
            frames.append((bytes(self._buf), self._t))
            self._kind = None
            i = end + 1
        return frames


class DvlVersionError(OSError):
    """The DVL answered ``wcv`` with a protocol major version this driver does not read."""


class DvlDriver(LineSensorDriver):
    """Decoder of the Water Linked DVL's serial packets and JSON stream (see the module).

    Options: ``max_speed_m_s`` [m/s] (a valid velocity component beyond it is refused
    ``range``), ``max_altitude_m`` [m], ``check_version`` (send ``wcv`` at start-up on a serial
    line), ``version_timeout_s`` [s].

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
        **port: Unpack[PortOptions],
    ) -> None:
        super().__init__(url, **port)
        self._framer = DvlFramer(self.health)  # type: ignore[assignment]
        self.socket_url = _socket_url(url)
        self.max_speed_m_s = float(max_speed_m_s)
        self.max_altitude_m = float(max_altitude_m)
        self.check_version = bool(check_version)
        self.version_timeout_s = float(version_timeout_s)
        self.high_temperature = False
        self.high_temperature_reports = 0
        self.replies: Counter[str] = Counter()
        self.protocol_version: str | None = None

    # ---- lines ----------------------------------------------------------------------------

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one line without CR/LF (a serial packet or a JSON object)."""
        if frame[:1] == b"{":
            values, reason = self._parse_json(frame)
        else:
            values, reason = self._parse_packet(frame)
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

    def _parse_packet(self, frame: bytes) -> tuple[dict[str, float] | None, str]:
        fields, reason = split_packet(frame)
        if fields is None:
            return None, reason
        kind = fields[0]
        if kind == "wrz" and len(fields) >= 12:
            return self._velocity(
                fields[1:4], fields[4], fields[5], fields[6], fields[7].split(";"), *fields[8:12]
            )
        if kind == "wrx" and len(fields) >= 9:  # time,vx,vy,vz,fom,altitude,valid,status
            return self._velocity(
                fields[2:5], fields[7], fields[6], fields[5], None, "", "", "", fields[8]
            )
        if kind == "wrp" and len(fields) >= 10:
            return self._dead_reckoning(fields[2:6], fields[6:9], fields[9])
        if kind in _REPLIES or kind in _ERRORS:
            self._reply(kind, fields)
            return None, ""
        return None, "framing"

    def _reply(self, kind: str, fields: list[str]) -> None:
        if kind in _ERRORS:
            self.last_error = f"the DVL refused a command ({kind}: {_ERRORS[kind]})"
            self.replies[_ERRORS[kind]] += 1
            return
        self.replies[_REPLIES[kind]] += 1
        if kind == "wrv" and len(fields) >= 2:
            self.protocol_version = fields[1]

    def _velocity(
        self,
        v: Sequence[str],
        valid: str,
        altitude: str,
        fom: str,
        cov: Sequence[str] | None,
        tov: str,
        tot: str,
        _dt_ms: str,
        status: str,
    ) -> tuple[dict[str, float] | None, str]:
        if valid not in ("y", "n"):
            return None, "field"
        ok = valid == "y"
        alt, merit, st = decimal(altitude), decimal(fom), _status(status)
        variances = [math.nan] * 3
        if cov is not None:
            c = [decimal(x, exponent=True) for x in cov]
            if len(c) != 9 or any(x is None for x in c):
                return None, "field"
            variances = [c[0], c[4], c[8]]  # type: ignore[list-item]
        if alt is None or merit is None or st is None:
            return None, "field"
        vel = [math.nan] * 3
        if ok:  # a report without bottom lock carries no velocity, whatever its fields say
            parsed = [decimal(x) for x in v]
            if any(x is None for x in parsed):
                return None, "field"
            vel = parsed  # type: ignore[assignment]
        latency = _latency(tov, tot)
        if latency is None:
            return None, "field"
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
    ) -> tuple[dict[str, float] | None, str]:
        if ok and any(abs(x) > self.max_speed_m_s for x in vel):
            return None, "range"
        if alt > self.max_altitude_m or merit < 0.0 or any(x < 0.0 for x in variances):
            return None, "range"
        values = {"vx": vel[0], "vy": vel[1], "vz": vel[2], "valid": 1.0 if ok else 0.0}
        values["altitude"] = alt if alt > 0.0 else math.nan
        values["fom"] = merit
        values.update(zip(("var_vx", "var_vy", "var_vz"), variances, strict=True))
        values["latency"] = latency
        values["status"] = status
        return values, ""

    def _dead_reckoning(
        self, pos: Sequence[str], angles: Sequence[str], status: str
    ) -> tuple[dict[str, float] | None, str]:
        p = [decimal(x) for x in pos]
        a = [decimal(x) for x in angles]
        st = _status(status)
        if any(x is None for x in p) or any(x is None for x in a) or st is None:
            return None, "field"
        return self._dr_values(p, a, st)  # type: ignore[arg-type]

    def _dr_values(
        self, pos: Sequence[float], angles_deg: Sequence[float], status: float
    ) -> tuple[dict[str, float] | None, str]:
        if pos[3] < 0.0 or any(abs(x) > 360.0 for x in angles_deg):
            return None, "range"
        values = dict(zip(("dr_x", "dr_y", "dr_z", "dr_std"), pos, strict=True))
        for k, deg in zip(("dr_roll", "dr_pitch", "dr_yaw"), angles_deg, strict=True):
            values[k] = math.radians(deg)
        values["status"] = status
        return values, ""

    def _parse_json(self, frame: bytes) -> tuple[dict[str, float] | None, str]:
        try:
            obj = json.loads(frame)
        except (ValueError, RecursionError):  # bad JSON, bad UTF-8, nesting too deep
            return None, "framing"
        if not isinstance(obj, dict):
            return None, "framing"
        kind = obj.get("type")
        if kind == "velocity":
            return self._json_velocity(obj)
        if kind == "position_local":
            p = [_json_num(obj.get(k)) for k in ("x", "y", "z", "std")]
            a = [_json_num(obj.get(k)) for k in ("roll", "pitch", "yaw")]
            st = _json_status(obj.get("status"))
            if any(x is None for x in p) or any(x is None for x in a) or st is None:
                return None, "field"
            return self._dr_values(p, a, st)  # type: ignore[arg-type]
        if "response_to" in obj:  # the answer to a JSON command: not a measurement
            self.replies["response"] += 1
            return None, ""
        return None, "framing"

    def _json_velocity(self, obj: dict[str, Any]) -> tuple[dict[str, float] | None, str]:
        valid = obj.get("velocity_valid")
        if not isinstance(valid, bool):
            return None, "field"
        alt, merit = _json_num(obj.get("altitude")), _json_num(obj.get("fom"))
        st = _json_status(obj.get("status"))
        cov = obj.get("covariance")
        if isinstance(cov, list) and len(cov) == 3 and all(isinstance(r, list) for r in cov):
            cov = [x for row in cov for x in row]
        c = [_json_num(x) for x in cov] if isinstance(cov, list) else []
        if alt is None or merit is None or st is None or len(c) != 9 or None in c:
            return None, "field"
        vel = [math.nan] * 3
        if valid:
            parsed = [_json_num(obj.get(k)) for k in ("vx", "vy", "vz")]
            if None in parsed:
                return None, "field"
            vel = parsed  # type: ignore[assignment]
        latency = _json_latency(obj.get("time_of_validity"), obj.get("time_of_transmission"))
        if latency is None:
            return None, "field"
        return self._velocity_values(valid, vel, alt, merit, [c[0], c[4], c[8]], latency, st)  # type: ignore[list-item]

    # ---- port -----------------------------------------------------------------------------

    def _open(self) -> Any:
        if self.socket_url is None:
            return super()._open()
        import serial  # a dependency of the daemon; the decoders import without it

        return serial.serial_for_url(self.socket_url, timeout=0.1)

    def startup(self, port: Any) -> bytes:
        """On a serial line with ``check_version``: ``wcv``, then the ``wrv`` reply (blocking,
        in the worker thread). Returns the bytes that followed the reply."""
        if self.socket_url is not None or not self.check_version:
            return b""
        port.write(_with_crc("wcv"))
        buf = bytearray()
        deadline = time.monotonic() + self.version_timeout_s
        while time.monotonic() < deadline:
            buf += port.read(max(1, port.in_waiting))
            m = re.search(rb"wrv,[^\r\n]*\n", buf)
            if m is None:
                continue
            fields, _ = split_packet(m.group().rstrip(b"\r\n"))
            if fields is None or len(fields) < 2:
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


# ---- encoders (the bench's emulator and the tests write what the DVL writes) ------------------


def _cov_text(cov: Sequence[float]) -> str:
    if len(cov) != 9:
        raise ValueError("covariance: 9 numbers (3x3, row-major)")
    return ";".join(f"{float(x):.6g}" for x in cov)


def _reported(v: float, valid: bool) -> float:
    """What the DVL writes in a velocity field: a value without bottom lock is meaningless, and
    a NaN is not writable, so an invalid one is written 0 (the decoder ignores it)."""
    if valid and not math.isfinite(v):
        raise ValueError("a valid velocity must be finite")
    return float(v) if math.isfinite(v) else 0.0


def encode_wrz(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    cov: Sequence[float],
    tov_us: int,
    tot_us: int,
    time_ms: float,
    status: int = 0,
) -> bytes:
    """One ``wrz`` velocity report with its CRC and LF: velocities [m/s] (to 0.1 mm/s),
    ``valid`` (bottom lock), altitude [m], figure of merit [m/s], covariance 9 numbers
    [m²/s²], time of validity / transmission [µs], ms since the last report, status."""
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    body = (
        f"wrz,{v[0]:.4f},{v[1]:.4f},{v[2]:.4f},{'y' if valid else 'n'},{altitude:.2f},"
        f"{fom:.4f},{_cov_text(cov)},{int(tov_us)},{int(tot_us)},{time_ms:.2f},{int(status)}"
    )
    return _with_crc(body)


def encode_wrx(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    time_ms: float = 0.0,
    status: int = 0,
) -> bytes:
    """One deprecated ``wrx,time,vx,vy,vz,fom,altitude,valid,status`` report with CRC and LF."""
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    body = (
        f"wrx,{time_ms:.2f},{v[0]:.4f},{v[1]:.4f},{v[2]:.4f},{fom:.4f},{altitude:.2f},"
        f"{'y' if valid else 'n'},{int(status)}"
    )
    return _with_crc(body)


def encode_wrp(
    time_stamp: float,
    x: float,
    y: float,
    z: float,
    pos_std: float,
    roll_deg: float,
    pitch_deg: float,
    yaw_deg: float,
    status: int = 0,
) -> bytes:
    """One ``wrp`` dead-reckoning report with CRC and LF: time stamp [s], NED position [m] (to
    1 mm), its standard deviation [m], roll, pitch, yaw [deg] (to 0.01°), status."""
    body = (
        f"wrp,{time_stamp:.3f},{x:.3f},{y:.3f},{z:.3f},{pos_std:.3f},"
        f"{roll_deg:.2f},{pitch_deg:.2f},{yaw_deg:.2f},{int(status)}"
    )
    return _with_crc(body)


def encode_json_velocity(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    cov: Sequence[float],
    tov_us: int,
    tot_us: int,
    time_ms: float,
    status: int = 0,
) -> bytes:
    """One JSON ``"type": "velocity"`` line as the DVL's TCP stream writes it (covariance as
    a 3×3 list, no transducers)."""
    _cov_text(cov)
    c = [float(x) for x in cov]
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    obj = {
        "time": float(time_ms),
        "vx": v[0],
        "vy": v[1],
        "vz": v[2],
        "fom": float(fom),
        "covariance": [c[0:3], c[3:6], c[6:9]],
        "altitude": float(altitude),
        "transducers": [],
        "velocity_valid": bool(valid),
        "status": int(status),
        "time_of_validity": int(tov_us),
        "time_of_transmission": int(tot_us),
        "format": "json_v3.1",
        "type": "velocity",
    }
    return json.dumps(obj, allow_nan=False).encode() + b"\n"


def encode_json_position(
    ts: float,
    x: float,
    y: float,
    z: float,
    std: float,
    roll_deg: float,
    pitch_deg: float,
    yaw_deg: float,
    status: int = 0,
) -> bytes:
    """One JSON ``"type": "position_local"`` line (dead reckoning; angles in degrees)."""
    obj = {
        "ts": float(ts),
        "x": float(x),
        "y": float(y),
        "z": float(z),
        "std": float(std),
        "roll": float(roll_deg),
        "pitch": float(pitch_deg),
        "yaw": float(yaw_deg),
        "type": "position_local",
        "status": int(status),
        "format": "json_v3.1",
    }
    return json.dumps(obj, allow_nan=False).encode() + b"\n"
