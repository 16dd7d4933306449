"""The laws of §III, written once: ``law_step`` on Python floats or on numpy arrays.

One DOF of one vehicle runs on floats (numpy's per-call overhead on 4-element arrays would be
most of the tick); a batch of DOFs or trials runs on arrays, every element at once. The law uses
only arithmetic (``+ - * abs``: the same operations in the same order either way, so the two
agree bit for bit) and three choices (``isfinite``, ``where``, ``clip``) that ``SCALAR`` and
``ARRAY`` give for each kind of number. ``rovd.control.controllers.TrackingController`` keeps
the estimates and calls it; ``rovd.analysis.sim`` calls it in its own loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Generic, NamedTuple, TypeVar

import numpy as np

N = TypeVar("N")  # a float (one DOF of one vehicle) or an array (every DOF of a batch)


class _ScalarOps:
    """The law's three choices on Python floats: one DOF of one vehicle."""

    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def where(cond: bool, a: float, b: float) -> float:
        return a if cond else b

    @staticmethod
    def clip(p: float, lo: float, hi: float) -> float:
        return min(max(p, lo), hi)

    @staticmethod
    def held(valid: bool, freeze: bool, adaptive: bool) -> bool:
        return freeze or not valid or not adaptive


class _ArrayOps:
    """The same choices elementwise on numpy arrays: a batch of DOFs or vehicles at once."""

    isfinite = staticmethod(np.isfinite)
    where = staticmethod(np.where)
    clip = staticmethod(np.clip)

    @staticmethod
    def held(valid: Any, freeze: Any, adaptive: Any) -> Any:
        return freeze | ~valid | ~adaptive


SCALAR = _ScalarOps()
ARRAY = _ArrayOps()


@dataclass(frozen=True)
class LawParams(Generic[N]):
    """What ``law_step`` needs besides the state: one DOF's as floats, or a batch's as arrays.

    ``exact`` is 1 where the drag regressor is the measured velocity (EL, AEL: eq. 11), else 0
    (v_d: eq. 13); ``eps`` is ε of eq. (32) where the law is εANL, else 0; ``gamma`` is diag(Γ)
    per parameter ``[m, d_q, d_l, b]`` (eq. 33), zero where the law does not adapt; ``lower``
    and ``upper`` bound the estimates (the projection; ``None``: unbounded, ±inf where a DOF is
    not adaptive); ``adaptive`` marks the adaptive laws and ``adapts`` says whether any is.
    """

    kp: N
    kd: N
    exact: N
    eps: N
    gamma: tuple[N, N, N, N]
    adaptive: Any
    adapts: bool
    lower: tuple[N, N, N, N] | None = None
    upper: tuple[N, N, N, N] | None = None


class LawStep(NamedTuple, Generic[N]):
    """One step of ``law_step``: τ and its terms, the errors, and the estimates after it.

    ``q`` is the drag regressor s|s| (X = [a_d, q, v_d, 1] of eqs. 21/27), kept so that the
    feedforward can be recomputed from other estimates (``TrackingController.undo_adaptation``).
    """

    tau: N
    tau_ff: N
    tau_p: N
    tau_d: N
    dv: N
    valid: Any
    psi: tuple[N, N, N, N]
    q: N


def feedforward(psi: tuple[Any, Any, Any, Any], a_d: Any, q: Any, v_d: Any) -> Any:
    """Ψ̂ᵀX with X = [a_d, s|s|, v_d, 1] (eqs. 11, 13, 18, 25), summed left to right."""
    return psi[0] * a_d + psi[1] * q + psi[2] * v_d + psi[3]


def law_step(
    ops: Any,
    par: LawParams,
    dx: Any,
    v_d: Any,
    a_d: Any,
    v: Any,
    psi: tuple[Any, Any, Any, Any],
    dt: float,
    freeze: Any = False,
) -> LawStep:
    """The laws of §III, the one written form: τ of eq. (8) (PD), (11) (EL), (13) (NL), (18)
    (AEL) or (25) (ANL, εANL) at the measured velocity, the estimates first integrated over
    ``dt``.

    ``s = v_d + exact (v_p - v_d)`` (v_p for EL/AEL, v_d for the others), ``X = [a_d, s|s|,
    v_d, 1]``; where ``dt > 0`` and the law adapts, forward Euler of ``dΨ̂/dt = Γ X (dv + ε dx)``
    (eqs. 23/29/32) except where held (``freeze`` or an input not finite), then the projection
    onto ``[lower, upper]``; ``τ = Ψ̂ᵀX + kp dx + kd dv``, zero where an input is not finite
    (a non-finite input makes ``dx + dv + a_d`` non-finite, inf - inf included).

    Args:
        ops: ``SCALAR`` for floats, ``ARRAY`` for numpy arrays (the arithmetic is the same).
        par: the gains and ranges of the lane.
        dx: the position error Δx = x_d − x_p of eq. (9).
        v_d, a_d: the reference velocity and acceleration.
        v: the measured velocity v_p.
        psi: the estimates ``[m, d_q, d_l, b]`` before the step, one entry per parameter.
        dt: seconds since the previous step (>= 0).
        freeze: where to hold the estimates.
    """
    dv = v_d - v
    s = v_d + par.exact * (v - v_d)
    q = s * abs(s)
    valid = ops.isfinite(dx + dv + a_d)
    if dt > 0 and par.adapts:
        w = dt * (dv + par.eps * dx)
        keep = ops.held(valid, freeze, par.adaptive)
        g0, g1, g2, g3 = par.gamma
        p0, p1, p2, p3 = psi
        psi = (
            ops.where(keep, p0, p0 + g0 * a_d * w),
            ops.where(keep, p1, p1 + g1 * q * w),
            ops.where(keep, p2, p2 + g2 * v_d * w),
            ops.where(keep, p3, p3 + g3 * w),  # X's last entry is 1
        )
        lo, hi = par.lower, par.upper
        if lo is not None and hi is not None:  # every entry, held ones too
            psi = (
                ops.clip(psi[0], lo[0], hi[0]),
                ops.clip(psi[1], lo[1], hi[1]),
                ops.clip(psi[2], lo[2], hi[2]),
                ops.clip(psi[3], lo[3], hi[3]),
            )
    tau_ff = feedforward(psi, a_d, q, v_d)
    tau_p = par.kp * dx
    tau_d = par.kd * dv
    tau = ops.where(valid, tau_ff + tau_p + tau_d, 0.0)
    return LawStep(tau, tau_ff, tau_p, tau_d, dv, valid, psi, q)
