"""The thruster-backend base owns the shared rules: the lifecycle, the checks and clip before a
setpoint goes out, heartbeat-loss bookkeeping; the loopback backend's ``applied`` contract."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Sequence
from types import SimpleNamespace

import pytest
from rovd.drivers.can import ThrusterBackend, ThrusterError, make_backend
from rovd.drivers.can.base import AmplifierStatus, StartupError
from rovd.drivers.can.loopback import LoopbackBackend

from .harness import FakeClock


class Bare(ThrusterBackend):
    """The least a protocol writes: bring-up, this tick's frames, release, and when a unit
    was heard. Everything else comes from the base."""

    def __init__(self, units, bus, *, fail_start: bool = False, clock=None):
        super().__init__(units, bus, clock=clock or FakeClock())
        self.fail_start = fail_start
        self.heard: dict[int, float] = {}
        self.released = 0
        self.frames: list[list[float]] = []

    async def _start(self) -> None:
        if self.fail_start:
            raise StartupError("node 2: no SDO answer")

    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        out = [
            self.clip(n, c) if enable else 0.0 for n, c in zip(self.nodes, currents, strict=True)
        ]
        self.frames.append(out)
        return out

    def _release(self) -> None:
        self.released += 1

    def zero(self) -> None:
        self.frames.append([0.0] * len(self.nodes))

    def status(self) -> list[AmplifierStatus]:
        return []

    def last_heard(self, node: int) -> float | None:
        return self.heard.get(node)


def units(*limits: float) -> list[SimpleNamespace]:
    return [
        SimpleNamespace(node_id=i + 1, current_limit=lim, rated_current=10.0)
        for i, lim in enumerate(limits)
    ]


BUS = SimpleNamespace(heartbeat_period=0.05)


def test_start_once_and_stop_idempotent() -> None:
    b = Bare(units(5.0, 5.0), BUS)
    with pytest.raises(ThrusterError, match="not started"):
        b.send([1.0, 1.0])
    asyncio.run(b.start())
    assert b.started
    with pytest.raises(ThrusterError, match="called once"):
        asyncio.run(b.start())
    asyncio.run(b.stop())
    asyncio.run(b.stop())
    b.close()
    assert b.released == 1 and not b.started
    with pytest.raises(ThrusterError, match="called once"):
        asyncio.run(b.start())  # a stopped backend stays stopped
    with pytest.raises(ThrusterError, match="not started"):
        b.send([1.0, 1.0])


def test_failed_bring_up_closes_the_backend() -> None:
    b = Bare(units(5.0), BUS, fail_start=True)
    with pytest.raises(StartupError, match="node 2"):
        asyncio.run(b.start())
    assert b.released == 1 and not b.started
    with pytest.raises(ThrusterError):
        asyncio.run(b.start())


def test_bad_setpoints_reach_no_protocol() -> None:
    b = Bare(units(5.0, 5.0), BUS)
    asyncio.run(b.start())
    for bad in ([1.0], [1.0, math.nan], [math.inf, 0.0]):
        with pytest.raises(ValueError):
            b.send(bad)
    assert b.frames == []
    assert b.send([7.0, -9.0]) == [5.0, -5.0]  # the clip to each unit's limit


def test_loss_is_three_heartbeat_periods_after_last_heard() -> None:
    clock = FakeClock(10.0)
    b = Bare(units(5.0, 5.0, 5.0), BUS, clock=clock)
    b.heard = {1: 10.0, 2: 10.0 - 0.149}
    assert b.lost_after == pytest.approx(0.15)
    assert b.lost(10.0) == [3]  # never heard
    assert b.lost(10.002) == [2, 3]
    assert b.heartbeat_age(3, 10.0) == math.inf
    assert b.faults(10.002) == ["amplifier 2: lost", "amplifier 3: lost"]


def test_no_units_is_refused() -> None:
    with pytest.raises(ValueError, match="no amplifiers configured"):
        Bare([], BUS)


def test_loopback_applied_is_what_it_commanded(thr_cfg) -> None:
    cfg = thr_cfg.model_copy(update={"backend": "loopback"})
    b = make_backend(cfg)
    assert isinstance(b, LoopbackBackend)
    n = len(cfg.unit)
    limits = [u.current_limit for u in cfg.unit]
    assert b.applied == (0.0,) * n
    asyncio.run(b.start())
    want = [0.5 * lim for lim in limits]
    assert b.send(want) == tuple(want) and b.applied == tuple(want)
    over = [2.0 * lim for lim in limits]
    assert b.send(over) == tuple(limits)  # clipped like a real backend's
    with pytest.raises(ValueError):
        b.send([math.nan] * n)
    assert b.applied == tuple(limits)  # a refused setpoint changes nothing
    assert b.send(want, enable=False) == (0.0,) * n and b.applied == (0.0,) * n
    b.send(want)
    b.zero()
    assert b.applied == (0.0,) * n
    b.send(want)
    assert [s.current for s in b.status()] == want and b.lost(0.0) == []
    asyncio.run(b.stop())
    assert b.applied == (0.0,) * n and b.sent == 5  # the refused one not counted
