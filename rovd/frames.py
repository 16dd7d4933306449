"""World ↔ body frames with heading (paper §I-A, Table I).

Positions x1, x2, x3 are in the world (inertial) frame — x1 north, x2 east, x3 depth (down) —
and x4 is the heading ψ, measured from x1 towards x2 (clockwise seen from above). Velocities are
in the body frame: surge u along the bow, sway v to starboard, heave w down, yaw rate r. The
vehicle is passively stable in roll and pitch (§IV), so the rotation is about the vertical only:

    [u, v] = R(ψ)ᵀ [ẋ1, ẋ2],   R(ψ) = [[cos ψ, −sin ψ], [sin ψ, cos ψ]],   w = ẋ3,   r = ẋ4.
"""

from __future__ import annotations

import math
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: ArrayLike) -> NDArray[np.float64]: ...
def wrap_angle(a: Any) -> Any:
    """Angles [rad] wrapped into [−π, π): a float for a float (plain arithmetic, the cost of a
    tick's scalars), an array otherwise; both give the same bits for the same angle."""
    if isinstance(a, float | int):
        return (float(a) + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def _cos_sin(psi: Any) -> tuple[Any, Any]:
    # math for the scalars of a tick (a tenth of numpy's cost), numpy for a whole record
    if isinstance(psi, np.ndarray):
        return np.cos(psi), np.sin(psi)
    return math.cos(psi), math.sin(psi)


def world_to_body(dx1: Any, dx2: Any, psi: Any) -> tuple[Any, Any]:
    """Horizontal world-frame vector (x1, x2) → body (surge, sway) at heading ψ [rad].

    Scalars or arrays of equal shape (a whole record at once)."""
    c, s = _cos_sin(psi)
    return c * dx1 + s * dx2, -s * dx1 + c * dx2


def body_to_world(u: Any, v: Any, psi: Any) -> tuple[Any, Any]:
    """Body (surge, sway) → world (x1, x2) at heading ψ [rad]; scalars or arrays."""
    c, s = _cos_sin(psi)
    return c * u - s * v, s * u + c * v


def body_to_world_rates(nu: Any, psi: Any) -> NDArray[np.float64]:
    """Body velocities ``[u, v, w, r]`` → world rates, for one state (4,) or a record (4, n)."""
    a, b = body_to_world(nu[0], nu[1], psi)
    return np.array([a, b, nu[2], nu[3]])


def world_to_body_4(w: ArrayLike, psi: float) -> NDArray[np.float64]:
    """A per-DOF world vector ``[x1, x2, x3, x4]`` (a rate, its derivative, an error) → body
    ``[surge, sway, heave, yaw]`` at heading ψ: x1/x2 rotate, x3 and x4 pass (Table I)."""
    return _rotate_4(w, psi, world_to_body)


def body_to_world_4(b: ArrayLike, psi: float) -> NDArray[np.float64]:
    """A per-DOF body vector ``[surge, sway, heave, yaw]`` → world ``[x1, x2, x3, x4]``."""
    return _rotate_4(b, psi, body_to_world)


def _floats4(vec: Any) -> list[float]:
    # A tick's four numbers as Python floats: the same values, without numpy's per-element cost.
    if isinstance(vec, np.ndarray):
        return vec.astype(float, copy=False).tolist()
    return [float(e) for e in vec]


def _rotate_4(vec: ArrayLike, psi: float, rotate: Any) -> NDArray[np.float64]:
    a = _floats4(vec)
    h1, h2 = rotate(a[0], a[1], psi)
    return np.array([h1, h2, a[2], a[3]])


def world_to_body_velocity(x_dot: ArrayLike, psi: float) -> NDArray[np.float64]:
    """World rates ``[ẋ1, ẋ2, ẋ3, ẋ4]`` → body velocities ``[u, v, w, r]`` (Table I)."""
    return world_to_body_4(x_dot, psi)


def body_to_world_velocity(v_body: ArrayLike, psi: float) -> NDArray[np.float64]:
    """Body velocities ``[u, v, w, r]`` → world rates ``[ẋ1, ẋ2, ẋ3, ẋ4]``."""
    return body_to_world_4(v_body, psi)


def position_error_body(x_d: ArrayLike, x_p: ArrayLike) -> NDArray[np.float64]:
    """``Δx = x_d − x_p`` with the x1/x2 part rotated into the body frame at ψ = x_p[3] and the
    heading error wrapped into [−π, π) (DESIGN.md: position errors reach the controller in the
    body frame)."""
    xd, xp = _floats4(x_d), _floats4(x_p)
    d = [a - b for a, b in zip(xd, xp, strict=True)]  # the same IEEE differences as numpy's
    e1, e2 = world_to_body(d[0], d[1], xp[3])
    return np.array([e1, e2, d[2], wrap_angle(d[3])])
