"""The bench's ESCs: emulated VESCs on CAN whose duty cycle is the thruster's throttle.

``rovd.hil.vesc_emulator.VescEmulator`` keeps the protocol (SET_DUTY / SET_CURRENT in, STATUS
out); this wraps it with what the bench's loop asks of its drives: the command each one applies
now (the duty cycle in [-1, 1] for an ESC thruster, the curve's unit) and the stalls of its
timer (none measured here: the VESC emulator's thread keeps no such record).
"""

from __future__ import annotations

from .vesc_emulator import VescEmulator


class VescDrives:
    """VESCs with ids ``nodes`` on the bench's bus; ``applied_current`` is what each applies in
    the vehicle's command unit: the duty cycle when ``duty`` (ESC thrusters with curves), else
    the current [A]."""

    def __init__(self, nodes: list[int], *, interface: str, channel: str, duty: bool):
        self.emu = VescEmulator(nodes, interface=interface, channel=channel, timeout=0.1)
        self.duty = duty
        self.stalls: list[tuple[float, float]] = []
        self._lost: set[int] = set()

    def start(self) -> None:
        self.emu.start()

    def stop(self) -> None:
        self.emu.stop()

    def set_lost(self, node: int, lost: bool) -> None:
        (self._lost.add if lost else self._lost.discard)(node)
        self.emu.set_lost(node, lost)

    def state(self, node: int) -> str:
        """What the fault campaign asks of a CiA 402 drive: whether it would apply a command.
        A VESC has no state machine: one that is on the bus applies what it is sent."""
        return "LOST" if node in self._lost else "OPERATION ENABLED"

    def nmt_state(self, node: int) -> str:
        """A VESC has no NMT: one on the bus is always operational."""
        return "LOST" if node in self._lost else "OPERATIONAL"

    def timeouts(self, node: int) -> int:
        """How often its command timeout zeroed it."""
        return self.emu.timeouts(node)

    def applied_current(self, node: int) -> float:
        """The command node ``node`` applies: its duty cycle (throttle) or its current [A]."""
        return self.emu.applied_duty(node) if self.duty else self.emu.applied_current(node)
