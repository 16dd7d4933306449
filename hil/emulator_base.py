"""What every sensor emulator is: its port (a pseudo-terminal), the truth it samples, and the
base class that paces its frames and applies the configured faults (``rovd.hil.sensors`` has
the JHUROV's four, ``rovd.hil.emulators`` the second vehicle's; both build on this).

Faults as a stuck instrument shows them: ``frozen`` repeats the last frame bit for bit (a unit
whose output register stopped updating, or a bridge re-sending its buffer); ``stall`` holds the
frames due back and sends them all at once when it ends (a blocked USB adapter or bridge
flushing its backlog).
"""

from __future__ import annotations

import contextlib
import math
import os
import tty
from dataclasses import dataclass

import numpy as np

from .config import Fault


class PtyPort:
    """A pseudo-terminal pair: the bench holds the master, the daemon opens ``name``.

    The slave end stays open here too, so the line does not hang up when the daemon closes and
    reopens it; writes that find the buffer full are dropped and counted, like a UART overrun.
    """

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # bytes through untouched: no echo, no CR/LF translation
        os.set_blocking(self.master, False)
        self.name = os.ttyname(self.slave)
        self.dropped = 0
        self.written = 0

    def write(self, data: bytes) -> None:
        if not data:
            return
        try:
            n = os.write(self.master, data)
        except (BlockingIOError, OSError):
            n = 0
        self.written += n
        self.dropped += len(data) - n

    def read(self) -> bytes:
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


@dataclass
class Truth:
    """What the emulators sample: world position/attitude and body velocity at bench time t."""

    t: float
    eta: np.ndarray  # x, y, z (depth), psi
    nu: np.ndarray
    volts: float = math.nan  # the supply's true voltage [V] (NaN: the bench has no battery)


class Emulator:
    """Base: emits every ``1/rate_hz`` seconds of bench time; faults by kind from the config.

    ``poll`` returns the bytes due (the real-time bench writes them to a pty, the lock-step run
    feeds them straight into the daemon's driver); ``service`` answers what the host wrote.
    """

    name = ""

    def __init__(self, rate_hz: float, faults: list[Fault], rng: np.random.Generator):
        self.period = 1.0 / rate_hz
        self.next_t = 0.0
        self.faults = [f for f in faults if f.sensor == self.name]
        self.rng = rng
        self._last = b""
        self._backlog: list[bytes] = []
        self._next_garbage = 0.0
        self.frames = 0

    def _active(self, kind: str, t: float) -> Fault | None:
        return next((f for f in self.faults if f.kind == kind and f.active(t)), None)

    def offset(self, t: float, axis: str | None = None) -> float:
        """The sum of the ``offset`` faults active at ``t`` (on ``axis``, for the SHARPS), in
        the fault's unit (``hil.config.Fault``)."""
        return sum(
            f.offset
            for f in self.faults
            if f.kind == "offset" and f.active(t) and (axis is None or f.axis == axis)
        )

    def shifted(self, t: float, x: float, y: float, z: float) -> tuple[float, float, float]:
        """A position [m] moved by the ``offset`` faults active at ``t`` on each axis."""
        return x + self.offset(t, "x"), y + self.offset(t, "y"), z + self.offset(t, "z")

    def encode(self, truth: Truth) -> bytes:  # pragma: no cover - abstract
        raise NotImplementedError

    def frozen_frame(self) -> bytes:
        """The frame a stuck instrument sends: the last one again, bit for bit."""
        return self._last

    def poll(self, truth: Truth) -> bytes:
        """The bytes due at ``truth.t`` (call on the bench's grid), faults applied."""
        t = truth.t
        out = b""
        g = self._active("garbage", t)
        if g is not None and t >= self._next_garbage:
            out += bytes(self.rng.integers(0, 256, int(self.rng.integers(1, 40))))
            self._next_garbage = t + 1.0 / g.rate_hz
        if t + 1e-9 < self.next_t:
            return out
        self.next_t += self.period
        if self._active("dropout", t) is not None:
            return out
        if self._active("frozen", t) is not None and self._last:
            frame = self.frozen_frame()
        else:
            frame = self._last = self.encode(truth)
        self.frames += 1
        if self._active("stall", t) is not None:
            self._backlog.append(frame)
            return out
        if self._backlog:  # the stall ended: its backlog arrives in one burst, oldest first
            frame = b"".join(self._backlog) + frame
            self._backlog = []
        return out + frame

    def service(self, data: bytes) -> bytes:
        """The reply to what the daemon wrote (only the depth sensor talks back)."""
        return b""

    def start_streaming(self) -> None:
        """Stream from now on without waiting for the host's start-up commands (a run that hands
        bytes over without a serial line). Only the depth sensor waits for any: the others
        stream from power-up, so this does nothing for them."""
