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
from dataclasses import dataclass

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


def return_target(x: float, lo: float, hi: float, margin: float) -> float:
    """Where a return from ``x`` ends: the nearest point ``margin`` inside ``[lo, hi]`` (its
    middle when the range is narrower than two margins)."""
    if hi - lo <= 2 * margin:
        return 0.5 * (lo + hi)
    return min(max(x, lo + margin), hi - margin)


@dataclass(frozen=True)
class OpenLoopAscent:
    """Heave flown without its state: eq. (3) open loop along a velocity profile.

    From the last heave velocity known, ``w0`` [m/s, positive down], the profile changes at
    ``a`` [m/s²] to ``-rate`` (rising), holds it, and comes back to rest at ``a`` so that, on
    the model, the vehicle stops at the safe depth at ``t_end``; after that the force is ``b``
    (the buoyancy cancelled, the vehicle left at rest). The force is the NL feedforward of
    eq. (13) on that profile, ``m dw/dt + d_q w |w| + d_l w + b``: the model's force for that
    motion, so a vehicle sinking when its depth sensor failed is braked first (the steady
    ascent's force alone stops 0.1 m/s of sinking only after 0.25 m), and one rising is not
    left coasting (quadratic drag alone takes minutes to stop it). Open loop: an error δb in
    the model's buoyancy moves the terminal speed by about δb / (2 d_q rate).
    """

    t0: float
    w0: float
    rate: float
    a: float
    psi: tuple[float, ...]
    t_stop: float  # the rise at -rate ends here; the deceleration to rest follows

    @classmethod
    def plan(
        cls,
        t0: float,
        depth: float,
        w0: float,
        safe_depth: float,
        rate: float,
        a: float,
        psi: Sequence[float],
    ) -> OpenLoopAscent:
        """The ascent from ``depth`` [m] moving at ``w0`` [m/s] to ``safe_depth`` at ``rate``
        [m/s], changing speed at ``a`` [m/s²]."""
        w0 = w0 if math.isfinite(w0) else 0.0
        rate = abs(rate)
        t_brake = abs(w0 + rate) / a
        d_brake = 0.5 * (w0 - rate) * t_brake  # [m, positive down] travelled meanwhile
        d_stop = rate * rate / (2 * a)  # risen while coming back to rest
        left = (depth + d_brake - d_stop - safe_depth) if math.isfinite(depth) else 0.0
        return cls(
            t0, w0, rate, a, tuple(float(p) for p in psi), t0 + t_brake + max(left, 0.0) / rate
        )

    @property
    def t_end(self) -> float:
        """When the vehicle is at rest again (on the model) and the force becomes ``b``."""
        return self.t_stop + self.rate / self.a

    def velocity(self, t: float) -> tuple[float, float]:
        """The profile's heave velocity [m/s] and its rate [m/s²] at ``t``."""
        if t >= self.t_end:
            return 0.0, 0.0
        if t >= self.t_stop:
            return -self.rate + self.a * (t - self.t_stop), self.a
        target = -self.rate
        step = math.copysign(self.a, target - self.w0)
        w = self.w0 + step * max(0.0, t - self.t0)
        if (target - w) * step <= 0.0:
            return target, 0.0
        return w, step

    def force(self, t: float) -> float:
        """The open-loop heave force [N] at ``t``."""
        m, d_q, d_l, b = self.psi
        w, dw = self.velocity(t)
        return m * dw + d_q * w * abs(w) + d_l * w + b
