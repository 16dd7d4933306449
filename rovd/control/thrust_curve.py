"""A thruster's measured thrust curve with supply-voltage compensation (paper §IV generalised).

The paper's static thrust model (§IV) is linear, ``f = k_t i_c``: true of a thruster on a
current-mode amplifier. A thruster on an ESC is driven by a throttle ``u`` and its thrust is a
measured curve: Blue Robotics publishes the T200's as thrust against PWM pulse width at several
supply voltages, roughly quadratic in the pulse offset, flat (zero) in a dead band around
neutral and strongly voltage dependent (HARDWARE_PROTOCOLS.md §9.4). Here a curve is a table
``(u_k, F_k)`` at the supply voltage ``V_ref`` it was measured at (``[thrusters.unit.curve]``;
what a valid table is: ``rovd.config.thrusters.check_curve_table``), and

    F_ref(u) = F_k + w (F_{k+1} − F_k),  w = (u − u_k) / (u_{k+1} − u_k),  u_k ≤ u < u_{k+1},

piecewise linear, exact at the table points (there ``w`` = 0) and held at the table's ends
beyond them.

Voltage compensation. At a fixed throttle the thrust grows with the supply voltage ``V`` as a
power law,

    F(u, V) = F_ref(u) · (V / V_ref)^γ,

which keeps the curve's shape and its dead band (a throttle that does not turn the propeller at
one voltage does not at another) and is one number to identify. γ for the T200 from Blue
Robotics' published maxima (§9.4): forwards 3.7 kgf at 12 V and 5.25 kgf at 16 V give
``γ_fwd = ln(5.25 / 3.7) / ln(16 / 12) = 1.216``; in reverse 2.9 and 4.1 kgf give
``γ_rev = ln(4.1 / 2.9) / ln(16 / 12) = 1.204``. The two agree to 1 %, so one exponent serves
both directions: their mean, ``γ = 1.210`` (``rovd.config.thrusters.T200_VOLTAGE_EXPONENT``),
which reproduces the four published maxima within 0.3 % (5.24 / 4.11 kgf at 16 V from 12 V).
An ideal propeller at fixed advance ratio would give γ = 2 (thrust ∝ rpm², rpm ∝ V); the T200's
smaller exponent is the motor's and ESC's losses growing with the current.

The inverse ``u(F, V)`` solves ``F_ref(u) = F / (V / V_ref)^γ`` on the segment that holds it:
zero thrust is the neutral command 0 (in the dead band every command gives 0: neutral is the one
that stops the propeller); a small non-zero thrust lands on the segment that leaves the dead band
on its side, i.e. the first command outside the dead band plus the interpolation (a thrust
asked is never answered by a command that gives none); a thrust beyond the table's end is
clipped to the end's command. Outside the dead band the inverse undoes the forward map exactly
up to rounding, and both are monotone.

Plain floats and ``bisect``: the allocator calls the inverse for every thruster on every tick.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

from rovd.config.thrusters import T200_VOLTAGE_EXPONENT, ThrustCurveConfig, check_curve_table


class ThrustCurve:
    """Thrust [N] against command at supply voltage ``volts`` [V], and its inverse.

    Args:
        command: the table's commands, increasing (an ESC's throttle in [-1, 1]).
        thrust: the thrust [N] at each command (non-decreasing, 0 in the dead band).
        voltage: the supply voltage [V] the table was measured at (``V_ref``).
        voltage_exponent: γ of ``F ∝ (V / V_ref)^γ`` (default the T200's, see the module).

    Raises:
        ValueError: the table is not a valid thrust curve (the message says which rule), the
            voltage is not positive and finite, or γ is negative or not finite.
    """

    def __init__(
        self,
        command: Sequence[float],
        thrust: Sequence[float],
        voltage: float,
        voltage_exponent: float = T200_VOLTAGE_EXPONENT,
    ) -> None:
        check_curve_table(command, thrust)
        if not (math.isfinite(voltage) and voltage > 0.0):
            raise ValueError(f"the table's voltage must be positive and finite, got {voltage!r}")
        if not (math.isfinite(voltage_exponent) and voltage_exponent >= 0.0):
            raise ValueError(f"voltage_exponent must be >= 0 and finite, got {voltage_exponent!r}")
        self._u = [float(v) for v in command]
        self._f = [float(v) for v in thrust]
        self.voltage = float(voltage)
        self.voltage_exponent = float(voltage_exponent)

    @classmethod
    def of(cls, cfg: ThrustCurveConfig) -> ThrustCurve:
        """The curve of a ``[thrusters.unit.curve]`` table."""
        return cls(cfg.command, cfg.thrust, cfg.voltage, cfg.voltage_exponent)

    @property
    def commands(self) -> tuple[float, ...]:
        """The table's commands."""
        return tuple(self._u)

    @property
    def thrusts(self) -> tuple[float, ...]:
        """The table's thrusts [N] at its voltage."""
        return tuple(self._f)

    def gain(self, volts: float | None) -> float:
        """``(V / V_ref)^γ``: the thrust at ``volts`` per thrust at the table's voltage (1 for
        None, the table's voltage).

        Raises:
            ValueError: ``volts`` is not positive and finite.
        """
        if volts is None:
            return 1.0
        if not (math.isfinite(volts) and volts > 0.0):
            raise ValueError(f"supply voltage must be positive and finite, got {volts!r}")
        return (volts / self.voltage) ** self.voltage_exponent

    def thrust(self, command: float, volts: float | None = None) -> float:
        """Thrust [N] of ``command`` at supply ``volts`` (None: the table's voltage); a command
        beyond the table's ends gives the end's thrust."""
        return self.thrust_ref(command) * self.gain(volts)

    def command(self, thrust: float, volts: float | None = None) -> float:
        """The command that gives ``thrust`` [N] at supply ``volts`` (None: the table's): 0 for
        0, clipped to the table's end command beyond its reach (see the module)."""
        return self.command_ref(thrust / self.gain(volts))

    def f_max(self, volts: float | None = None) -> float:
        """Largest forward thrust [N] at ``volts``: the table's last thrust, compensated."""
        return self._f[-1] * self.gain(volts)

    def f_min(self, volts: float | None = None) -> float:
        """Largest reverse thrust [N] at ``volts``, a negative number."""
        return self._f[0] * self.gain(volts)

    def thrust_ref(self, command: float) -> float:
        """``F_ref(u)``: the table interpolated at ``command``, at the table's voltage."""
        u, f = self._u, self._f
        if command <= u[0]:
            return f[0]
        if command >= u[-1]:
            return f[-1]
        k = bisect.bisect_right(u, command)  # u[k-1] <= command < u[k]: at a point, w = 0
        w = (command - u[k - 1]) / (u[k] - u[k - 1])
        return _between(f[k - 1], f[k], w)

    def command_ref(self, thrust: float) -> float:
        """The inverse of :meth:`thrust_ref`: the command giving ``thrust`` [N] at the table's
        voltage (0 for 0 and for NaN, which never reaches an amplifier as anything else)."""
        u, f = self._u, self._f
        if thrust > 0.0:
            if thrust >= f[-1]:
                return u[-1]
            k = bisect.bisect_left(f, thrust)  # f[k-1] < thrust <= f[k]
            if thrust == f[k]:  # w would be 1, and u[k-1] + (u[k] - u[k-1]) may miss u[k]
                return u[k]
        elif thrust < 0.0:
            if thrust <= f[0]:
                return u[0]
            k = bisect.bisect_right(f, thrust)  # f[k-1] <= thrust < f[k]: at a point, w = 0
        else:
            return 0.0
        w = (thrust - f[k - 1]) / (f[k] - f[k - 1])
        return _between(u[k - 1], u[k], w)

    def __repr__(self) -> str:
        return (
            f"ThrustCurve({len(self._u)} points, {self._f[0]:g}..{self._f[-1]:g} N at "
            f"{self.voltage:g} V, gamma {self.voltage_exponent:g})"
        )


def _between(a: float, b: float, w: float) -> float:
    """``a + w (b − a)`` for ``0 ≤ w < 1``, ``a < b``: exactly ``a`` at ``w = 0``, never past
    ``b`` (rounding could put it an ulp beyond), and monotone in ``w`` (each step rounds
    monotonically), so the curve and its inverse stay monotone across segment ends."""
    return min(a + w * (b - a), b)
