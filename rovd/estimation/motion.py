"""What the vehicle can physically do: speed and acceleration bounds per DOF (eq. 3, §IV).

The Kalman gate (``velocity.py``) must admit every motion the thrusters can produce, so its
physical term comes from here, not from a tuned constant. Per DOF, with the decoupled model of
eq. (3), ``m v̇ = τ − d_q v|v| − d_l v − b``:

* τ_max: the largest |τ_i| the thrusters can give in that DOF, each thruster at its own limit
  (``f_max = k_t · i_max`` forwards, ``f_min`` in reverse) with the sign that helps: an upper
  bound over the allocation's box, ``Σ_j max(B_ij f_max_j, B_ij f_min_j)`` (and the reverse);
* v_max: the terminal speed at τ_max plus the buoyancy's help, the root of
  ``d_q v² + d_l v = τ_max + |b|`` (``v_max = ∞`` when the model has no drag);
* a_max: the largest |v̇| anywhere in ``|v| ≤ v_max``: thrust and drag and buoyancy all in one
  direction (braking from full speed with full reverse thrust),
  ``a_max = (τ_max + d_q v_max² + d_l v_max + |b|) / m``.

The world-frame x1, x2 of the SHARPS are body surge and sway rotated by the heading, so their
acceleration also carries the turn: ``|d/dt (R(ψ) v)| ≤ |v̇| + |r| |v|``, bounded by
``hypot(a1, a2) + r_max · hypot(v1, v2)``; heading x4 is the body yaw rate for the level JHUROV.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

DOFS = ("x1", "x2", "x3", "x4")


@dataclass(frozen=True, slots=True)
class DofLimits:
    """τ_max [N | N m], v_max [m/s | rad/s], a_max [m/s² | rad/s²] of one body DOF."""

    tau_max: float
    v_max: float
    a_max: float


def dof_limits(tau_max: float, m: float, d_q: float, d_l: float, b: float) -> DofLimits:
    """The bounds of one DOF of eq. (3) under thrust up to ``tau_max`` (see the module text)."""
    push = tau_max + abs(b)
    if d_q > 0.0:
        v_max = (-d_l + math.sqrt(d_l * d_l + 4.0 * d_q * push)) / (2.0 * d_q)
    elif d_l > 0.0:
        v_max = push / d_l
    else:
        v_max = math.inf
    drag = d_q * v_max * v_max + d_l * v_max if math.isfinite(v_max) else 0.0
    return DofLimits(tau_max, v_max, (tau_max + drag + abs(b)) / m)


def tau_max_per_dof(
    b_matrix: Sequence[Sequence[float]], f_max: Sequence[float], f_min: Sequence[float]
) -> list[float]:
    """Largest |τ_i| per row of the configuration matrix with every thruster in its box."""
    out = []
    for row in b_matrix:
        hi = sum(max(c * fx, c * fn) for c, fx, fn in zip(row, f_max, f_min, strict=True))
        lo = sum(min(c * fx, c * fn) for c, fx, fn in zip(row, f_max, f_min, strict=True))
        out.append(max(hi, -lo))
    return out


def world_speed_bounds(limits: Mapping[str, DofLimits]) -> dict[str, float]:
    """Speed bound [m/s | rad/s] of each estimated (world) coordinate x1..x4: surge and sway
    rotated into the world share one bound, ``hypot(v1, v2)``."""
    l1, l2, l3, l4 = (limits[d] for d in DOFS)
    xy = math.hypot(l1.v_max, l2.v_max)
    return {"x1": xy, "x2": xy, "x3": l3.v_max, "x4": l4.v_max}


def world_accel_bounds(limits: Mapping[str, DofLimits]) -> dict[str, float]:
    """Acceleration bound [m/s² | rad/s²] of each estimated (world) coordinate x1..x4."""
    l1, l2, l3, l4 = (limits[d] for d in DOFS)
    speed_xy = math.hypot(l1.v_max, l2.v_max)
    turn = l4.v_max * speed_xy if math.isfinite(speed_xy) else math.inf
    xy = math.hypot(l1.a_max, l2.a_max) + turn
    return {"x1": xy, "x2": xy, "x3": l3.a_max, "x4": l4.a_max}
