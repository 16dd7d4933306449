"""Gyro-drift reset of the integrated LN-200 heading (paper §IV-A).

"The gyro exhibited a systematic drift and the drift was compensated for by resetting the gyro
position to the heading of the baseline at regular intervals." Resetting by assignment would hand
the controller a heading step (a kick through kp); this module re-references without one:

1. The corrected heading is ``ψ = ψ_gyro + o(t)`` with an offset ``o``.
2. Reference samples ``(t, ψ_ref, ψ_gyro)`` are kept for the last ``window_s``; ψ_ref is the KVH
   heading or the fixed baseline heading. The window holds the *difference* ``ψ_ref − ψ_gyro``,
   not ψ_ref alone, so the vehicle may turn during the window: the circular mean of the
   differences (``atan2`` of the mean sine and cosine) is the offset the reference implies,
   with the compass noise averaged down by √N.
3. Every ``interval_s`` the new target offset ``o*`` is that mean, and ``o`` slews linearly from
   its current value to ``o*`` (the short way round) over ``blend_s``. The controller sees at most
   ``|o* − o| / blend_s`` of extra heading rate instead of a step.
4. The first reset (alignment) is immediate: before it the heading is not valid.

Bound between resets, for a drift rate d: the target is the average over a window that ended at
the reset, so it is at most ``d·window_s`` old; by the next reset, plus the blend, the error grows
at most ``d·(interval_s + blend_s + window_s)`` plus the averaged reference noise.
"""

from __future__ import annotations

import math
from collections import deque

from rovd.frames import wrap_angle as wrap


class GyroDriftReset:
    """Offset that re-references a drifting gyro heading to a reference heading, step-free.

    Args:
        interval_s: time between resets [s].
        window_s: averaging window of reference − gyro differences before a reset [s].
        blend_s: time over which the offset slews to its new value [s].
        min_samples: reference samples needed in the window for a reset (else it waits).
    """

    def __init__(
        self,
        interval_s: float = 60.0,
        window_s: float = 10.0,
        blend_s: float = 10.0,
        min_samples: int = 20,
    ) -> None:
        self.interval_s = float(interval_s)
        self.window_s = float(window_s)
        self.blend_s = float(blend_s)
        self.min_samples = int(min_samples)
        self._samples: deque[tuple[float, float, float]] = deque()  # (t, sin d, cos d)
        self._sum_s = 0.0
        self._sum_c = 0.0
        self.aligned = False
        self.resets = 0
        self._from = 0.0  # offset at the start of the current blend [rad]
        self._to = 0.0  # target offset [rad]
        self._t_reset = -math.inf  # time of the last reset [s]

    def add_reference(self, t: float, reference: float, gyro: float) -> None:
        """One reference heading [rad] and the gyro heading at the same time ``t`` [s]."""
        d = reference - gyro
        s, c = math.sin(d), math.cos(d)
        if not (math.isfinite(s) and math.isfinite(c)):
            return
        self._samples.append((t, s, c))
        self._sum_s += s
        self._sum_c += c
        self._trim(t)
        if not self.aligned:
            if len(self._samples) >= self.min_samples:
                self._from = self._to = self._mean()
                self._t_reset = t
                self.aligned = True
                self.resets += 1
        elif t - self._t_reset >= self.interval_s and len(self._samples) >= self.min_samples:
            current = self.offset(t)
            self._from = current
            self._to = current + wrap(self._mean() - current)
            self._t_reset = t
            self.resets += 1

    def _trim(self, t: float) -> None:
        while self._samples and self._samples[0][0] < t - self.window_s:
            _, s, c = self._samples.popleft()
            self._sum_s -= s
            self._sum_c -= c
        if not self._samples:
            self._sum_s = self._sum_c = 0.0

    def _mean(self) -> float:
        return math.atan2(self._sum_s, self._sum_c)

    def offset(self, t: float) -> float:
        """The offset [rad] to add to the gyro heading at time ``t`` [s] (0 before alignment)."""
        if not self.aligned:
            return 0.0
        f = (t - self._t_reset) / self.blend_s
        if f >= 1.0:
            return self._to
        if f <= 0.0:
            return self._from
        return self._from + (self._to - self._from) * f

    def correct(self, t: float, gyro: float) -> float:
        """Corrected heading [rad] = gyro heading + offset(t)."""
        return gyro + self.offset(t)
