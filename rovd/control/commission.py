"""Commissioning: each thruster pulsed in turn with the vehicle held, its effect measured.

With every DOF holding station, thruster j gets ``current_a`` on top of what station keeping
commands, for ``pulse_s``, after ``settle_s`` of holding. Over the pulse and ``tail_s`` after
it, eq. (3) integrated (``rovd.control.thrust_check.Impulses``) gives the generalized impulse
the vehicle received, y; the impulse the other thrusters were commanded is taken off, leaving
what thruster j did, ``measured = y − Σ_{i≠j} B[:, i] F_i``, beside what its configuration
matrix column says it should have done, ``expected = B[:, j] F_j`` (its whole commanded impulse
in the window: the pulse and its share of station keeping). The fit of the one-fault model
gives ĝ_j, the fraction of the expected the motion shows, with its standard error:

- ``ok``: ``min_gain ≤ ĝ ≤ max_gain``;
- ``reversed``: ĝ < 0 (the thruster pushes the wrong way);
- ``weak`` / ``strong``: 0 ≤ ĝ < min_gain (little or no thrust) / ĝ > max_gain;
- ``unclear``: the standard error is above ``MAX_SE`` (too little motion against the
  velocity noise), or the state went invalid in the window.

The test passes when it ran to the end and no thruster is ``reversed``, ``weak`` or
``strong``; ``unclear`` ones are listed, not failed (``report()["all_ok"]`` is the stricter
"every thruster ok").

Pure: the daemon calls :meth:`Commissioning.extra` for the currents to add each tick and
:meth:`Commissioning.update` with the state and the thrust sent; no clock, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from rovd import DOFS
from rovd.config.daemon import CommissionConfig
from rovd.control.thrust_check import Impulses, Sample, parallel_group

FAILED = ("reversed", "weak", "strong")
MAX_SE = 0.35  # largest standard error of ĝ that still gives a verdict


@dataclass(frozen=True, slots=True)
class PulseResult:
    """One thruster's test: expected and measured generalized impulse per DOF [N s | N m s],
    ĝ and its standard error (None when unmeasured), the verdict and why."""

    thruster: str
    current_a: float
    expected: list[float]
    measured: list[float]
    gain: float | None
    se: float | None
    verdict: str
    note: str = ""


class Commissioning:
    """The pulse schedule and its judgement (module docstring).

    Args:
        b: the 4 × n configuration matrix; names: thrusters in its column order.
        model: per DOF ``(m, d_q, d_l, b)`` of eq. (3).
        i_limit: each thruster's current limit [A] (a pulse is clipped with the rest).
        cfg: ``daemon.commission``; t0: when it starts [s].
    """

    def __init__(
        self,
        b: Sequence[Sequence[float]],
        names: Sequence[str],
        model: Sequence[Sequence[float]],
        i_limit: Sequence[float],
        cfg: CommissionConfig,
        t0: float,
    ):
        self.b = [list(map(float, r)) for r in b]
        self.names = list(names)
        self.n = len(self.names)
        self.cfg = cfg
        self.t0 = t0
        pulse = cfg.current_a if cfg.command is None else cfg.command
        self.current = [min(pulse, float(lim)) for lim in i_limit]
        self.impulses = Impulses(self.b, model, 0.0)
        self.period = cfg.settle_s + cfg.pulse_s + cfg.tail_s
        self.results: list[PulseResult] = []
        self.state = "running"  # running | done | aborted
        self.why = ""
        self._start: Sample | None = None  # the open window's first sample
        self._open = -1  # the thruster whose window is open
        self._last: Sample | None = None
        self._broken = ""  # why the current window cannot be judged
        self._stop_after = ""  # the vehicle is no longer held: stop after this pulse

    def _phase(self, t: float) -> tuple[int, float]:
        """(thruster under test, time since its slot began [s])."""
        k = int((t - self.t0) // self.period)
        return k, t - self.t0 - k * self.period

    def extra(self, t: float) -> list[float]:
        """The currents [A] to add to station keeping's at ``t``."""
        out = [0.0] * self.n
        if self.state != "running":
            return out
        j, tau = self._phase(t)
        c = self.cfg
        if j < self.n and c.settle_s <= tau < c.settle_s + c.pulse_s:
            out[j] = self.current[j]
        return out

    def stop(self, why: str) -> None:
        """End now; the thrusters not judged yet are reported as not tested."""
        if self.state == "running":
            self.state, self.why = "aborted", why

    def vehicle_not_held(self, why: str) -> None:
        """A DOF was taken out: the pulse under way is still judged (its thrust is counted),
        then the test stops."""
        if not self._stop_after:
            self._stop_after = why

    def update(
        self,
        t: float,
        v: Sequence[float],
        valid: Sequence[bool],
        forces: Sequence[float],
        sigma_v: Sequence[float],
    ) -> None:
        """The state at ``t`` and the ``forces`` [N] sent from ``t`` on (the pulse included).
        A thruster's window runs from its pulse's start to the end of its slot (the tail)."""
        if self.state != "running":
            return
        j, tau = self._phase(t)
        if self._start is not None and j != self._open and self._last is not None:
            self.results.append(self._judge(self._open, self._start, self._last))
            self._start = None
        if j >= self.n:
            self.state = "done"
            return
        if self._start is None and self._stop_after:
            self.stop(self._stop_after)
            return
        vv = [float(x) for x in v]
        if not (all(valid) and all(map(math.isfinite, vv))):
            self.impulses.restart()
            if self._start is not None:
                self._broken = "state invalid during the pulse"
            return
        sample = self.impulses.step(t, vv, [float(f) for f in forces], sigma_v)
        if sample is None:
            if self._start is not None:
                self._broken = "the clock did not advance"
            return
        self._last = sample
        if self._start is None and tau >= self.cfg.settle_s:
            self._start, self._open, self._broken = sample, j, ""

    def _judge(self, j: int, old: Sample, new: Sample) -> PulseResult:
        w = self.impulses.window(old, new)
        expected = [self.b[k][j] * w.df[j] for k in range(4)]
        measured = [w.y[k] - w.u[k] + expected[k] for k in range(4)]
        name, cur = self.names[j], self.current[j]
        if self._broken:
            return PulseResult(name, cur, expected, measured, None, None, "unclear", self._broken)
        fit = self.impulses.fit(w, j)
        if fit is None:
            return PulseResult(name, cur, expected, measured, None, None, "unclear", "no thrust")
        g, z = fit
        se = abs((g - 1.0) / z) if z != 0 else math.inf
        c = self.cfg
        note = ""
        group = parallel_group(self.b, self.names, j)
        if len(group) > 1:
            note = "same column as " + ", ".join(n for n in group if n != name)
        if se > MAX_SE:
            verdict = "unclear"
            note = f"too little motion (±{se:.2f})" + (f"; {note}" if note else "")
        elif g < 0:
            verdict = "reversed"
        elif g < c.min_gain:
            verdict = "weak"
        elif g > c.max_gain:
            verdict = "strong"
        else:
            verdict = "ok"
        return PulseResult(name, cur, expected, measured, g, se, verdict, note)

    def report(self) -> dict[str, Any]:
        """The state, the schedule and every result so far (JSON-ready)."""
        judged = {r.thruster for r in self.results}
        return {
            "state": self.state,
            "why": self.why,
            "dofs": list(DOFS),
            "config": self.cfg.model_dump(),
            "t0": self.t0,  # [s] on the daemon's clock: slot j's pulse at t0 + j slot_s + settle
            "slot_s": self.period,
            "results": [asdict(r) for r in self.results],
            "not_tested": [n for n in self.names if n not in judged],
            # No thruster found wrong; "unclear" ones are listed, not failed (heave at 5 A).
            "passed": self.state == "done" and not any(r.verdict in FAILED for r in self.results),
            "all_ok": self.state == "done" and all(r.verdict == "ok" for r in self.results),
        }
