"""What saturation does to a DOF: adaptation held after it, and the clock of the failsafe.

Right after a DOF saturated its tracking error still holds what the missing force did, and
adapting on it would blame the parameters for the actuators' limit: a DOF set to
``freeze_on_saturation`` holds its estimates for ``adapt_hold_s`` after each saturated tick. A
DOF saturated without a break for longer than ``daemon.envelope.max_saturated_s`` cannot follow
its reference: the supervisor's ``saturation`` failsafe (``rovd.control.supervisor``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.config import RovdConfig


def adapt_hold_time(cfg: RovdConfig, dof: str) -> float:
    """``control.dof.<dof>.adapt_hold_s``, or 2 m/kd: the e-folding time of the envelope of
    the PD error dynamics m e'' + kd e' + kp e = 0 (eq. 8 on the model of eq. 3)."""
    c = cfg.control.dof[dof]  # type: ignore[index]
    if c.adapt_hold_s is not None:
        return c.adapt_hold_s
    return 2.0 * cfg.vehicle.model[dof].m / c.kd  # type: ignore[index, operator]


class SaturationWatch:
    """Per DOF: until when adaptation is held, and since when it has been saturated."""

    LINKS: ClassVar[tuple[str, ...]] = ()  # every attribute is its state (for a checkpoint)

    def __init__(self, cfg: RovdConfig):
        # The gains' hold times as configured at the start (a gain changed later keeps them).
        self.hold_s = np.array([adapt_hold_time(cfg, dof) for dof in DOFS])
        self.freeze_on = np.array([cfg.control.dof[d].freeze_on_saturation for d in DOFS])  # type: ignore[index]
        self.max_saturated_s = cfg.daemon.envelope.max_saturated_s
        self.hold_until = np.full(4, -np.inf)  # adaptation held before this time [s]
        self.since = np.full(4, np.inf)  # saturated without a break since [s]; inf: not
        self.all_clear = True  # ``since`` is all inf

    def restart(self, i: int) -> None:
        """DOF ``i``'s saturation clock starts over (it is flown differently from now)."""
        self.since[i] = np.inf

    def restart_all(self) -> None:
        """Every DOF's saturation clock starts over."""
        self.since = np.full(4, np.inf)
        self.all_clear = True

    def update(self, now: float, saturated: NDArray[np.bool_]) -> tuple[int, str] | None:
        """This tick's saturated DOFs: adaptation held after each, the clocks run or stop.
        Returns the first DOF saturated for longer than ``max_saturated_s`` and why, or None."""
        sat = saturated.tolist()
        if any(sat):
            for i in np.flatnonzero(saturated & self.freeze_on):
                self.hold_until[i] = now + self.hold_s[i]
            self.since = np.where(saturated, np.minimum(self.since, now), np.inf)
        elif not self.all_clear:  # nothing saturated: every clock stops (the usual tick)
            self.since = np.full(4, np.inf)
        self.all_clear = not any(sat)
        limit = self.max_saturated_s
        if limit is not None and not self.all_clear:
            long = np.flatnonzero(now - self.since > limit)
            if long.size:
                i = int(long[0])
                return i, f"{DOFS[i]} saturated for {now - self.since[i]:.1f} s > {limit:g} s"
        return None
