"""Throttle to pulse width: the one place the ESC's pulse shape is computed.

An RC-style ESC (the Blue Robotics T200's Basic ESC, HARDWARE_PROTOCOLS.md §9.4, §5.3) reads a
pulse every period: 1500 µs stops it, 1100 µs and 1900 µs are full reverse and full forward.
A throttle u ∈ [−1, 1] maps linearly, ``pulse = neutral + u · range``; what thrust a throttle
gives (dead band, the quadratic shape, the supply voltage) is the thrust curve's business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol


class PulseParams(Protocol):
    """The pulse shape as configured (rovd's PwmConfig fits): ns and µs as named."""

    period_ns: int
    neutral_us: float
    range_us: float


@dataclass(frozen=True)
class PulseShape:
    """Period, neutral and full-throttle offset of the pulse, all in integer nanoseconds (the
    unit of sysfs PWM's ``period`` and ``duty_cycle``).

    Raises:
        ValueError: a pulse of the range would not fit in the period, or is not positive.
    """

    period_ns: int
    neutral_ns: int
    range_ns: int

    def __post_init__(self) -> None:
        lo, hi = self.neutral_ns - self.range_ns, self.neutral_ns + self.range_ns
        if self.range_ns <= 0 or lo <= 0 or hi > self.period_ns:
            raise ValueError(
                f"pulses {lo}..{hi} ns must be positive and fit in the period {self.period_ns} ns"
            )

    @classmethod
    def of(cls, p: PulseParams) -> PulseShape:
        """The shape of a configuration (µs to ns, rounded to the nanosecond)."""
        return cls(int(p.period_ns), round(p.neutral_us * 1000.0), round(p.range_us * 1000.0))

    def pulse_ns(self, throttle: float) -> int:
        """The pulse [ns] for ``throttle``, clipped to [−1, 1] (full reverse .. full forward).

        Raises:
            ValueError: ``throttle`` is NaN or infinite: no pulse exists for it.
        """
        if not math.isfinite(throttle):
            raise ValueError(f"non-finite throttle {throttle!r}: no pulse for it")
        u = max(-1.0, min(1.0, throttle))
        return round(self.neutral_ns + u * self.range_ns)

    def throttle(self, pulse_ns: int) -> float:
        """The throttle a pulse of ``pulse_ns`` stands for (unclipped)."""
        return (pulse_ns - self.neutral_ns) / self.range_ns
