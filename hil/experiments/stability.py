"""The bench's own instability detector for one tracked DOF, on the truth the daemon cannot see.

The daemon's envelope failsafe (``daemon.envelope``) already faults on its *estimated* error; this
watch is the experimenter's second opinion on the *true* error, so a run whose estimate drifted
away from the vehicle is not mistaken for a stable one. It reports a reason on the first of:

1. a non-finite true state or reference;
2. the true position or velocity error beyond a hard bound (by default the daemon's envelope);
3. a growing oscillation: the peak |error| of ``windows`` consecutive windows of ``window_s``
   each larger than ``growth`` times the one before, the last above ``floor``. A stable
   closed loop on a periodic reference settles to a periodic error whose window peaks stop
   growing; an unstable one (the paper's EL at gain sets C and D, §V-D) grows geometrically.

The paper reports such runs as missing bars (Fig. 20); the experiment stops them at zero current
and reports them unstable, never averaged in.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field


@dataclass
class StabilityWatch:
    """Feed ``update(t, ex, ev)`` every tracked tick; a returned string is the reason to stop.

    Args:
        max_x: bound on |x_d - x_p| [m | rad].
        max_v: bound on |v_d - v_p| [m/s | rad/s].
        window_s: length of one growth window [s] (one reference period is a natural choice).
        growth: factor by which each window's peak must exceed the previous one's.
        windows: how many consecutive growing windows make a divergence.
        floor: the last window's peak must exceed this [m | rad]: noise-level errors that happen
            to grow are not a divergence.
    """

    max_x: float
    max_v: float
    window_s: float
    growth: float = 1.5
    windows: int = 3
    floor: float = 0.05
    _start: float | None = field(default=None, init=False)
    _peak: float = field(default=0.0, init=False)
    _peaks: list[float] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.growth > 1 and self.windows >= 1):
            raise ValueError("window_s > 0, growth > 1 and windows >= 1 are required")

    def update(self, t: float, ex: float, ev: float) -> str | None:
        """Take one sample of the true errors at time ``t`` [s]; the reason to stop, or None."""
        if not (math.isfinite(t) and math.isfinite(ex) and math.isfinite(ev)):
            return "non-finite true state or reference"
        if abs(ex) > self.max_x:
            return f"diverged: true position error {abs(ex):.4g} > {self.max_x:g}"
        if abs(ev) > self.max_v:
            return f"diverged: true velocity error {abs(ev):.4g} > {self.max_v:g}"
        if self._start is None:
            self._start = t
        if t - self._start >= self.window_s:
            self._peaks.append(self._peak)
            self._start, self._peak = t, 0.0
            if self._growing():
                p = self._peaks[-self.windows - 1 :]
                return "oscillation growing: window peaks " + ", ".join(f"{v:.3g}" for v in p)
        self._peak = max(self._peak, abs(ex))
        return None

    def _growing(self) -> bool:
        p = self._peaks
        if len(p) < self.windows + 1 or p[-1] <= self.floor:
            return False
        last = p[-self.windows - 1 :]
        return all(b > self.growth * a for a, b in itertools.pairwise(last))
