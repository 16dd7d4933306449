"""The tick's allocation stage: τ as applied, allocated to currents, its failsafes on the way.

τ as applied is the control law's in an enabled DOF and a safe state's open-loop force in a
DOF flown open loop (``rovd.control.safe_actions``), else zero. Allocation
(``rovd.control.allocation``) turns it into the thrusters' currents; where that saturates a DOF
that adapted on this tick, the update is taken back and τ recomputed and allocated again with
the held estimates, so the freeze acts on the tick that saturated (the error then holds what the
missing force did, and adapting on it would blame the parameters for the actuators' limit).
A non-finite force, an allocation that fails or refuses the force, or a non-finite current is
failsafe 4 (``rovd.control.supervisor``): fault, zero current.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rovd.control.commands import Allocating, Commands
from rovd.control.controllers import ControlOutput
from rovd.control.saturation import SaturationWatch
from rovd.control.supervisor import Supervisor

Array = NDArray[np.float64]


class ForceAllocation:
    """The allocation stage of the core's tick; no state of its own."""

    def __init__(
        self,
        allocator: Allocating,
        commands: Commands,
        supervisor: Supervisor,
        saturation: SaturationWatch,
    ):
        self.allocator = allocator
        self.commands = commands
        self.supervisor = supervisor
        self.saturation = saturation
        self.zero_currents = np.zeros(allocator.n)

    def allocate(
        self, out: ControlOutput, freeze: list[bool]
    ) -> tuple[ControlOutput, Array, Array, NDArray[np.bool_]]:
        """The enabled DOFs' τ in ``out`` allocated to currents, a saturated DOF's adaptation
        taken back unless ``freeze`` held it already. Returns the (possibly recomputed)
        output, τ, the currents and the saturated DOFs; zero currents on a fault. A DOF flown
        open loop by a safe state is never flagged saturated: there is no law to tell."""
        enabled = self.commands.enabled.tolist()
        tau_list = self._tau_applied(out, enabled)
        tau = np.array(tau_list)
        currents = self.zero_currents
        if not self.supervisor.mode.thrusting:
            return out, tau, currents, np.zeros(4, dtype=bool)
        if not all(map(math.isfinite, tau_list)):
            self.supervisor.fault("non-finite force: " + np.array2string(tau))
            return out, tau, currents, np.zeros(4, dtype=bool)
        sat = [False] * 4
        alloc = self._allocate(tau)
        if alloc is not None:
            sat = [s and on for s, on in zip(alloc.saturated.tolist(), enabled, strict=True)]
            if any(sat):  # the usual tick saturates nothing: no undo to work out
                controller = self.commands.controller
                adaptive = controller.adaptive.tolist()
                freeze_on = self.saturation.freeze_on.tolist()
                undo = [
                    saturated and not frozen and adapts and freezes
                    for saturated, frozen, adapts, freezes in zip(
                        sat, freeze, adaptive, freeze_on, strict=True
                    )
                ]
                if any(undo):
                    out = controller.undo_adaptation(np.array(undo))
                    tau_list = self._tau_applied(out, enabled)
                    tau = np.array(tau_list)
                    alloc = self._allocate(tau)
                    if alloc is not None:
                        again = alloc.saturated.tolist()
                        sat = [
                            first or (second and on)
                            for first, second, on in zip(sat, again, enabled, strict=True)
                        ]
            if alloc is not None:
                currents = alloc.currents
        return out, tau, currents, np.array(sat, dtype=bool)

    def _tau_applied(self, out: ControlOutput, enabled: list[bool]) -> list[float]:
        """τ as applied: the law's in an enabled DOF, a safe state's open-loop force, else 0."""
        open_loop = self.supervisor.actions.open_loop
        return [
            (law_tau if on else 0.0) if force is None else force
            for law_tau, on, force in zip(out.tau.tolist(), enabled, open_loop, strict=True)
        ]

    def _allocate(self, tau: Array) -> Any:
        """The allocation of ``tau``, or None after a fault when it has no usable currents."""
        try:
            alloc = self.allocator.allocate(tau)
        except Exception as e:  # a broken allocation must end in zero current, not a crash
            self.supervisor.fault(f"allocation failed: {e!r}")
            return None
        if not getattr(alloc, "valid", True):
            self.supervisor.fault("allocation refused the force " + np.array2string(tau))
            return None
        if not all(map(math.isfinite, alloc.currents.tolist())):
            self.supervisor.fault("non-finite current from allocation")
            return None
        return alloc
