"""The one freshness rule: whether a sensor's latest output may be used for control.

Drivers report ages and counts only (``rovd.drivers.measurement``); this module alone turns them
into "stale" or "fresh", and the estimator's ``valid`` flags, the daemon's stale list and its status
all read the verdict from here. The Kalman gate plays no part: a live sensor whose fixes the gate
refuses is not stale (the gate only decides whether a fix enters the filter).

A sensor is **stale** when either holds:

* **silent**: no frame accepted for longer than ``stale_after_s`` (the sensor is off, unplugged,
  or every frame fails its checksum);
* **frozen**: its output stopped changing while its own noise or the vehicle's motion says it
  must change. A frame whose watched values are bit-identical to the previous one does not
  count as news: when they have not changed for longer than ``frozen_after_s`` (chosen per sensor
  from its noise and output resolution, ``rovd/config/sensors.py``), or while an independent
  reference moved by more than ``frozen_motion`` (the KVH against the gyro heading), the sensor
  is frozen. The first changed value ends it.

Per sensor (the watched values and why a live one always changes):

* SHARPS ``x, y, z``: 5 mm acoustic noise written to 1 mm; three coordinates repeating by chance
  has probability ~2·10⁻⁴ per fix, so three fixes in a row (0.3 s) never repeat while alive.
* Paroscientific ``pressure``: the reply carries 10⁻⁴ hPa (≈1 µm of water), far below the
  quartz sensor's noise at 8 Hz; a repeated value is a stuck unit or a repeating line.
* KVH ``heading``: 0.1° output; at rest a gyro-compass may legitimately hold one value, so the
  time bound is long (seconds) and the motion rule does the work: the heading did not change
  while the integrated LN-200 heading turned by more than ``frozen_motion`` [rad].
* LN-200 integrated ``heading``: Earth rate (≈ 7·10⁻⁵ rad/s at mid latitudes) and angle random
  walk move the summed Δθ_z by more than one 2⁻¹⁹ rad count in almost every 50 ms frame; a
  heading that does not advance for several frames is a stuck IMU behind a live converter. (A
  converter repeating its last frame is refused by the driver, ``repeat``, and goes silent.)
* DVL ``vx, vy, vz``: written to 1 mm/s with about 1 cm/s of noise, three components repeating
  is a stuck unit or a repeating line. Without bottom lock they are NaN, which is never
  "unchanged": a DVL that has lost the bottom is live (the estimator says "no bottom lock"),
  not frozen; a silent one is stale.
* USBL ``x, y``: a GGA position is written to ~1 cm (1e-5 arc minutes) with 0.1 m of noise; a
  topside that repeats its last fix while no acoustic reply comes is frozen after a few.
* AHRS ``heading, pitch, roll, rate``: three angles at 0.001° and a gyro rate at 1e-4 rad/s, with
  the gyro's noise in every frame; all four standing still is a stuck unit.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from rovd.drivers.measurement import Measurement

WATCHED: dict[str, tuple[str, ...]] = {
    "sharps": ("x", "y", "z"),
    "paro": ("pressure",),
    "kvh": ("heading",),
    "ln200": ("heading",),
    "dvl": ("vx", "vy", "vz"),
    "usbl": ("x", "y"),
    "ahrs": ("heading", "pitch", "roll", "rate"),
}
"""Values whose standing still means a frozen sensor (others, e.g. accuracy, may repeat)."""


@dataclass(frozen=True, slots=True)
class FreshnessRule:
    """One sensor's rule: ``stale_after_s`` [s] of silence; ``frozen_after_s`` [s] of unchanged
    output (None: no time bound); ``frozen_motion`` [rad | m]: unchanged output while the
    reference moved this far is frozen (None: no motion rule)."""

    stale_after_s: float
    frozen_after_s: float | None = None
    frozen_motion: float | None = None


@dataclass(frozen=True, slots=True)
class Verdict:
    """Freshness of one sensor at a time ``now``.

    stale: not usable; reason: ``""``, ``"never"`` (no frame yet), ``"silent"`` or
    ``"frozen"``; age_s: since the last accepted frame [s]; unchanged_s: how long the watched
    values have stood still [s] (0 while they change).
    """

    stale: bool
    reason: str
    age_s: float
    unchanged_s: float


class SensorFreshness:
    """The rule applied to one sensor's stream of measurements (each observed once, in order)."""

    def __init__(self, name: str, rule: FreshnessRule) -> None:
        self.name = name
        self.rule = rule
        self.last_t: float | None = None
        self._sig: tuple[float, ...] | None = None
        self._since: float = 0.0  # time of the first frame with the current values
        self._ref0: float | None = None  # reference when the values last changed
        self._moved = 0.0  # how far the reference moved since then
        self.frozen_events = 0

    def _signature(self, m: Measurement) -> tuple[float, ...]:
        keys = WATCHED.get(self.name)
        if keys is None:
            return tuple(m.values[k] for k in sorted(m.values))
        return tuple(m.values.get(k, math.nan) for k in keys)

    def observe(self, m: Measurement, reference: float | None = None) -> None:
        """Take one new measurement; ``reference`` is an independent measure of the motion that
        should change it (the gyro heading for the KVH), or None."""
        was_frozen = self._frozen()
        sig = self._signature(m)
        # A NaN reading is never "unchanged": tuples compare items by identity first, and a
        # driver's NaN may be the one object ``math.nan`` in every frame.
        if sig != self._sig or any(v != v for v in sig):
            self._sig = sig
            self._since = m.t
            self._ref0 = reference
            self._moved = 0.0
        elif reference is not None and math.isfinite(reference):
            if self._ref0 is None:
                self._ref0 = reference
            self._moved = max(self._moved, abs(reference - self._ref0))
        self.last_t = m.t if self.last_t is None else max(self.last_t, m.t)
        if self._frozen() and not was_frozen:
            self.frozen_events += 1

    def unchanged_s(self) -> float:
        """How long the watched values have been bit-identical [s], up to the last frame."""
        return 0.0 if self.last_t is None else self.last_t - self._since

    def _frozen(self) -> bool:
        r = self.rule
        if self.last_t is None:
            return False
        if r.frozen_after_s is not None and self.unchanged_s() > r.frozen_after_s:
            return True
        return r.frozen_motion is not None and self._moved > r.frozen_motion

    def verdict(self, now: float) -> Verdict:
        """Stale or fresh at monotonic time ``now`` [s]."""
        if self.last_t is None:
            return Verdict(True, "never", math.inf, 0.0)
        age = now - self.last_t
        unchanged = self.unchanged_s()
        if not age <= self.rule.stale_after_s:
            return Verdict(True, "silent", age, unchanged)
        if self._frozen():
            return Verdict(True, "frozen", age, unchanged)
        return Verdict(False, "", age, unchanged)


class Freshness:
    """Every sensor's :class:`SensorFreshness`, by name; unknown names are always stale."""

    def __init__(self, rules: Mapping[str, FreshnessRule]) -> None:
        self.sensors = {n: SensorFreshness(n, r) for n, r in rules.items()}
        # A tick asks for the same sensors several times at one ``now`` (the state, then the
        # stale list): verdicts are kept for the latest ``now`` until a measurement comes.
        self._memo_now: float | None = None
        self._memo: dict[str, Verdict] = {}

    def observe(self, m: Measurement, reference: float | None = None) -> None:
        s = self.sensors.get(m.sensor)
        if s is not None:
            self._memo.clear()
            s.observe(m, reference)

    def verdict(self, name: str, now: float) -> Verdict:
        if now != self._memo_now:
            self._memo.clear()
            self._memo_now = now
        v = self._memo.get(name)
        if v is None:
            s = self.sensors.get(name)
            v = Verdict(True, "never", math.inf, 0.0) if s is None else s.verdict(now)
            self._memo[name] = v
        return v

    def is_stale(self, name: str, now: float) -> bool:
        return self.verdict(name, now).stale

    def stale(self, names: Iterable[str], now: float) -> list[str]:
        """The sensors among ``names`` that are stale at ``now``, in that order."""
        return [n for n in names if self.is_stale(n, now)]
