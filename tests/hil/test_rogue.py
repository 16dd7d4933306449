"""The bench's rogue node sends what it says, from Python and from its command line."""

from __future__ import annotations

import pytest
from rovd.drivers.can import cia402_od as od
from rovd.hil import rogue

from tests.drivers.can.harness import Recorder, fresh_channel


@pytest.fixture
def bus_and_rec():
    ch = fresh_channel()
    rec = Recorder(ch)
    bus = rogue.make_bus("virtual", ch)
    yield ch, bus, rec
    bus.shutdown()
    rec.close()


def test_flood_walks_then_floods_every_node(bus_and_rec):
    _ch, bus, rec = bus_and_rec
    n = rogue.rpdo_flood(bus, [1, 2], duration=0.02, period=0.005, walk=True)
    frames = rec.drain()
    assert len(frames) == n
    cws = [od.PDO_FORMAT.unpack(bytes(m.data)) for m in frames if m.arbitration_id == 0x201]
    assert cws[0] == (od.CW_SHUTDOWN, 0)
    assert (od.CW_SWITCH_ON, 0) in cws and cws[-1] == (od.CW_ENABLE_OPERATION, 1000)


def test_status_heartbeat_and_nmt(bus_and_rec):
    _ch, bus, rec = bus_and_rec
    rogue.spoof_status(bus, 3, current=400, duration=0.01, period=0.005)
    rogue.spoof_heartbeat(bus, 127, duration=0.01, period=0.005)
    rogue.nmt(bus, "reset", 4)
    by_id = {m.arbitration_id: bytes(m.data) for m in rec.drain()}
    assert od.PDO_FORMAT.unpack(by_id[0x183]) == (0x0237, 400)
    assert by_id[0x77F] == b"\x05"
    assert by_id[0x000] == bytes([od.NMT_RESET_NODE, 4])


def test_command_line(bus_and_rec, capsys):
    ch, _bus, rec = bus_and_rec
    args = ["--interface", "virtual", "--channel", ch, "--duration", "0.02"]
    assert rogue.main([*args, "flood", "--node", "2", "--target", "-500"]) == 0
    assert rogue.main([*args, "nmt", "stop", "--node", "5"]) == 0
    assert rogue.main([*args, "nmt"]) == 2
    frames = rec.drain()
    assert {m.arbitration_id for m in frames} == {0x202, 0x000}
    assert od.PDO_FORMAT.unpack(bytes(frames[0].data)) == (od.CW_ENABLE_OPERATION, -500)
    assert "rogue flood:" in capsys.readouterr().err


def test_the_campaigns_rogue_is_this_modules_node(bus_and_rec):
    from rovd.hil.faults.canbus import NMT_RESET, NMT_STOP, Rogue

    ch, _bus, rec = bus_and_rec
    assert Rogue is rogue.RogueNode and (NMT_STOP, NMT_RESET) == (0x02, 0x81)
    r = Rogue("virtual", ch)
    try:
        assert r.rpdo(2) and r.status(4, actual=500) and r.heartbeat(127) and r.nmt(NMT_STOP, 3)
        assert r.nmt("reset", 1)
        frames = [(m.arbitration_id, bytes(m.data)) for m in rec.drain()]
        assert frames == [
            rogue.rpdo_frame(2),
            rogue.status_frame(4, current=500),
            rogue.heartbeat_frame(127),
            (0x000, bytes([od.NMT_STOP, 3])),
            (0x000, bytes([od.NMT_RESET_NODE, 1])),
        ]
        assert od.PDO_FORMAT.unpack(frames[0][1]) == (od.CW_ENABLE_OPERATION, 1000)
        assert (r.sent, r.errors) == (5, 0)
    finally:
        r.close()


def test_the_campaigns_flood_is_round_robin_and_counted(bus_and_rec):
    ch, _bus, rec = bus_and_rec
    r = rogue.RogueNode("virtual", ch)
    try:
        frames = [rogue.rpdo_frame(1), rogue.heartbeat_frame(3), rogue.status_frame(5)]
        n = r.flood(frames, 0.05, rate_hz=400)
        got = [(m.arbitration_id, bytes(m.data)) for m in rec.drain()]
        assert n == len(got) == r.sent and r.errors == 0 and n >= 3
        assert got == [frames[k % 3] for k in range(n)]
    finally:
        r.close()
