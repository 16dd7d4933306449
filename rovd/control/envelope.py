"""Where a reference may go: the envelope's area and what the thrusters can follow.

The one owner of "may this reference be flown": a trajectory, move, hold or enable is checked
here when it is commanded, so that the vehicle is not sent where the failsafes would have to
catch it. Two rules, each on the reference sampled over its whole course (``horizon``):

* **The area** (``daemon.envelope``: depth band, horizontal box): a reference that starts
  inside must stay inside; one that starts outside (the vehicle is outside: a return) must never
  get further out than it starts, and must end inside.
* **The thrust** (paper eq. 3): the force the model says the reference needs,
  ``m a_d + d_q v_d |v_d| + d_l v_d + b`` (the feedforward of NL, eq. 13), must fit in
  ``margin`` of what the thrusters can give that DOF in that direction (allocation with the
  other DOFs at zero: a necessary condition; the rest of the margin is the feedback's).

Pure functions of a reference (``rovd.control.trajectory``) and numbers: no clocks, no I/O;
``ReferenceCheck`` applies both rules to one vehicle's DOFs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from rovd import DOFS
from rovd.control.trajectory import Chain, Hold, Move, Reference, Sinusoid

if TYPE_CHECKING:
    from rovd.config import RovdConfig

_STEP_S = 0.05  # sampling step of a reference's course [s]: 1/20 of the fastest Table VI period
_MAX_SAMPLES = 20000
_UNKNOWN_HORIZON_S = 60.0


def horizon(ref: Reference, now: float) -> float:
    """How long from ``now`` [s] ``ref`` has something new to show: a move to its end, a chain
    to its switch and then its second part, a sinusoid one period; a hold nothing."""
    if isinstance(ref, Hold):
        return 0.0
    if isinstance(ref, Move):
        return max(0.0, ref.t0 + ref.duration - now)
    if isinstance(ref, Sinusoid):
        w = float(ref.omega)
        return 2 * math.pi / abs(w) if w != 0 else 0.0
    if isinstance(ref, Chain):
        first = max(0.0, ref.switch_t - now)
        return first + horizon(ref.second, max(now, ref.switch_t))
    return _UNKNOWN_HORIZON_S


def course(ref: Reference, now: float) -> list[tuple[float, float, float]]:
    """``(x_d, v_d, a_d)`` of ``ref`` from ``now`` over its horizon, every ``_STEP_S``."""
    h = horizon(ref, now)
    n = min(_MAX_SAMPLES, max(1, math.ceil(h / _STEP_S))) + 1
    out = []
    for k in range(n):
        r = ref.sample(now + h * k / max(n - 1, 1))
        out.append((float(r.x), float(r.v), float(r.a)))
    return out


def area_name(i: int) -> str:
    """What bounds world coordinate ``i`` (0..2) in the envelope, for a reason."""
    return "the depth band" if i == 2 else f"the box's {DOFS[i]} range"


def excess(x: float, lo: float, hi: float) -> float:
    """How far ``x`` is outside ``[lo, hi]`` (0 inside) [m]."""
    return max(lo - x, x - hi, 0.0)


def area_problem(
    samples: Sequence[tuple[float, float, float]], lo: float, hi: float, what: str, unit: str = "m"
) -> str | None:
    """Why a reference's course leaves the range ``[lo, hi]`` (``what`` names it), or None.

    Inside at the start: every sample must be inside. Outside at the start (a return): no
    sample further out than the start, and the end inside.
    """
    if not samples or (lo == -math.inf and hi == math.inf):
        return None
    start = excess(samples[0][0], lo, hi)
    tol = 1e-9
    worst = max(samples, key=lambda s: excess(s[0], lo, hi))
    end = samples[-1][0]
    rng = f"[{lo:g}, {hi:g}] {unit}"
    if excess(worst[0], lo, hi) > start + tol:
        return f"the reference reaches {worst[0]:.2f} {unit}, outside {what} {rng}"
    if excess(end, lo, hi) > tol:
        return f"the reference ends at {end:.2f} {unit}, outside {what} {rng}"
    return None


def force_needed(
    samples: Sequence[tuple[float, float, float]], psi: Sequence[float]
) -> tuple[float, float]:
    """The least and the largest model force [N | N m] of eq. (3) along the course: the
    NL feedforward ``m a_d + d_q v_d |v_d| + d_l v_d + b`` (eq. 13) at each sample."""
    m, d_q, d_l, b = (float(p) for p in psi)
    forces = [m * a + d_q * v * abs(v) + d_l * v + b for _, v, a in samples]
    return min(forces), max(forces)


def thrust_problem(
    samples: Sequence[tuple[float, float, float]],
    psi: Sequence[float],
    capacity: Callable[[float], float],
    margin: float,
    unit: str = "N",
) -> str | None:
    """Why no thrust can follow the course, or None. ``capacity(sign)`` is the largest force
    the thrusters give the DOF in direction ``sign`` (+1 or -1) [N | N m], > 0."""
    lo, hi = force_needed(samples, psi)
    for need, sign in ((hi, 1.0), (lo, -1.0)):
        if need * sign <= 0:
            continue
        cap = capacity(sign)
        if abs(need) > margin * cap:
            return (
                f"it needs {need:+.0f} {unit} (eq. 3 with the vehicle model), more than "
                f"{margin:.0%} of the {cap:.0f} {unit} the thrusters give in that direction"
            )
    return None


class _Allocating(Protocol):
    def allocate(self, tau: Any) -> Any: ...


class ReferenceCheck:
    """The two rules for the four DOFs of one vehicle: its ``daemon.envelope``, its model's
    Ψ (``vehicle.model``) and its thrusters (the allocator, the one owner of the thrust limits,
    asked once per DOF and direction)."""

    def __init__(self, cfg: RovdConfig, allocator: _Allocating):
        self.envelope = cfg.daemon.envelope
        self.psi = [cfg.vehicle.model[d].psi for d in DOFS]  # type: ignore[index]
        self.allocator = allocator
        self._capacity: dict[tuple[int, float], float] = {}  # (DOF, sign) -> largest force

    def problem(self, i: int, ref: Reference, now: float) -> str | None:
        """Why DOF ``i`` may not fly ``ref`` from ``now``: out of the envelope's area, or more
        force than the thrusters have, or None."""
        env = self.envelope
        samples = course(ref, now)
        if i < 3:
            lo, hi = env.bounds(i)
            problem = area_problem(samples, lo, hi, area_name(i))
            if problem is not None:
                return problem
        if env.thrust_margin is None:
            return None
        unit = "N m" if i == 3 else "N"
        return thrust_problem(
            samples, self.psi[i], lambda sign: self.capacity(i, sign), env.thrust_margin, unit
        )

    def capacity(self, i: int, sign: float) -> float:
        """The most force DOF ``i`` gets in direction ``sign`` with the others at zero
        [N | N m]; infinite when the allocator tells none."""
        key = (i, sign)
        if key not in self._capacity:
            tau = np.zeros(4)
            tau[i] = sign * 1e9
            try:
                alloc = self.allocator.allocate(tau)
                ok = getattr(alloc, "valid", True)
                got = abs(float(alloc.tau_delivered[i])) if ok else math.inf
            except Exception:  # no delivered wrench to read: no bound known here (the tick's
                got = math.inf  # own allocation failsafe still catches a broken allocator)
            self._capacity[key] = got
        return self._capacity[key]
