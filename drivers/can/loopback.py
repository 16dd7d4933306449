"""The loopback twin of a thruster backend: currents in, currents held for whoever reads them.

No bus: ``send`` validates like a real backend (same ``check_currents``) and keeps the setpoint
in :attr:`currents`, which the lock-step bench applies to its plant. Used where the CAN
transport is not under test (lock-step experiments faster than real time, unit tests).
"""

from __future__ import annotations

from collections.abc import Sequence

from .base import (
    AmplifierParams,
    AmplifierStatus,
    BusParams,
    ThrusterBackend,
    ThrusterError,
    check_currents,
)


class LoopbackBackend(ThrusterBackend):
    """Every amplifier always healthy; ``currents`` [A] is the last setpoint sent."""

    def __init__(self, units: Sequence[AmplifierParams], bus: BusParams | None = None, **_: object):
        super().__init__()
        self.nodes = [u.node_id for u in units]
        self.currents = [0.0] * len(self.nodes)
        self.sent = 0
        self.started = False

    async def start(self) -> None:
        self.started = True

    def send(self, currents: Sequence[float], enable: bool = True) -> Sequence[float]:
        if not self.started:
            raise ThrusterError("not started")
        check_currents(currents, len(self.nodes))
        self.currents = [float(c) for c in currents] if enable else [0.0] * len(self.nodes)
        self.sent += 1
        return self.currents

    def zero(self) -> None:
        self.currents = [0.0] * len(self.nodes)

    def status(self) -> list[AmplifierStatus]:
        return [
            AmplifierStatus(n, 0x27, "OPERATION ENABLED", c, 0.0, False, False, "OPERATIONAL")
            for n, c in zip(self.nodes, self.currents, strict=True)
        ]

    def lost(self, now: float) -> list[int]:
        return []

    async def stop(self) -> None:
        self.zero()
        self.started = False
