"""The one reference builder: from a trajectory spec and where a DOF is now to a ``Reference``.

Every reference the daemon, the simulator and the bench track is built by ``build_reference``
(the trajectory primitives themselves live in ``rovd.control.trajectory``). What differs between
its callers is only how the new reference meets the DOF's present, ``Join``:

``Join.STATE`` (enable, bumpless)
    From the measured state: the reference starts at the measured position with the measured
    world rate (zero if not finite) clipped into ``±v_max``, and zero acceleration (a
    measured acceleration is too noisy to start from). A hold without a setpoint holds the
    position as it is; a hold with one and a move approach their target within the daemon's
    move limits; a sinusoid is approached so that the approach ends in the sinusoid's own
    start state (position, velocity and acceleration: the feedforward ``m a_d`` of eqs. (11),
    (13), (18), (25) does not step at the hand-over), then the sinusoid runs.

``Join.REFERENCE`` (a trajectory change while enabled, hold-station)
    From the reference now: position, velocity and acceleration continuous, so τ does not
    jump. The limits are those given, widened to the start (``Move`` bounds by
    ``max(v_max, |v0|)`` and ``max(a_max, |a0|)``); a move spec brings its own limits. A hold
    without a setpoint brakes and returns to where the reference is now; a sinusoid is
    approached at rest at its start point, then runs.

``Join.DIRECT`` (the simulator and bench: the vehicle starts on the trajectory)
    The trajectory itself from ``now``: a hold at its setpoint (or here), a sinusoid from its
    phase, a move from rest with its own limits.

A sinusoid without an offset is centred on ``x0``; with ``heading`` (the DOF x4, an angle) an
approach goes to the nearest equivalent heading of its target (``rovd.frames.wrap_angle``) and
the sinusoid keeps the winding the approach chose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import Enum
from typing import NamedTuple

import numpy as np

from rovd.config import HoldSpec, MoveSpec, SinusoidSpec, TrajectorySpec
from rovd.control.trajectory import Chain, Hold, Move, PerDof, Reference, Sinusoid
from rovd.frames import wrap_angle


class Join(Enum):
    """How a new reference meets the DOF's present (see the module docstring)."""

    STATE = "state"
    REFERENCE = "reference"
    DIRECT = "direct"


class Limits(NamedTuple):
    """Speed [m/s | rad/s] and acceleration [m/s² | rad/s²] bounds of an approach (both > 0)."""

    v_max: float
    a_max: float


def build_reference(
    spec: TrajectorySpec,
    x0: float,
    v0: float,
    a0: float,
    limits: Limits,
    now: float,
    heading: bool = False,
    join: Join = Join.REFERENCE,
) -> Reference:
    """The reference of one DOF from ``(x0, v0, a0)`` at ``now`` [s] to ``spec``.

    Args:
        spec: the trajectory (a hold, a move or a sinusoid).
        x0, v0, a0: position, world rate and acceleration where the reference starts (for
            ``Join.STATE`` the measured state, ``a0`` unused).
        limits: the move limits of an approach (a move spec's own limits replace them for
            ``Join.REFERENCE`` and ``Join.DIRECT``).
        now: the start time [s].
        heading: the DOF is the heading: approach the nearest equivalent angle.
        join: how the reference meets the present.

    Raises:
        ValueError: a non-finite start or target, or limits not > 0 (from ``Move``).
    """
    if join is Join.STATE:
        v = v0 if math.isfinite(v0) else 0.0
        v0, a0 = min(max(v, -limits.v_max), limits.v_max), 0.0
    v_max, a_max = limits

    def approach(target: float, v1: float = 0.0, a1: float = 0.0) -> Move:
        if heading:
            target = x0 + wrap_angle(target - x0)
        return Move(x0, target, v_max, a_max, t0=now, v0=v0, a0=a0, v1=v1, a1=a1)

    if isinstance(spec, HoldSpec):
        if spec.setpoint is None:
            return approach(x0) if join is Join.REFERENCE else Hold(x0)
        return Hold(spec.setpoint) if join is Join.DIRECT else approach(spec.setpoint)
    if isinstance(spec, MoveSpec):
        if join is not Join.STATE:
            v_max, a_max = spec.v_max, spec.a_max
        return approach(spec.target)
    if not isinstance(spec, SinusoidSpec):  # pragma: no cover - the config union is closed
        raise TypeError(f"unknown trajectory {spec!r}")
    centre = x0 if spec.offset is None else spec.offset
    if join is Join.DIRECT:
        return Sinusoid(spec.amplitude, spec.omega, centre, spec.phase, now)
    start = centre + spec.amplitude * math.cos(spec.phase)
    v1 = a1 = 0.0
    if join is Join.STATE:
        v1 = -spec.amplitude * spec.omega * math.sin(spec.phase)
        a1 = -spec.amplitude * spec.omega**2 * math.cos(spec.phase)
    mv = approach(start, v1, a1)
    t1 = now + mv.duration
    offset = centre + (mv.target - start)  # keep the heading's winding from the approach
    return Chain(mv, Sinusoid(spec.amplitude, spec.omega, offset, spec.phase, t1), t1)


def stack(refs: Sequence[Reference]) -> Reference:
    """One reference sampling ``refs`` together as arrays ``(n_dof,)``: a single vectorized
    ``Sinusoid`` when all are sinusoids from one start time, else ``PerDof``."""
    sins = [r for r in refs if isinstance(r, Sinusoid)]
    if refs and len(sins) == len(refs) and len({s.t0 for s in sins}) == 1:
        return Sinusoid(
            amplitude=np.array([float(s.amplitude) for s in sins]),  # type: ignore[arg-type]
            omega=np.array([float(s.omega) for s in sins]),  # type: ignore[arg-type]
            offset=np.array([float(s.offset) for s in sins]),  # type: ignore[arg-type]
            phase=np.array([float(s.phase) for s in sins]),  # type: ignore[arg-type]
            t0=sins[0].t0,
        )
    return PerDof(refs)


def check_finite(ref: Reference, now: float) -> None:
    """Raise ValueError unless ``ref`` is finite now, at its hand-over and after it."""
    times = [now]
    if isinstance(ref, Chain):
        times += [ref.switch_t, ref.switch_t + 1.0]
    elif isinstance(ref, Move):
        times.append(now + ref.duration)
    for t in times:
        if not math.isfinite(t) or not all(math.isfinite(float(v)) for v in ref.sample(t)):
            raise ValueError(f"no finite reference at t = {t:g} s")
