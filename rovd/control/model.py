"""The decoupled single-DOF plant model of the paper, §II, vectorized over DOFs and trials.

Every function broadcasts over leading axes, so one call handles a vehicle (shape ``(4,)``) or a
batch of trials (shape ``(N, 4)``). Parameters follow eq. (3) (physical) or eq. (5) (lumped).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

PARAM_NAMES: tuple[str, str, str, str] = ("m", "d_q", "d_l", "b")
"""Order of the entries of ``Psi = [m, d_q, d_l, b]`` (eq. 19)."""


@dataclass(frozen=True)
class Lumped:
    """Lumped parameters of Table II, eq. (5): ``dv/dt = alpha*tau + beta*v|v| + mu*v + nu``."""

    alpha: Array
    beta: Array
    mu: Array
    nu: Array


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of eq. (3) per DOF: ``tau = m dv/dt + d_q v|v| + d_l v + b``.

    m: effective mass incl. added mass [kg | kg m^2/rad]; d_q: quadratic drag [kg/m | kg m^2];
    d_l: linear drag [kg/s | kg m^2/(rad s)]; b: buoyancy / offset [N | N m]. Arrays broadcast.
    """

    m: Array
    d_q: Array
    d_l: Array
    b: Array

    def __post_init__(self) -> None:
        for name in PARAM_NAMES:
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if np.any(self.m <= 0):
            raise ValueError("effective mass m must be > 0 (eq. 3)")

    @classmethod
    def from_psi(cls, psi: ArrayLike) -> PlantParams:
        """From ``Psi = [m, d_q, d_l, b]`` on the last axis (shape ``(..., 4)``)."""
        p = np.asarray(psi, dtype=float)
        return cls(p[..., 0], p[..., 1], p[..., 2], p[..., 3])

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]]) -> PlantParams:
        """From one ``[m, d_q, d_l, b]`` row per DOF."""
        return cls.from_psi(np.asarray(rows, dtype=float))

    @property
    def psi(self) -> Array:
        """``Psi = [m, d_q, d_l, b]`` stacked on a new last axis (eq. 19)."""
        return np.stack(np.broadcast_arrays(self.m, self.d_q, self.d_l, self.b), axis=-1)

    def lumped(self) -> Lumped:
        """Table II: ``alpha = 1/m, beta = -d_q/m, mu = -d_l/m, nu = -b/m``."""
        return physical_to_lumped(self.m, self.d_q, self.d_l, self.b)


def physical_to_lumped(m: ArrayLike, d_q: ArrayLike, d_l: ArrayLike, b: ArrayLike) -> Lumped:
    """Table II, physical -> lumped: ``alpha = 1/m, beta = -d_q/m, mu = -d_l/m, nu = -b/m``."""
    inv_m = 1.0 / np.asarray(m, dtype=float)
    return Lumped(inv_m, -np.asarray(d_q) * inv_m, -np.asarray(d_l) * inv_m, -np.asarray(b) * inv_m)


def lumped_to_physical(
    alpha: ArrayLike, beta: ArrayLike, mu: ArrayLike, nu: ArrayLike
) -> PlantParams:
    """Table II, lumped -> physical: ``m = 1/alpha, d_q = -beta m, d_l = -mu m, b = -nu m``."""
    m = 1.0 / np.asarray(alpha, dtype=float)
    return PlantParams(m, -np.asarray(beta) * m, -np.asarray(mu) * m, -np.asarray(nu) * m)


def force(p: PlantParams, v: ArrayLike, dv: ArrayLike) -> Array:
    """Eq. (3): the force ``tau`` that gives acceleration ``dv`` at body velocity ``v``."""
    v = np.asarray(v, dtype=float)
    return p.m * dv + p.d_q * v * np.abs(v) + p.d_l * v + p.b


def acceleration(p: PlantParams | Lumped, v: ArrayLike, tau: ArrayLike) -> Array:
    """Eq. (4)/(5): body acceleration ``dv/dt`` under force ``tau`` at body velocity ``v``."""
    lp = p.lumped() if isinstance(p, PlantParams) else p
    v = np.asarray(v, dtype=float)
    return lp.alpha * tau + lp.beta * v * np.abs(v) + lp.mu * v + lp.nu


def rk4_step(lp: Lumped, x: Array, v: Array, tau: Array, h: float) -> tuple[Array, Array]:
    """One classical Runge-Kutta step of ``dx/dt = v``, eq. (5), with ``tau`` held constant.

    The per-DOF kinematics ``dx/dt = v`` is the decoupled model of §II; the world-frame rotation
    of x1/x2 with heading is the bench's job (``hil``). Arrays that broadcast, or floats (then
    ``lp`` holds floats too). Returns new ``(x, v)``.
    """
    c = lp.alpha * tau + lp.nu  # the part of eq. (5) that is constant over the step
    beta, mu, hh = lp.beta, lp.mu, 0.5 * h
    # abs(), not np.abs: the same ufunc on arrays, and plain floats stay floats (one DOF of
    # the one-vehicle simulation, rovd.analysis.sim).
    k1 = c + v * (beta * abs(v) + mu)
    u = v + hh * k1
    k2 = c + u * (beta * abs(u) + mu)
    u = v + hh * k2
    k3 = c + u * (beta * abs(u) + mu)
    u = v + h * k3
    k4 = c + u * (beta * abs(u) + mu)
    # Position: the RK4 weights applied to the stage velocities v, v + h/2 k1, v + h/2 k2,
    # v + h k3 collapse to x + h v + h^2/6 (k1 + k2 + k3).
    x_new = x + h * v + (h * h / 6.0) * (k1 + k2 + k3)
    v_new = v + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return x_new, v_new
