"""The VESC backend against emulated VESC controllers on a ``virtual`` bus."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

import can
import pytest
from rovd.drivers.can import StartupError, make_backend
from rovd.drivers.can.vesc import (
    CMD_SET_CURRENT,
    decode_status,
    encode_set_current,
    vesc_id,
)
from rovd.hil.vesc_emulator import VescEmulator

from rovd.config import ThrustersConfig

from .harness import FakeClock, fresh_channel, virtual_cfg, wait_until

IDS = [1, 2, 3, 4, 5]


def test_encoding_matches_the_reference_example():
    # HARDWARE_PROTOCOLS §5.2: 51 A to VESC 23 = id 0x0117, data 00 00 C7 38
    assert vesc_id(CMD_SET_CURRENT, 23) == 0x0117
    assert encode_set_current(51.0) == bytes.fromhex("0000C738")
    assert encode_set_current(-1.5) == (-1500).to_bytes(4, "big", signed=True)
    assert decode_status(bytes.fromhex("000003E8FF9C01F4")) == (1000, -10.0, 0.5)


def vesc_rig(thr_cfg, configure: Callable[[ThrustersConfig], ThrustersConfig]):
    """A fixture's body: ``configure`` of the thrusters on a fresh virtual bus, emulated VESCs
    ``IDS`` on it and a recorder bus; yields (config, emulator, recorder), stops them after."""
    channel = fresh_channel()
    cfg = configure(virtual_cfg(thr_cfg, channel, heartbeat_period=0.02, startup_timeout=2.0))
    emu = VescEmulator(IDS, channel=channel, status_period=0.02, timeout=0.1)
    rec = can.Bus(interface="virtual", channel=channel)
    emu.start()
    yield cfg, emu, rec
    emu.stop()
    rec.shutdown()


@pytest.fixture
def vrig(thr_cfg):
    yield from vesc_rig(thr_cfg, lambda cfg: cfg.model_copy(update={"backend": "vesc"}))


def last_setpoints(rec) -> dict[int, int]:
    """Last SET_CURRENT [mA] per controller id among every frame the recorder saw."""
    last = {}
    while (m := rec.recv(timeout=0)) is not None:
        if m.is_extended_id and m.arbitration_id >> 8 == CMD_SET_CURRENT:
            last[m.arbitration_id & 0xFF] = int.from_bytes(m.data[:4], "big", signed=True)
    return last


def test_vesc_setpoints_status_and_zero_on_stop(vrig):
    cfg, emu, rec = vrig
    backend = make_backend(cfg)
    asyncio.run(backend.start())
    backend.send([1.0, -2.0, 3.0, 0.5, 12.0])  # 12 A clipped to the 10 A limit
    assert wait_until(lambda: emu.applied_current(5) == 10.0 and emu.applied_current(2) == -2.0)
    assert wait_until(lambda: abs(backend.status()[1].current + 2.0) < 0.05)
    with pytest.raises(ValueError):
        backend.send([math.nan] * 5)
    asyncio.run(backend.stop())
    assert last_setpoints(rec) == dict.fromkeys(IDS, 0)
    assert wait_until(lambda: all(emu.applied_current(i) == 0.0 for i in IDS))


def test_vesc_lost_and_own_timeout(vrig):
    cfg, emu, _rec = vrig
    clock = FakeClock()
    backend = make_backend(cfg, clock=clock)
    asyncio.run(backend.start())
    try:
        backend.send([2.0] * 5)
        assert wait_until(lambda: emu.applied_current(3) == 2.0)
        emu.set_lost(3, True)
        # after the others' STATUS at a later time, only 3 is old
        clock.t += 0.001
        assert wait_until(
            lambda: all(backend.status()[i - 1].heartbeat_age == 0 for i in (1, 2, 4, 5))
        )
        t_last = clock.t
        clock.t += 0.07
        assert wait_until(
            lambda: all(backend.status()[i - 1].heartbeat_age == 0 for i in (1, 2, 4, 5))
        )
        assert backend.lost(clock.t) == [3]
        backend.send([2.0] * 5)
        assert backend.errors["unhealthy_zeroed"] == 1
        assert 3 not in backend.lost(t_last + 0.05)
        # controller 3 hears nothing more: its own timeout zeroes it
        assert wait_until(lambda: emu.applied_current(3) == 0.0)
        assert emu.timeouts(3) == 1
    finally:
        asyncio.run(backend.stop())


def test_vesc_startup_names_silent_controllers(thr_cfg):
    channel = fresh_channel()
    cfg = virtual_cfg(thr_cfg, channel, heartbeat_period=0.02, startup_timeout=0.3)
    cfg = cfg.model_copy(update={"backend": "vesc"})
    emu = VescEmulator([1, 2, 3, 5], channel=channel)
    emu.start()
    try:
        with pytest.raises(StartupError, match=r"VESC \[4\]"):
            asyncio.run(make_backend(cfg).start())
    finally:
        emu.stop()
