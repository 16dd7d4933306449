"""The bench's ESCs: emulated VESCs on CAN whose duty cycle is the thruster's throttle.

``rovd.hil.vesc_emulator.VescEmulator`` keeps the protocol (SET_DUTY / SET_CURRENT in, STATUS
out); this wraps it with what the bench's loop asks of its drives: the command each one applies
now (the duty cycle in [-1, 1] for an ESC thruster, the curve's unit) and the stalls of its
timer (none measured here: the VESC emulator's thread keeps no such record).
"""

from __future__ import annotations

from .vesc_emulator import VescEmulator


class VescDrives:
    """VESCs with ids ``nodes`` on the bench's bus; ``applied_current`` is the applied duty."""

    def __init__(self, nodes: list[int], *, interface: str, channel: str):
        self.emu = VescEmulator(nodes, interface=interface, channel=channel, timeout=0.1)
        self.stalls: list[tuple[float, float]] = []

    def start(self) -> None:
        self.emu.start()

    def stop(self) -> None:
        self.emu.stop()

    def set_lost(self, node: int, lost: bool) -> None:
        self.emu.set_lost(node, lost)

    def applied_current(self, node: int) -> float:
        """The command node ``node`` applies: its duty cycle (throttle) when it has one."""
        duty = getattr(self.emu, "applied_duty", None)
        return duty(node) if duty is not None else self.emu.applied_current(node)
