"""Degraded gains: a DOF the estimator reports degraded flies the gains its degraded mode can.

A DOF whose state is still valid but fed by fewer sensors (``VehicleState.degraded``: x1, x2
on USBL fixes alone when the DVL loses bottom lock) is a different loop: its estimate follows
fixes at the remaining sensor's rate (1 Hz instead of the DVL's 5-15 Hz), and gains stable in
the normal loop can be outside the region of that one (``rovd.control.stability``: a spectral
radius above 1 per fix, the loop rings from fix to fix). With ``control.dof.<dof>.degraded``
(``DegradedGains``, checked in both loops by ``rovd.control.gain_region.require_inside``) the
core ramps kp, kd to the degraded set when the DOF becomes degraded and back to the configured
ones when it no longer is, each over ``degraded.ramp_s`` through the gain ramp
(``Commands.ramp_gains``: τ continuous). Without degraded gains nothing changes.

The schedule acts on the changes of the degraded set only: gains the operator sets in between
(``set_gains``) stand until the DOF's next change.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from rovd import DOFS

if TYPE_CHECKING:
    from rovd.control.commands import Commands


class GainSchedule:
    """Which gain set each DOF with degraded gains flies, and the switches between them.

    Args:
        commands: the core's commands (the config's gains and the ramps).
        events: where the switches are logged, (logging level, line).
    """

    LINKS: ClassVar[tuple[str, ...]] = ("commands", "events")

    def __init__(self, commands: Commands, events: list[tuple[int, str]]) -> None:
        self.commands = commands
        self.events = events
        self.degraded_in_use: dict[str, bool] = {
            d: False
            for d in DOFS
            if commands.cfg.control.dof[d].degraded is not None  # type: ignore[index]
        }

    def gain_set(self, dof: str) -> str:
        """``"degraded"`` or ``"normal"``: the set ``dof`` flies (or ramps to) now."""
        return "degraded" if self.degraded_in_use.get(dof, False) else "normal"

    def step(self, state: Any) -> None:
        """Switch the DOFs whose degradation changed (``state.degraded``: DOF -> why)."""
        if not self.degraded_in_use:
            return
        why: Mapping[str, str] = getattr(state, "degraded", None) or {}
        cfg = self.commands.cfg
        for dof, was in self.degraded_in_use.items():
            now_degraded = dof in why
            if now_degraded == was:
                continue
            self.degraded_in_use[dof] = now_degraded
            c = cfg.control.dof[dof]  # type: ignore[index]
            g = c.degraded
            kp, kd = (g.kp, g.kd) if now_degraded else (c.kp, c.kd)
            self.commands.ramp_gains(DOFS.index(dof), kp, kd, g.ramp_s)
            if now_degraded:
                line = (
                    f"{dof}: degraded gains kp {kp:g}, kd {kd:g} over {g.ramp_s:g} s ({why[dof]})"
                )
                self.events.append((logging.WARNING, line))
            else:
                line = f"{dof}: normal gains kp {kp:g}, kd {kd:g} again over {g.ramp_s:g} s"
                self.events.append((logging.INFO, line))
