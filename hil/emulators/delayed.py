"""A frame sent some time after the moment it measures (acoustic travel, processing)."""

from __future__ import annotations

import collections

from ..emulator_base import Emulator, Truth
from .epoch import EPOCH


class DelayedEmulator(Emulator):
    """An ``Emulator`` whose frames leave ``latency`` [s] after their sample (``encode`` may set
    ``self.latency`` per frame: the USBL's varies); frames keep their order."""

    latency = 0.0

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._late: collections.deque[tuple[float, bytes]] = collections.deque()
        self.epoch = EPOCH  # [s] Unix time of bench time 0; the real-time bench resets it

    def poll(self, truth: Truth) -> bytes:
        """As ``Emulator.poll``, each frame held back by its latency."""
        data = super().poll(truth)
        if data:
            due = truth.t + self.latency
            if self._late:  # a frame never overtakes the one before it
                due = max(due, self._late[-1][0])
            self._late.append((due, data))
        out = b""
        while self._late and self._late[0][0] <= truth.t + 1e-9:
            out += self._late.popleft()[1]
        return out
