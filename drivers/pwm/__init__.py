"""ESCs driven by Linux sysfs PWM: the thruster backend ``pwm`` (HARDWARE_PROTOCOLS.md §9.4).

:mod:`.backend` (:class:`~.backend.PwmBackend`, behind the same
:class:`~rovd.drivers.can.base.ThrusterBackend` seam as the CAN backends), :mod:`.pulse`
(throttle to pulse width), :mod:`.sysfs` (the chip's files), :mod:`.setup` (a channel
configured in an order the kernel takes), :mod:`.guard` (the process that writes neutral when
rovd's ends), :mod:`.emulator` (a chip with the kernel's rules over plain files, for tests).
The backend loads through ``rovd.drivers.can.factory`` (``[thrusters] backend = "pwm"``).
"""

from .backend import FEEDBACK, PwmBackend, PwmParams
from .pulse import PulseParams, PulseShape
from .sysfs import PwmChip, SysfsFiles

__all__ = [
    "FEEDBACK",
    "PulseParams",
    "PulseShape",
    "PwmBackend",
    "PwmChip",
    "PwmParams",
    "SysfsFiles",
]
