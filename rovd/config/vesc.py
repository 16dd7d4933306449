"""``[thrusters.vesc]``: what the VESC backend's setpoint is (HARDWARE_PROTOCOLS.md §5.2).

command: ``current`` (default): SET_CURRENT, the setpoint is a current [A], the paper's
current-mode amplifier (§IV, ``f = k_t i``); ``duty``: SET_DUTY, the setpoint is a duty cycle in
[−1, 1], i.e. an ESC's throttle, for thrusters with a thrust curve of the throttle (every unit's
``current_limit`` then at most 1; the bench uses it to stand in for PWM-driven ESCs over CAN).
"""

from __future__ import annotations

from typing import Literal

from rovd.config.base import StrictModel


class VescConfig(StrictModel):
    """The VESC backend's command kind (see the module docstring)."""

    command: Literal["current", "duty"] = "current"
