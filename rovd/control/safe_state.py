"""The safe states of the soft faults: the forces and targets the supervisor flies.

A hard fault (thrust itself in doubt) ends at zero current and needs none of this. A soft fault
leaves the thrusters sound, so the vehicle is flown to where it is better off
(``daemon.failsafe``, ``docs/RELIABILITY.md``): a DOF that has lost its sensor cannot be held,
but heave can still be flown open loop by the model of eq. (3), and a DOF outside the envelope
can be brought back. Pure numbers: no clocks, no state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

# The names a DOF's safe action has in status, telemetry and the log.
HOLD = "hold"
RETURN = "return"
ASCEND = "ascend"
ASCEND_OPEN = "ascend (open loop)"
NEUTRAL = "neutral (open loop)"

# The failsafe class of a DOF that has lost its state, by DOF index (x1, x2, x3, x4).
LOST_CLASS = ("position_lost", "position_lost", "depth_lost", "heading_lost")


def steady_force(psi: Sequence[float], w: float) -> float:
    """The force [N] that holds heave velocity ``w`` [m/s, positive down] steady: eq. (3) with
    ``m dw/dt = 0``, i.e. ``d_q w |w| + d_l w + b``. ``w = 0``: ``b``, the force that cancels the
    net buoyancy (negative, upward, for a heavy vehicle)."""
    _, d_q, d_l, b = (float(p) for p in psi)
    return d_q * w * abs(w) + d_l * w + b


def ascent_force(psi: Sequence[float], rate: float) -> float:
    """The open-loop force [N] of a steady ascent at ``rate`` [m/s] (> 0, upward)."""
    return steady_force(psi, -abs(rate))


def ascent_time(depth: float, safe_depth: float, rate: float) -> float:
    """How long [s] an open-loop ascent from ``depth`` to ``safe_depth`` at ``rate`` [m/s]
    lasts: the rise at that rate, and a quarter more for the model's error and the start-up
    (the vehicle takes about 2 m/d_l to reach its steady speed). Not finite depth: 0."""
    if not math.isfinite(depth) or depth <= safe_depth:
        return 0.0
    return 1.25 * (depth - safe_depth) / abs(rate)


def return_target(x: float, lo: float, hi: float, margin: float) -> float:
    """Where a return from ``x`` ends: the nearest point ``margin`` inside ``[lo, hi]`` (its
    middle when the range is narrower than two margins)."""
    if hi - lo <= 2 * margin:
        return 0.5 * (lo + hi)
    return min(max(x, lo + margin), hi - margin)
