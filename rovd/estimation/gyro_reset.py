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
4. The first reset (alignment) is immediate and absolute: before it the heading is not valid.
   So is the first after ``realign()`` (the gyro's integral has a hole: frames lost, or a
   frozen spell).

Suspect compass (with ``drift_rate_max``, the KVH as reference): between two resets the
difference ``ψ_ref − ψ_gyro`` can change only by what the gyro's drift accumulates, so the
mean difference over ``n`` samples may differ from the last accepted target by at most

    B(t, n) = d_max · (t − t_acc + window_s) + g σ √(1/n + 1/n_acc),

d_max the drift rate bound, t_acc the time of the last accepted reset (or the alignment), the
window added because both means spread over one (their samples are at most that much further
apart), σ the reference's noise and n_acc the samples behind the accepted target. Beyond it the
compass is **suspect**: every KVH sample checks the mean of the newest ``min_samples`` (a large
offset shows within a second) and of the whole window (a small one, within ``window_s``). While
suspect a reset is **refused**, not clipped: a difference the drift cannot explain is, by the
model, not drift, so no part of it is known to be drift; a clipped correction would re-point the
vehicle towards a reference just shown to be wrong by up to B at every reset, while refusing
leaves the gyro's own error, which grows at most at d_max. The bound grows with the time since
the last accepted reset, so a difference the drift could by then have accumulated is accepted
again (consistent again), as the reachable set of the position gate grows (``velocity.py``).

Bound between resets, for a drift rate d: the target is the average over a window that ended at
the reset, so it is at most ``d·window_s`` old; by the next reset, plus the blend, the error grows
at most ``d·(interval_s + blend_s + window_s)`` plus the averaged reference noise.
"""

from __future__ import annotations

import math
from collections import deque
from itertools import islice

from rovd.frames import wrap_angle as wrap


class GyroDriftReset:
    """Offset that re-references a drifting gyro heading to a reference heading, step-free.

    Args:
        interval_s: time between resets [s].
        window_s: averaging window of reference − gyro differences before a reset [s].
        blend_s: time over which the offset slews to its new value [s].
        min_samples: reference samples needed in the window for a reset (else it waits); also
            the short mean of the suspect check.
        drift_rate_max: d_max, the largest drift rate of the gyro [rad/s]; None: any
            difference is accepted (a fixed baseline, which no sensor measures).
        ref_sigma: σ of one reference heading [rad].
        gate_sigma: g, the noise allowance of the check [standard deviations].
    """

    def __init__(
        self,
        interval_s: float = 60.0,
        window_s: float = 10.0,
        blend_s: float = 10.0,
        min_samples: int = 20,
        drift_rate_max: float | None = None,
        ref_sigma: float = 0.0,
        gate_sigma: float = 5.0,
    ) -> None:
        self.interval_s = float(interval_s)
        self.window_s = float(window_s)
        self.blend_s = float(blend_s)
        self.min_samples = int(min_samples)
        self.drift_rate_max = None if drift_rate_max is None else float(drift_rate_max)
        self.ref_sigma = float(ref_sigma)
        self.gate_sigma = float(gate_sigma)
        self._samples: deque[tuple[float, float, float]] = deque()  # (t, sin d, cos d)
        self._sum_s = 0.0
        self._sum_c = 0.0
        self.aligned = False
        self.resets = 0
        self.refused = 0  # resets refused while the reference was suspect
        self.last_correction = 0.0  # the last accepted reset's change of the offset [rad]
        self.suspect = False
        self.suspect_reason = ""
        self.disagreement = 0.0  # the last check's mean difference from the target [rad]
        self._from = 0.0  # offset at the start of the current blend [rad]
        self._to = 0.0  # target offset [rad]
        self._t_reset = -math.inf  # time of the last reset, accepted or refused [s]
        self._t_blend = -math.inf  # start of the current blend [s]
        self._t_acc = -math.inf  # time of the last accepted reset (or alignment) [s]
        self._n_acc = 1  # samples behind the accepted target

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
        n = len(self._samples)
        if not self.aligned:
            if n >= self.min_samples:
                self._from = self._to = self._mean()
                self._t_reset = self._t_blend = self._t_acc = t
                self._n_acc = n
                self.aligned = True
                self.resets += 1
            return
        if self.drift_rate_max is not None and n >= self.min_samples:
            self._check(t, n)
        if t - self._t_reset >= self.interval_s and n >= self.min_samples:
            self._t_reset = t
            if self.suspect:
                self.refused += 1
                return
            current = self.offset(t)
            self.last_correction = wrap(self._mean() - current)
            self._from = current
            self._to = current + self.last_correction
            self._t_blend = self._t_acc = t
            self._n_acc = n
            self.resets += 1

    def realign(self) -> None:
        """Forget the references and align again, absolutely, as at the start: the gyro heading
        lost its continuity (a gap in its integral), so no drift bound holds across it."""
        self._samples.clear()
        self._sum_s = self._sum_c = 0.0
        self.aligned = False
        self.suspect = False
        self.suspect_reason = ""
        self.disagreement = 0.0

    def _check(self, t: float, n: int) -> None:
        """The suspect rule of the module text on the short and the whole window's mean."""
        m = self.min_samples
        ss = cs = 0.0
        for _, sk, ck in islice(reversed(self._samples), m):  # the newest m samples
            ss += sk
            cs += ck
        short = wrap(math.atan2(ss, cs) - self._to)
        whole = wrap(self._mean() - self._to)
        b_short, b_whole = self.bound(t, m), self.bound(t, n)
        worst, b = (
            (short, b_short) if abs(short) - b_short > abs(whole) - b_whole else (whole, b_whole)
        )
        self.disagreement = worst
        bad = abs(short) > b_short or abs(whole) > b_whole
        if bad and not self.suspect:
            self.suspect_reason = (
                f"compass - gyro {math.degrees(worst):+.2f} deg from the heading, beyond the "
                f"{math.degrees(b):.2f} deg the gyro drift allows "
                f"{t - self._t_acc:.0f} s after the last accepted reset"
            )
        self.suspect = bad
        if not bad:
            self.suspect_reason = ""

    def bound(self, t: float, n: int) -> float:
        """B(t, n) of the module text [rad] (inf without a drift bound or before alignment)."""
        if self.drift_rate_max is None or not self.aligned:
            return math.inf
        noise = self.gate_sigma * self.ref_sigma * math.sqrt(1.0 / n + 1.0 / self._n_acc)
        return self.drift_rate_max * (t - self._t_acc + self.window_s) + noise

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
        f = (t - self._t_blend) / self.blend_s
        if f >= 1.0:
            return self._to
        if f <= 0.0:
            return self._from
        return self._from + (self._to - self._from) * f

    def correct(self, t: float, gyro: float) -> float:
        """Corrected heading [rad] = gyro heading + offset(t)."""
        return gyro + self.offset(t)
