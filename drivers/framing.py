"""Byte-level framing shared by the serial protocols (HARDWARE_PROTOCOLS.md §8).

* :class:`LineFramer`: hunt a start byte, cut at CR/LF, cap the length (NMEA, Paroscientific,
  KVH ``%``);
* :func:`split_nmea` / :func:`nmea_checksum`: the NMEA 0183 XOR checksum and fields;
* :class:`RateGate`: the plausibility check of protocols without a checksum;
* :func:`decimal`: a strict ASCII number field (no ``inf``/``nan`` text, no ``1_000``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Generic, TypeVar

from .measurement import SensorHealth

T = TypeVar("T")


class LineFramer:
    """Cut an ASCII byte stream into frames that begin with a start byte and end at CR or LF.

    Bytes before a start byte are skipped; a start byte inside a frame cuts the partial frame
    off (counted ``framing``); a frame longer than ``max_len`` is dropped (counted
    ``overflow``) and the framer hunts for the next start byte. Each frame carries the arrival
    time of the chunk in which its start byte arrived.

    ``opaque`` maps start bytes whose frame only a line end closes (start bytes inside it are
    data, as a JSON object's braces) to their own length cap.
    """

    def __init__(
        self,
        starts: bytes,
        max_len: int,
        health: SensorHealth,
        opaque: Mapping[int, int] | None = None,
    ) -> None:
        opaque = opaque or {}
        esc = re.escape(starts.decode("latin-1"))
        self._hunt = re.compile(f"[{esc}]".encode("latin-1"))
        stop = re.compile(f"[{esc}\r\n]".encode("latin-1"))
        line_end = re.compile(rb"[\r\n]")
        self._stops = {c: line_end if c in opaque else stop for c in starts}
        self._caps = {c: opaque.get(c, max_len) for c in starts}
        self._health = health
        self._buf = bytearray()
        self._t = 0.0
        self._start: int | None = None  # the start byte of the frame in progress
        self.skipped = 0

    def reset(self) -> None:
        self._buf.clear()
        self._start = None

    def _skip(self, segment: bytes) -> None:
        self.skipped += len(segment) - segment.count(b"\r") - segment.count(b"\n")

    def push(self, data: bytes, t: float) -> list[tuple[bytes, float]]:
        frames: list[tuple[bytes, float]] = []
        i, n = 0, len(data)
        while i < n:
            if self._start is None:
                m = self._hunt.search(data, i)
                if m is None:
                    self._skip(data[i:])
                    break
                self._skip(data[i : m.start()])
                self._start = data[m.start()]
                self._buf = bytearray(data[m.start() : m.start() + 1])
                self._t = t
                i = m.start() + 1
                continue
            m = self._stops[self._start].search(data, i)
            end = n if m is None else m.start()
            if len(self._buf) + (end - i) > self._caps[self._start]:
                self._health.reject("overflow")
                self.reset()
                i = end if m is not None else n
                continue
            self._buf += data[i:end]
            if m is None:
                break
            if data[end] in (13, 10):
                frames.append((bytes(self._buf), self._t))
                self._start = None
                i = end + 1
            else:  # a new start byte: the frame in progress was cut short
                self._health.reject("framing")
                self._start = None
                i = end
        return frames


class RateGate(Generic[T]):
    """Refuse a value that moved faster than the vehicle can since the last accepted one.

    The integrity check of protocols without a checksum (Paroscientific, KVH ``%``;
    HARDWARE_PROTOCOLS.md §8): a line cut short and then terminated still parses, but as a wild
    value (``*000150123.45`` → ``*00015012``). A value is plausible when
    ``|Δ| ≤ max_rate · max(dt, min_period) + allowance``; ``wrap`` (e.g. 2π) compares angles the
    short way round.

    * Seeding: after start-up or a reset there is nothing to compare with, so values are held
      until ``seed_count`` in a row agree, then all of them are released (late, with their own
      time stamps: nothing is lost). Held values that a disagreeing one replaces are refused
      ``unconfirmed``. A ``trusted`` value (it passed a checksum) seeds the gate at once and
      releases a held value that agrees with it.
    * Seeded: an implausible value is refused ``rate``. When ``max_rejects`` refused values in a
      row agree with each other the gate re-seeds on them (a real jump during a silence, or a
      wrong seed, cannot lock the sensor out), while a cut line between good ones never does.
    """

    def __init__(
        self,
        max_rate: float,
        allowance: float,
        min_period: float,
        *,
        max_rejects: int = 3,
        seed_count: int = 2,
        wrap: float | None = None,
    ) -> None:
        self.max_rate = float(max_rate)
        self.allowance = float(allowance)
        self.min_period = float(min_period)
        self.max_rejects = int(max_rejects)
        self.seed_count = max(1, int(seed_count))
        self.wrap = wrap
        self.reset()

    def reset(self) -> list[str]:
        """Forget everything; returns the refusals of values still held (``unconfirmed``)."""
        held = getattr(self, "_held", [])
        self._t: float | None = None
        self._value = 0.0
        self._held: list[tuple[float, float, T]] = []  # seeding: agreeing values, in order
        self._cand: tuple[float, float] | None = None  # seeded: last refused (t, value)
        self._run = 0  # seeded: refused values in a row that agree with each other
        return ["unconfirmed"] * len(held)

    @property
    def seeded(self) -> bool:
        """A value has been accepted since the last reset."""
        return self._t is not None

    def near(self, t0: float, v0: float, t: float, value: float) -> bool:
        """``value`` at ``t`` is reachable from ``v0`` at ``t0``."""
        d = value - v0
        if self.wrap is not None:
            d = (d + self.wrap / 2) % self.wrap - self.wrap / 2
        return abs(d) <= self.max_rate * max(abs(t - t0), self.min_period) + self.allowance

    def _seed(self, t: float, value: float) -> None:
        self._t, self._value, self._cand, self._run = t, value, None, 0

    def admit(
        self, t: float, value: float, item: T, *, trusted: bool = False
    ) -> tuple[list[T], list[str]]:
        """Offer ``item`` (carrying ``value`` at ``t``): (items released, refusal reasons)."""
        if self._t is None:
            held, refused = self._held, []
            agree = [h for h in held if self.near(h[0], h[1], t, value)]
            if trusted or (held and len(agree) == len(held)):
                refused = ["unconfirmed"] * (len(held) - len(agree))
                self._held = [*agree, (t, value, item)]
            else:
                refused = ["unconfirmed"] * len(held)
                self._held = [(t, value, item)]
            if trusted or len(self._held) >= self.seed_count:
                out = [h[2] for h in self._held]
                self._held = []
                self._seed(t, value)
                return out, refused
            return [], refused
        if trusted or self.near(self._t, self._value, t, value):
            self._seed(t, value)
            return [item], []
        c = self._cand
        self._run = self._run + 1 if c is not None and self.near(*c, t, value) else 1
        self._cand = (t, value)
        if self._run >= self.max_rejects:
            self._seed(t, value)
            return [item], []
        return [], ["rate"]


def nmea_checksum(body: bytes) -> int:
    """XOR of the bytes between ``$`` and ``*`` (NMEA 0183)."""
    c = 0
    for b in body:
        c ^= b
    return c


def split_nmea(frame: bytes, *, require_checksum: bool = True) -> tuple[list[str] | None, str]:
    """Check an NMEA frame ``$BODY*hh`` (CR/LF already removed); return (fields, reason).

    ``fields`` is the comma-split body (``fields[0]`` is the address, e.g. ``HCHDT``) or None,
    with ``reason`` ``checksum`` or ``framing``. Only printable ASCII is accepted in the body.
    """
    if len(frame) < 2 or frame[0] != 0x24:  # '$'
        return None, "framing"
    star = frame.rfind(b"*")
    if star == -1:
        if require_checksum:
            return None, "checksum"
        body = frame[1:]
    else:
        body, tail = frame[1:star], frame[star + 1 :]
        if len(tail) != 2 or not all(c in b"0123456789ABCDEFabcdef" for c in tail):
            return None, "checksum"
        if int(tail, 16) != nmea_checksum(body):
            return None, "checksum"
    if not body or any(c < 0x20 or c > 0x7E or c == 0x2A for c in body):
        return None, "framing"
    return body.decode("ascii").split(","), ""


_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)")
_SCIENTIFIC = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,3})?")


def decimal(s: str, *, exponent: bool = False, max_len: int = 32) -> float | None:
    """The finite number written in field ``s``, or None.

    ``float`` alone would also take ``"inf"``, ``"nan"``, ``" 1"``, ``"1_000"`` and a
    4000-digit string; a field is a plain decimal (with ``exponent``: optionally ``e±ddd``, as
    the Water Linked DVL writes its covariance) of at most ``max_len`` characters, and its value
    must be finite (``1e999`` is not).
    """
    if len(s) > max_len or not (_SCIENTIFIC if exponent else _DECIMAL).fullmatch(s):
        return None
    v = float(s)
    return v if math.isfinite(v) else None
