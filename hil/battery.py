"""The vehicle's battery as the bench's truth: a voltage that falls with the charge drawn.

A Thevenin cell without its RC branch: the terminal voltage is the open-circuit voltage of the
state of charge less the drop over the internal resistance, ``V = n_cells OCV(soc) - R I``,
and the charge falls with the current drawn, ``d soc/dt = -I / (3600 C)`` (C in A h). The
current is the electronics' constant hotel load plus each thruster's, from its thrust by
momentum theory: the ideal power of a propeller giving thrust ``f`` is
``f^1.5 / sqrt(2 rho A)``, so at a given efficiency the current grows as ``|f|^1.5``,
``I_j = I_max (|f_j| / F_max)^1.5`` with ``I_max`` the current at full forward thrust
``F_max`` (both from the thruster's published data at the table's voltage). The bench's
step is short (5 ms) against the battery's time constants, so the current of the previous
step sets this step's voltage (no algebraic loop).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .config import BatteryConfig


class Battery:
    """``voltage`` [V] now; ``step(thrust, h)`` draws the thrusters' current for ``h`` [s]."""

    def __init__(self, cfg: BatteryConfig, f_max: float, i_max: float):
        self.cfg = cfg
        self.soc = cfg.soc0
        self.f_max = f_max
        self.i_max = i_max
        self.current = cfg.hotel_current_a
        self.drawn_ah = 0.0

    def ocv(self, soc: float | None = None) -> float:
        """Open-circuit voltage [V] of the pack at ``soc`` (default: now)."""
        s = self.soc if soc is None else soc
        c = self.cfg
        return c.cells * float(np.interp(s, c.soc_points, c.ocv_per_cell))

    @property
    def voltage(self) -> float:
        """Terminal voltage [V] under the present current."""
        return self.ocv() - self.cfg.r_internal_ohm * self.current

    def thruster_current(self, thrust: ArrayLike) -> float:
        """The thrusters' summed current [A] for forces ``thrust`` [N] (momentum theory)."""
        f = np.abs(np.asarray(thrust, dtype=float))
        return float(self.i_max * np.sum((f / self.f_max) ** 1.5))

    def step(self, thrust: ArrayLike, h: float) -> None:
        """Draw the hotel load and the thrusters' current at forces ``thrust`` for ``h`` [s]."""
        self.current = self.cfg.hotel_current_a + self.thruster_current(thrust)
        ah = self.current * h / 3600.0
        self.drawn_ah += ah
        self.soc = max(0.0, self.soc - ah / self.cfg.capacity_ah)
