"""The loopback twin of a thruster backend: currents in, currents held for whoever applies them.

No bus: ``send`` validates and clips like a real backend (the base's checks and
``current_limit`` clip) and keeps what it commanded. Used where the CAN transport is not under
test (lock-step experiments faster than real time, unit tests).

The contract for whoever stands in for the amplifiers (the lock-step bench's plant):
:attr:`LoopbackBackend.applied` is the current [A] each amplifier is driving now, in
configuration order: what the last :meth:`~LoopbackBackend.send` returned, and zeros before the
first send, while disabled, after :meth:`~LoopbackBackend.zero` and after stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from .base import AmplifierParams, AmplifierStatus, BusParams, ThrusterBackend


class LoopbackBackend(ThrusterBackend):
    """Every amplifier always healthy; :attr:`applied` [A] is what it was last commanded."""

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(units, bus, clock=clock)
        self._applied = tuple(self._zeros)
        #: How many setpoint vectors :meth:`send` accepted.
        self.sent = 0

    @property
    def applied(self) -> tuple[float, ...]:
        """The current [A] each amplifier drives now, in configuration order (see the module
        docstring): the plant applies these."""
        return self._applied

    async def _start(self) -> None:
        return None

    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        if enable:
            self._applied = tuple(
                self.clip(n, float(c)) for n, c in zip(self.nodes, currents, strict=True)
            )
        else:
            self._applied = tuple(self._zeros)
        self.sent += 1
        return self._applied

    def zero(self) -> None:
        self._applied = tuple(self._zeros)

    def status(self) -> list[AmplifierStatus]:
        return [
            AmplifierStatus(n, 0x27, "OPERATION ENABLED", c, 0.0, False, False, "OPERATIONAL")
            for n, c in zip(self.nodes, self._applied, strict=True)
        ]

    def lost(self, now: float) -> list[int]:
        """None: there is no bus to lose an amplifier on."""
        return []

    def _release(self) -> None:
        self.zero()
