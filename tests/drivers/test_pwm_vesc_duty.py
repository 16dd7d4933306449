"""The VESC backend's duty command (SET_DUTY) against the emulated VESCs: what the bench uses to
stand in for PWM-driven ESCs over CAN; the current command stays as it was."""

from __future__ import annotations

import asyncio
import math

import can
import pytest
from rovd.drivers.can import make_backend
from rovd.drivers.can.vesc import (
    CMD_SET_CURRENT,
    CMD_SET_DUTY,
    VescBackend,
    decode_set_duty,
    encode_set_duty,
    vesc_id,
)

from rovd.config import ThrustersConfig

from .can.harness import wait_until
from .can.test_vesc import IDS, vesc_rig


def _duty_cfg(cfg: ThrustersConfig) -> ThrustersConfig:
    """The JHUROV's thrusters on a virtual bus: VESC backend, duty command, limit 0.95."""
    units = [u.model_copy(update={"current_limit": 0.95}) for u in cfg.unit]
    data = cfg.model_dump()
    data.update(backend="vesc", vesc={"command": "duty"})
    data["unit"] = [u.model_dump() for u in units]
    return ThrustersConfig.model_validate(data)


def test_duty_encoding_is_int32_big_endian_times_1e5():
    # comm_can.md: CAN_PACKET_SET_DUTY = 0, int32 duty × 100000, big-endian
    assert vesc_id(CMD_SET_DUTY, 23) == 0x0017
    assert encode_set_duty(0.5) == (50000).to_bytes(4, "big", signed=True)
    assert encode_set_duty(-0.25) == bytes.fromhex("FFFF9E58")
    assert encode_set_duty(1e9) == (2**31 - 1).to_bytes(4, "big", signed=True)
    for d in (-1.0, -0.33333, 0.0, 0.00001, 0.95):
        assert decode_set_duty(encode_set_duty(d)) == pytest.approx(d, abs=5e-6)


@pytest.fixture
def duty_rig(thr_cfg):
    yield from vesc_rig(thr_cfg, _duty_cfg)


def _frames(rec: can.BusABC) -> list[can.Message]:
    out = []
    while (m := rec.recv(timeout=0)) is not None:
        out.append(m)
    return out


def test_duty_frames_round_trip_through_the_emulator(duty_rig):
    cfg, emu, rec = duty_rig
    backend = make_backend(cfg)
    assert isinstance(backend, VescBackend) and backend.command == "duty"
    asyncio.run(backend.start())
    try:
        sent = backend.send([0.5, -0.25, 0.1, 0.0, 2.0])  # 2.0 clipped to the 0.95 limit
        assert list(sent) == [0.5, -0.25, 0.1, 0.0, 0.95]
        assert wait_until(lambda: emu.applied_duty(5) == 0.95 and emu.applied_duty(2) == -0.25)
        assert [emu.applied_duty(i) for i in IDS] == [0.5, -0.25, 0.1, 0.0, 0.95]
        assert all(emu.applied_current(i) == 0.0 for i in IDS)  # duty control, no current
        # Only SET_DUTY went out: no SET_CURRENT frame from a duty backend.
        cmds = {m.arbitration_id >> 8 for m in _frames(rec) if m.arbitration_id & 0xFF in IDS}
        assert CMD_SET_DUTY in cmds and CMD_SET_CURRENT not in cmds
        # The STATUS broadcast reports the applied duty back.
        assert wait_until(lambda: backend.diagnostics()["duty"][2] == -0.25)
        with pytest.raises(ValueError):
            backend.send([math.nan] * 5)
        backend.send([0.3] * 5, enable=False)  # not commanding: duty 0, the ESC's neutral
        assert wait_until(lambda: all(emu.applied_duty(i) == 0.0 for i in IDS))
        backend.send([0.3] * 5)
        assert wait_until(lambda: all(emu.applied_duty(i) == 0.3 for i in IDS))
    finally:
        asyncio.run(backend.stop())
    last = {}
    for m in _frames(rec):
        if m.arbitration_id >> 8 == CMD_SET_DUTY:
            last[m.arbitration_id & 0xFF] = decode_set_duty(bytes(m.data))
    assert last == dict.fromkeys(IDS, 0.0)  # stop: SET_DUTY 0 to every controller
    assert wait_until(lambda: all(emu.applied_duty(i) == 0.0 for i in IDS))


def test_the_emulators_own_timeout_zeroes_a_duty(duty_rig):
    cfg, emu, _rec = duty_rig
    backend = make_backend(cfg)
    asyncio.run(backend.start())
    try:
        backend.send([0.4] * 5)
        assert wait_until(lambda: emu.applied_duty(3) == 0.4)
        emu.set_lost(3, True)  # deaf: no command reaches it, its 0.1 s timeout zeroes it
        assert wait_until(lambda: emu.applied_duty(3) == 0.0)
        assert emu.timeouts(3) == 1
    finally:
        asyncio.run(backend.stop())


def test_a_current_command_after_a_duty_ends_duty_control(duty_rig):
    _cfg, emu, rec = duty_rig
    duty = encode_set_duty(0.2)
    rec.send(can.Message(arbitration_id=vesc_id(CMD_SET_DUTY, 1), data=duty, is_extended_id=True))
    assert wait_until(lambda: emu.applied_duty(1) == 0.2)
    data = (1500).to_bytes(4, "big", signed=True)
    rec.send(
        can.Message(arbitration_id=vesc_id(CMD_SET_CURRENT, 1), data=data, is_extended_id=True)
    )
    assert wait_until(lambda: emu.applied_current(1) == 1.5)
    assert emu.applied_duty(1) == 0.0


def test_duty_mode_refuses_a_limit_above_one(thr_cfg):
    data = thr_cfg.model_dump()
    data.update(backend="vesc", vesc={"command": "duty"})  # the JHUROV's limits are amperes
    with pytest.raises(ValueError, match="at most 1"):
        ThrustersConfig.model_validate(data)
    with pytest.raises(ValueError, match="at most 1"):
        VescBackend(thr_cfg.unit, thr_cfg.can, command="duty")
    with pytest.raises(ValueError, match="'current' or 'duty'"):
        VescBackend(thr_cfg.unit, thr_cfg.can, command="rpm")  # type: ignore[arg-type]


def test_the_default_is_the_current_command(thr_cfg):
    assert thr_cfg.vesc.command == "current"
    backend = make_backend(thr_cfg.model_copy(update={"backend": "vesc"}))
    assert backend.command == "current"
    assert backend._ids[3] == vesc_id(CMD_SET_CURRENT, 3)
