"""Reference trajectories ``(x_d, v_d, a_d)`` per DOF (paper §III-G, §V; Tables IV, VI, VIII).

Each reference is a pure function of time. Parameters may be arrays, so one object can drive a
vehicle's four DOFs or a batch of trials. ``v_d`` and ``a_d`` are exact derivatives of ``x_d``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class Ref(NamedTuple):
    """Desired position [m | rad], velocity [m/s | rad/s] and acceleration at one time."""

    x: Array
    v: Array
    a: Array


class Reference(Protocol):
    def sample(self, t: float) -> Ref: ...


@dataclass(frozen=True)
class Sinusoid:
    """The paper's ``x_d = offset + A cos(omega (t - t0) + phase)``, with exact derivatives.

    ``v_d = -A omega sin(.)``, ``a_d = -A omega^2 cos(.)``. Table VI: x1 A = 0.5 m,
    omega = 0.3925 rad/s (16 s period).
    """

    amplitude: ArrayLike
    omega: ArrayLike
    offset: ArrayLike = 0.0
    phase: ArrayLike = 0.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "offset", "phase"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        object.__setattr__(self, "_aw", -self.amplitude * self.omega)
        object.__setattr__(self, "_aw2", -self.amplitude * self.omega**2)
        scalar = all(
            np.ndim(getattr(self, n)) == 0 for n in ("amplitude", "omega", "offset", "phase")
        )
        # One DOF in the daemon's loop: plain floats and math are ~10x cheaper than numpy on
        # 0-d arrays, so convert once here rather than every tick.
        names = ("omega", "phase", "offset", "amplitude", "_aw", "_aw2")
        floats = tuple(float(getattr(self, n)) for n in names) if scalar else None
        object.__setattr__(self, "_floats", floats)

    def sample(self, t: float) -> Ref:
        if self._floats is not None:
            omega, phase, offset, amplitude, aw, aw2 = self._floats
            th = omega * (t - self.t0) + phase
            c = math.cos(th)
            return Ref(offset + amplitude * c, aw * math.sin(th), aw2 * c)  # type: ignore[arg-type]
        th = self.omega * (t - self.t0) + self.phase
        c = np.cos(th)
        return Ref(self.offset + self.amplitude * c, self._aw * np.sin(th), self._aw2 * c)


@dataclass(frozen=True)
class Hold:
    """Station keeping at a setpoint: ``x_d = setpoint``, ``v_d = a_d = 0``."""

    setpoint: ArrayLike

    def sample(self, t: float) -> Ref:
        x = np.asarray(self.setpoint, dtype=float)
        z = np.zeros_like(x)
        return Ref(x, z, z)


def _quintic(
    x0: float, v0: float, a0: float, x1: float, T: float, v1: float = 0.0, a1: float = 0.0
) -> tuple[float, ...]:
    """Coefficients c0..c5 of the quintic from (x0, v0, a0) at 0 to (x1, v1, a1) at T."""
    d = x1 - x0
    c3 = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T * T) / (2 * T**3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T * T) / (2 * T**4)
    c5 = (12 * d - 6 * (v1 + v0) * T - (a0 - a1) * T * T) / (2 * T**5)
    return (x0, v0, a0 / 2, c3, c4, c5)


def _peaks_many(
    x0: float,
    v0: float,
    a0: float,
    x1: float,
    Ts: NDArray[np.float64],
    v1: float = 0.0,
    a1: float = 0.0,
    n: int = 257,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Peak |v| and |a| of the quintic for every duration in ``Ts`` at once."""
    T = Ts[:, None]
    _, _, _, c3, c4, c5 = _quintic(x0, v0, a0, x1, T, v1, a1)  # type: ignore[arg-type]
    s = np.linspace(0.0, 1.0, n)[None, :] * T
    v = v0 + a0 * s + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4
    a = a0 + 6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3
    return np.abs(v).max(axis=1), np.abs(a).max(axis=1)


def _first_within(
    x0: float,
    v0: float,
    a0: float,
    x1: float,
    Ts: NDArray[np.float64],
    v1: float,
    a1: float,
    v_lim: float,
    a_lim: float,
    chunk: int = 24,
) -> tuple[int, float]:
    """The index of the first duration of ``Ts`` (ascending) whose quintic keeps ``|v| <= v_lim``
    and ``|a| <= a_lim`` (to 1e-9), and its excess; if none does, the one of least excess.

    A chunk of durations at a time, stopping at the chunk that holds the first: each duration's
    peaks are computed by the same elementwise operations as in one call over all of them (so
    the choice is the same to the bit), but a move from rest stops about half-way, and a command
    that plans four moves holds the loop half as long.
    """
    seen = []
    for start in range(0, len(Ts), chunk):
        vp, ap = _peaks_many(x0, v0, a0, x1, Ts[start : start + chunk], v1, a1)
        excess = np.maximum(vp / v_lim, ap / a_lim)
        ok = np.flatnonzero(excess <= 1 + 1e-9)
        if ok.size:
            return start + int(ok[0]), float(excess[ok[0]])
        seen.append(excess)
    every = np.concatenate(seen)
    k = int(np.argmin(every))
    return k, float(every[k])


class Move:
    """A smooth point-to-point move of one DOF, then a hold at the target.

    A quintic from the current state ``(x0, v0, a0)`` at ``t0`` to ``(target, v1, a1)``
    (default: at rest), so ``x_d, v_d, a_d`` are continuous at both ends (bumpless: it starts
    from where the vehicle is and how it moves, and can end in the state a following trajectory
    starts in). After the move it holds ``target`` (meant for ``v1 = a1 = 0``; a ``Chain``
    hands over at the end instead). The duration is the shortest that keeps ``|v_d| <= v_max`` and
    ``|a_d| <= a_max`` (to 5 %, scanned around the rest-to-rest value); if the start already
    exceeds a limit, the start value is the bound. From rest (the usual bumpless start, ``v0`` and
    ``a0`` of the vehicle zero or small) a duration always exists; from some moving starts none
    does, and then ``feasible`` is False and the duration with the least excess is used.
    """

    def __init__(
        self,
        x0: float,
        target: float,
        v_max: float,
        a_max: float,
        t0: float = 0.0,
        v0: float = 0.0,
        a0: float = 0.0,
        v1: float = 0.0,
        a1: float = 0.0,
    ):
        if not (v_max > 0 and a_max > 0):
            raise ValueError("v_max and a_max must be > 0")
        named = (("x0", x0), ("target", target), ("v0", v0), ("a0", a0), ("v1", v1), ("a1", a1))
        for name, val in (*named, ("t0", t0)):
            if not math.isfinite(val):
                raise ValueError(f"{name} must be finite")
        self.t0, self.target = t0, target
        v_lim, a_lim = max(v_max, abs(v0), abs(v1)), max(a_max, abs(a0), abs(a1))
        d = abs(target - x0)
        # Rest-to-rest quintic peaks are v = 15/8 d/T and a = 10/sqrt(3) d/T^2; with a nonzero
        # start the peaks are not monotone in T, so scan durations around that guess.
        guess = max(
            15 / 8 * d / v_lim, math.sqrt(10 / math.sqrt(3) * d / a_lim), 2 * abs(v0) / a_lim
        )
        guess = max(guess, 1e-2)
        Ts = guess * np.geomspace(0.05, 50.0, 241)
        k, least = _first_within(x0, v0, a0, target, Ts, v1, a1, v_lim, a_lim)
        best = (float(Ts[k]), least)
        self.duration = best[0]
        self.feasible = best[1] <= 1 + 1e-9
        """False if no duration keeps both limits from this start (then the least excess)."""
        self.coeffs = _quintic(x0, v0, a0, target, self.duration, v1, a1)

    def sample(self, t: float) -> Ref:
        s = min(max(t - self.t0, 0.0), self.duration)
        c = self.coeffs
        x = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        v = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
        a = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        if t - self.t0 >= self.duration:
            x, v, a = self.target, 0.0, 0.0
        return Ref(
            np.asarray(x, dtype=float), np.asarray(v, dtype=float), np.asarray(a, dtype=float)
        )


class Chain:
    """``first`` until ``switch_t``, then ``second``: e.g. a bumpless approach, then a sinusoid."""

    def __init__(self, first: Reference, second: Reference, switch_t: float):
        self.first, self.second, self.switch_t = first, second, switch_t

    def sample(self, t: float) -> Ref:
        return (self.first if t < self.switch_t else self.second).sample(t)


class PerDof:
    """One scalar reference per DOF, sampled together into arrays of shape ``(n_dof,)``."""

    def __init__(self, refs: Sequence[Reference]):
        self.refs = list(refs)

    def sample(self, t: float) -> Ref:
        parts = [r.sample(t) for r in self.refs]
        return Ref(
            np.array([float(p.x) for p in parts]),
            np.array([float(p.v) for p in parts]),
            np.array([float(p.a) for p in parts]),
        )
