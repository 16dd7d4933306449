"""The bench's vehicle: x, y, z, yaw with eq. (3) per DOF in the body frame and world kinematics.

State: world position ``eta = [x, y, z, psi]`` [m, m, m, rad] (z depth, positive down) and body
velocity ``nu = [u, v, w, r]``. Dynamics per DOF (paper eq. 5, the same ``rovd.control.model`` the
controllers use, with the bench's own parameters), kinematics ``dx/dt = u cos psi - v sin psi``,
``dy/dt = u sin psi + v cos psi``, ``dz/dt = w``, ``dpsi/dt = r`` (Table I: positions world,
velocities body). Integrated with RK4, the force held over each step.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovd import DOFS
from rovd.config import RovdConfig
from rovd.control.model import PlantParams, acceleration
from rovd.frames import body_to_world_rates

from .battery import Battery
from .config import ActuatorConfig, HilConfig, T200Truth

G0 = 9.80665  # [m/s^2] standard gravity: kilogram-force to newton

Array = NDArray[np.float64]


def _deriv(lp, eta: Array, nu: Array, tau: Array) -> tuple[Array, Array]:
    return body_to_world_rates(nu, float(eta[3])), acceleration(lp, nu, tau)


class Plant:
    """The true vehicle; ``step(tau, h)`` advances it by ``h`` seconds under body force ``tau``."""

    def __init__(self, params: PlantParams, eta0: ArrayLike = (0, 0, 0, 0), nu0: ArrayLike = 0):
        self.lp = params.lumped()
        self.eta = np.array(np.broadcast_to(np.asarray(eta0, dtype=float), (4,)))
        self.nu = np.array(np.broadcast_to(np.asarray(nu0, dtype=float), (4,)))
        self.t = 0.0

    @property
    def world_velocity(self) -> Array:
        return body_to_world_rates(self.nu, float(self.eta[3]))

    def step(self, tau: ArrayLike, h: float) -> None:
        tau = np.asarray(tau, dtype=float)
        e, n = self.eta, self.nu
        k1e, k1n = _deriv(self.lp, e, n, tau)
        k2e, k2n = _deriv(self.lp, e + 0.5 * h * k1e, n + 0.5 * h * k1n, tau)
        k3e, k3n = _deriv(self.lp, e + 0.5 * h * k2e, n + 0.5 * h * k2n, tau)
        k4e, k4n = _deriv(self.lp, e + h * k3e, n + h * k3n, tau)
        self.eta = e + (h / 6.0) * (k1e + 2 * k2e + 2 * k3e + k4e)
        self.nu = n + (h / 6.0) * (k1n + 2 * k2n + 2 * k3n + k4n)
        self.t += h


def plant_from_config(bench: HilConfig, vehicle: RovdConfig) -> Plant:
    """The bench's truth: ``[plant.model.xN]`` of the bench config where set, else the vehicle
    config's model (Table III), starting at ``plant.x0``."""
    rows = [bench.plant.model.get(d, vehicle.vehicle.model[d]).psi for d in DOFS]  # type: ignore[call-overload]
    return Plant(PlantParams.from_rows(rows), eta0=bench.plant.x0)


class ThrustLag:
    """First-order lag of each thruster's force, ``T df/dt = f_cmd - f`` (``T = 0``: none)."""

    def __init__(self, n: int, lag_s: float):
        self.f = np.zeros(n)
        self.lag_s = lag_s

    def step(self, f_cmd: Array, h: float) -> Array:
        if self.lag_s <= 0:
            self.f = np.asarray(f_cmd, dtype=float)
        else:
            self.f = self.f + (1.0 - math.exp(-h / self.lag_s)) * (f_cmd - self.f)
        return self.f


class ThrusterTruth:
    """The thrusters as the bench applies them: the amplifiers' currents [A] to forces [N].

    ``[actuators]`` of the bench config: below ``dead_band_a`` a current turns no propeller and
    above it only the excess pushes; forward ``k_t``, reverse ``k_t_reverse * reverse_ratio`` of
    the vehicle config; then the spin-up ``ThrustLag``. With the defaults (0, 1, 0) this is the
    allocator's own inverse model ``forces_for`` (the paper's static thrust model, §IV).

    A *reversed* thruster (:meth:`set_reversed`, a fault) is a motor with two phases swapped:
    the amplifier drives and reports the commanded current, but the rotor turns the other way,
    so the propeller runs as under ``-i`` and pushes ``f(-i)``: the opposite direction, at the
    other side's ``k_t`` (a propeller made for forward thrust driven backwards).
    """

    def __init__(self, k_t: ArrayLike, k_t_reverse: ArrayLike, act: ActuatorConfig):
        self.k_t = np.asarray(k_t, dtype=float)
        self.k_t_rev = np.asarray(k_t_reverse, dtype=float) * act.reverse_ratio
        self.dead_band = act.dead_band_a
        self.lag = ThrustLag(self.k_t.size, act.lag_s)
        self.spin = np.ones(self.k_t.size)  # -1 where the rotor turns against its current

    def set_reversed(self, j: int, on: bool) -> None:
        """Fault injection: thruster ``j``'s rotor turns against its current (phases swapped)."""
        self.spin[j] = -1.0 if on else 1.0

    @property
    def reversed(self) -> list[int]:
        """The thrusters whose rotors turn against their currents now."""
        return [j for j, s in enumerate(self.spin.tolist()) if s < 0]

    @classmethod
    def of(cls, allocator, act: ActuatorConfig) -> ThrusterTruth:
        """The truth for the thrusters ``allocator`` allocates to."""
        return cls(allocator.k_t, allocator.k_t_rev, act)

    def step(self, currents: ArrayLike, h: float) -> Array:
        """The forces [N] after ``h`` [s] more of the applied ``currents`` [A]."""
        i = np.asarray(currents, dtype=float) * self.spin
        if self.dead_band > 0:
            i = np.sign(i) * np.maximum(np.abs(i) - self.dead_band, 0.0)
        return self.lag.step(np.where(i >= 0.0, i * self.k_t, i * self.k_t_rev), h)


def t200_table(t: T200Truth) -> tuple[list[float], list[float]]:
    """The bench's T200 table ``(throttle, thrust [N])`` at ``t.voltage``, from the published
    maxima and dead band (``T200Truth``): zero inside the dead band, ``F s^shape`` outside."""
    s = np.linspace(0.0, 1.0, t.points_per_side)
    u = t.dead_band + (1.0 - t.dead_band) * s
    shape = s**t.shape_exponent
    command = [*(-u[::-1]), 0.0, *u] if t.dead_band > 0 else [*(-u[::-1]), *u[1:]]
    rev, fwd = -t.reverse_kgf * G0 * shape[::-1], t.forward_kgf * G0 * shape
    thrust = [*rev, 0.0, *fwd] if t.dead_band > 0 else [*rev, *fwd[1:]]
    return [float(c) for c in command], [float(f) for f in thrust]


def t200_curve(t: T200Truth):
    """The truth's ``ThrustCurve`` (the daemon's class, the bench's own table)."""
    from rovd.control.thrust_curve import ThrustCurve

    command, thrust = t200_table(t)
    return ThrustCurve(
        command=command, thrust=thrust, voltage=t.voltage, voltage_exponent=t.voltage_exponent
    )


class CurveThrusterTruth(ThrusterTruth):
    """ESC thrusters as the bench applies them: each throttle in [-1, 1] through the bench's
    T200 curve at the battery's true terminal voltage (``Battery``; none: the table's voltage),
    then the spin-up ``ThrustLag``; the thrust drains the battery. A reversed thruster runs as
    under ``-u`` (``ThrusterTruth``)."""

    def __init__(self, n: int, act: ActuatorConfig):
        if act.t200 is None:  # pragma: no cover - thruster_truth checks it
            raise ValueError("CurveThrusterTruth needs [actuators.t200]")
        self.curve = t200_curve(act.t200)
        self.lag = ThrustLag(n, act.lag_s)
        self.spin = np.ones(n)
        self.battery = None
        if act.battery is not None:
            self.battery = Battery(act.battery, act.t200.forward_kgf * G0, act.t200.max_current_a)
        self.nominal_v = act.t200.voltage

    @property
    def volts(self) -> float:
        """The supply's true voltage [V] now."""
        return self.battery.voltage if self.battery is not None else self.nominal_v

    def step(self, currents: ArrayLike, h: float) -> Array:
        """The forces [N] after ``h`` [s] more of the throttles ``currents`` (the backend's
        commands, in the curve's unit)."""
        u = np.clip(np.nan_to_num(np.asarray(currents, dtype=float)), -1.0, 1.0) * self.spin
        v = self.volts
        f = self.lag.step(np.array([self.curve.thrust(float(x), v) for x in u]), h)
        if self.battery is not None:
            self.battery.step(f, h)
        return f


def thruster_truth(allocator, vehicle: RovdConfig, act: ActuatorConfig) -> ThrusterTruth:
    """The truth for ``vehicle``'s thrusters: ``CurveThrusterTruth`` when they have thrust
    curves (ESCs), else the current-mode ``ThrusterTruth``.

    Raises:
        ValueError: curve thrusters without ``[actuators.t200]`` in the bench config.
    """
    if any(getattr(u, "curve", None) is not None for u in vehicle.thrusters.unit):
        if act.t200 is None:
            raise ValueError(
                "the vehicle's thrusters have thrust curves: the bench config needs "
                "[actuators.t200] (their true thrust)"
            )
        return CurveThrusterTruth(len(vehicle.thrusters.unit), act)
    return ThrusterTruth.of(allocator, act)
