"""The measurement types every sensor driver produces (DESIGN.md, hardware seam).

A driver turns bytes into :class:`Measurement` objects stamped with the monotonic time at which
the first byte of the frame arrived, and keeps a :class:`SensorHealth` record. Drivers never
decide whether a sensor is usable for control; they only report ages and counts (the one
freshness rule is ``rovd/estimation/freshness.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Measurement:
    """One accepted frame, in SI units and radians.

    t: ``time.monotonic()`` at the arrival of the frame's first byte [s].
    sensor: the driver's name (``rovd.drivers.SENSORS``).
    values: sharps ``x, y, z`` [m] (world, z = depth positive down); paro ``depth`` [m] and
        ``pressure`` [Pa]; kvh ``heading`` [rad] and, from attitude frames, ``pitch``, ``roll``
        [rad]; ln200 ``heading`` [rad] (integrated, continuous, not wrapped) and ``rate`` [rad/s];
        dvl, usbl, ahrs: see their modules (``rovd.drivers.dvl`` documents the NaNs it reports).
    """

    t: float
    sensor: str
    values: dict[str, float]


@dataclass
class SensorHealth:
    """Counters of one driver: frames accepted, rejected by reason, reconnects, last good time.

    Reasons used by the drivers: ``checksum`` (bad NMEA XOR or CRC), ``framing`` (no valid frame
    between start tokens, bad pattern or field count), ``range`` (a value outside the physical
    range), ``overflow`` (a frame longer than the buffer cap), ``status`` (the device flags the
    frame invalid), ``address`` (reply from another unit), ``field`` (an empty or unparsable
    field), ``rate`` (a checksum-less value that moved faster than the vehicle can),
    ``unconfirmed`` (a checksum-less value held at start-up, dropped because the next one
    disagreed with it; a value a second one confirms is released, late, not dropped),
    ``gap`` (LN-200 only: converter frames missing according to the sequence number),
    ``repeat`` (LN-200 only: the previous frame's sequence number again).
    """

    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    reconnects: int = 0
    last_good_t: float | None = None

    def reject(self, reason: str, n: int = 1) -> None:
        """Count ``n`` rejected frames (or dropped frames) under ``reason``."""
        self.rejected[reason] = self.rejected.get(reason, 0) + n

    def accept(self, t: float) -> None:
        """Count one accepted frame stamped ``t`` [s]."""
        self.accepted += 1
        if self.last_good_t is None or t > self.last_good_t:
            self.last_good_t = t

    def age(self, now: float) -> float:
        """Seconds since the last accepted frame at monotonic time ``now``; ``inf`` if never."""
        if self.last_good_t is None:
            return math.inf
        return now - self.last_good_t

    @property
    def rejected_total(self) -> int:
        """All rejected frames, every reason."""
        return sum(self.rejected.values())
