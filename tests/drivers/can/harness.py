"""Bench harness for backend tests: emulator + backend + a recording bus on one virtual channel."""

from __future__ import annotations

import asyncio
import itertools
import time
from collections.abc import Callable

import can
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import make_bus

from rovd.config import ThrustersConfig

_ids = itertools.count()


def fresh_channel() -> str:
    """A virtual channel no other test uses (virtual buses are shared by channel name)."""
    return f"rovd-test-{next(_ids)}-{time.monotonic_ns()}"


def virtual_cfg(cfg: ThrustersConfig, channel: str, **can: object) -> ThrustersConfig:
    """``cfg`` on the in-process virtual bus ``channel``, with CAN settings overridden."""
    bus = cfg.can.model_copy(update={"interface": "virtual", "channel": channel, **can})
    return cfg.model_copy(update={"can": bus})


class FakeClock:
    """A monotonic clock the test moves by hand (read from several threads)."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


class Recorder:
    """A passive bus on the channel; keeps every frame seen, in order."""

    def __init__(self, channel: str):
        self.bus = make_bus("virtual", channel)
        self.frames: list[can.Message] = []

    def drain(self) -> list[can.Message]:
        while (m := self.bus.recv(timeout=0)) is not None:
            self.frames.append(m)
        return self.frames

    def setpoints(self, node: int) -> list[tuple[int, int]]:
        """Every RPDO1 (controlword, target per mille) sent to ``node``, in order."""
        cob = od.RPDO1_BASE + node
        return [
            od.PDO_FORMAT.unpack(bytes(m.data)) for m in self.drain() if m.arbitration_id == cob
        ]

    def close(self) -> None:
        self.bus.shutdown()


def wait_until(cond: Callable[[], bool], timeout: float = 5.0) -> bool:
    """Poll ``cond`` until true or ``timeout`` [s]: a bound on waiting, not an assertion."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.001)
    return True


def enable(backend, currents=None, timeout: float = 5.0) -> None:
    """Tick ``backend`` with ``enable=True`` (zero current unless given) until every drive is
    in operation, as the control loop does after a DOF is enabled."""
    currents = [0.0] * len(backend.nodes) if currents is None else currents

    def tick() -> bool:
        backend.send(currents)
        time.sleep(0.002)
        return backend.drive_state == "enabled"

    if not wait_until(tick, timeout):
        raise AssertionError(f"drives not enabled: {backend.faults(backend._clock())}")


async def async_wait_until(cond: Callable[[], bool], timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        await asyncio.sleep(0.001)
    return True
